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
      gain: time_varying         # or steady_state (DARE gain for the mocap+attitude step)
      max_age_s: 0.1             # older measurements are rejected and counted
