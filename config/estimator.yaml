# Dual-rate Kalman filter (thesis Sec. 3-2, Eq. 3-3 to 3-5).
estimator:
  ros__parameters:
    estimator:
      # Process noise of the 14 states [x y z thL phL dx dy dz dthL dphL xphi1 xphi2 xth1 xth2].
      q_diag: [1.0, 1.0, 1.0, 0.1, 0.1, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5]
      # Measurement noise of [x y z thL phL phi theta] (m^2, rad^2).
      r_diag: [0.1, 0.1, 0.1, 0.01, 0.01, 1.0e-4, 1.0e-4]
      p0: 1.0                    # P0 = p0 * I
      # Random-walk noise of the input-disturbance states [f phi_ref theta_ref] that give
      # MPC-du its u_hat (N^2, rad^2 per step). Not in the thesis; tuned in simulation.
      qd_diag: [1.0, 1.0e-3, 1.0e-3]
      # The bias of the measured swing angles (a cable hung off the centre of mass), learned
      # while the load must hang vertically: the pivot still, the swing slow, the cable taut.
      # Not in the thesis; tau_s 0 turns it off (docs/design.md, "Swing-measurement bias").
      swing_bias:
        tau_s: 4.0               # time constant of the average [s] (about 2 pendulum periods)
        max_deg: 3.0             # largest bias learned, per angle [deg] (6 cm on 1.12 m)
        max_speed_mps: 0.05      # the pivot counts as still below this speed [m/s]
        max_rate_dps: 3.0        # the load counts as hanging below this swing rate [deg/s]
        taut_ratio: 0.9          # taut from this measured distance / cable length [-]
      gain: time_varying         # or steady_state (DARE gain for the mocap+attitude step)
      max_age_s: 0.1             # older measurements are rejected and counted
      # What an estimate is built on (estimator/state mocap_age_s, health): 'measured' while
      # its newest motion-capture correction is at most measured_age_s old, 'predicting' up to
      # max_prediction_s, then 'lost' (mission and controller treat it as a lost link).
      measured_age_s: 0.1        # [s] (5 frames at 50 Hz)
      max_prediction_s: 0.5      # [s] (as freshness.mocap_timeout_s)
      # Innovation gate on the measured quadrotor position (3 dof chi-square); 0 = off.
      # sigma(t) = hypot(gate_sigma_m, gate_accel_mps2 t^2 / 2), t since the last correction.
      gate_chi2: 16.27           # P(reject a consistent pose) = 1e-3 [-]
      gate_sigma_m: 0.03         # innovation sigma per axis right after a correction [m]
      gate_accel_mps2: 1.0       # unmodelled acceleration that widens the gate [m/s^2]
