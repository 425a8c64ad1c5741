"""The simulated world: hybrid plant, MAVLink vehicle and NatNet server in one real-time loop.

:class:`SimWorld` owns a :class:`~slungload_ros.sim.plant.HybridPlant`, a
:class:`~slungload_ros.sim.mavlink_vehicle.MavlinkVehicle` and a
:class:`~slungload_ros.sim.natnet_server.NatNetServer`, and runs them on one thread at
``sim.rate_hz`` (1 kHz). Each step, at its absolute deadline ``t0 + k dt`` on
``time.perf_counter`` (sleep until the deadline; a late step never shifts the later ones):

1. poll the MAVLink socket (through the ``mavlink_rx`` fault model) and the NatNet command port;
2. take the newest setpoint: ENU roll/pitch references and thrust in N (the vehicle inverts the
   profile's thrust map); thrust is 0 unless armed and not killed, and the offboard-loss
   failsafe replaces the setpoint when it is older than ``sim.failsafe.setpoint_timeout_s``;
   in the autopilot's land mode (commanded, or entered by the failsafe) the vehicle flies the
   land controller (level, PI on the vertical speed, disarm after touchdown);
3. send what is due for the state at ``t = k dt``: HEARTBEAT and ATTITUDE (at the interval the
   ground station asked for), a NatNet frame with the rigid bodies 'quad' and 'load' (load
   orientation identity) at the mocap rate, the ground-truth callback;
4. pump the fault schedulers of the three links;
5. integrate one RK4 step to ``t + dt``.

Real-time accounting: the lateness (actual - scheduled) of every step and of every ATTITUDE send
goes into fixed-size histograms (10 us bins), overruns (a step that ends after the next
deadline) are counted; see :meth:`SimWorld.realtime_report`.

Latency tracing (see :meth:`SimWorld.latency_samples` and ``msg_docs/sim.md``): every NatNet
frame's wall-clock send time (``time.time()`` just before the first copy goes to the socket)
and number, and every received SET_ATTITUDE_TARGET's arrival time (the kernel's receive
timestamp) and ``time_boot_ms`` are recorded.
"""

from bisect import bisect_left
from collections import deque
import logging
import math
import threading
import time
from typing import Any, Callable, Deque, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..core.errors import SlungLoadError
from ..core.model import Disturbance
from ..core.params import VehicleParams, default_config_files, load_param_files
from ..core.rotation import rpy_to_quaternion
from ..links.faults import FaultyTransport
from .battery import lipo_rest_cell_v
from .mavlink_vehicle import AttitudeState, MavlinkVehicle
from .natnet_server import NatNetServer
from .plant import HybridPlant
from .scenario import GustModel, SimScenario
from .world_report import LatencySample, LatenessHistogram, RealtimeReport, WorldStats
from .world_report import GroundTruth

__all__ = ['SimWorld', 'load_sim_params']

_log = logging.getLogger(__name__)

# Deadlines inside the vehicle and the server are sums of float periods; a step time nudged by
# 0.1 us keeps a message that is due exactly on a step from slipping to the next one.
_TIME_GUARD_S = 1e-7
_MAVLINK_ATTITUDE_ID = 30
_NAT_FRAMEOFDATA = 7
_MASK32 = 0xFFFFFFFF
#: How far back :meth:`SimWorld.new_latency_samples` looks for a setpoint's frame [s].
LATENCY_HORIZON_S = 10.0


def load_sim_params(paths: Optional[Sequence[str]] = None,
                    overrides: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Flat parameters of the world: ``vehicle.yaml`` + ``sim.yaml`` (or ``paths``) + overrides.

    Args:
        paths: Parameter files, later ones overriding earlier ones; None = the default
            ``vehicle.yaml`` and ``sim.yaml`` from :func:`default_config_files`.
        overrides: Flat keys applied last.
    """
    files = list(paths) if paths is not None else default_config_files(
        ('vehicle.yaml', 'sim.yaml'))
    params = load_param_files(files, node='sim')
    params.update(dict(overrides or {}))
    return params


class _FrameRecord:
    __slots__ = ('number', 'publish_wall', 'send_wall')

    def __init__(self, number: int, publish_wall: float):
        self.number = number
        self.publish_wall = publish_wall
        self.send_wall: Optional[float] = None


class _Landing:
    """State of one of the simulated autopilot's modes that fly the vehicle on their own: the
    offboard-loss failsafe, or the land mode a command asked for."""

    def __init__(self):
        self.active = False
        self.integral = 0.0
        self.ground_since: Optional[float] = None

    def begin(self) -> None:
        self.active = True
        self.integral = 0.0
        self.ground_since = None


class SimWorld:
    """The simulated world; see the module docstring.

    Args:
        params: Flat parameters: the vehicle keys (``config/vehicle.yaml``) and the ``sim.*``
            keys (``config/sim.yaml``; declared in ``params/schema/sim.yaml``).
        on_ground_truth: Called from the world thread with a :class:`GroundTruth` at
            ``sim.ground_truth_rate_hz``; it must be quick. Exceptions are logged and counted.

    The sockets are bound here (so the ports are known and a busy port fails at once);
    :meth:`stop` or :meth:`close` frees them.

    Raises:
        ParameterError: Naming the parameter that is missing or invalid, or a port that
            cannot be bound.
    """

    def __init__(self, params: Mapping[str, Any],
                 on_ground_truth: Optional[Callable[[GroundTruth], None]] = None):
        self.scenario = sc = SimScenario.from_params(params)
        self.nominal = VehicleParams.from_params(dict(params))
        self.vehicle_params = self.nominal.with_masses(
            m_q=self.nominal.m_q * (1.0 + sc.mass_mismatch))
        self.on_ground_truth = on_ground_truth
        self._dt = sc.dt
        self._base_force_quad = np.array(sc.force_quad_n, dtype=float)
        self._base_force_load = np.array(sc.force_load_n, dtype=float)
        self._disturbance = Disturbance(
            force_quad=self._base_force_quad.copy(), force_load=self._base_force_load.copy(),
            attitude_bias=np.array(sc.attitude_bias_rad, dtype=float),
            pivot_offset=np.array(sc.pivot_offset_m, dtype=float))
        self.plant = HybridPlant(self.vehicle_params, self._disturbance, sc.plant)
        if sc.start_airborne:
            self.plant.reset_airborne(sc.start_position_m, sc.initial_theta_l_rad,
                                      sc.initial_phi_l_rad)
        else:
            self.plant.reset_resting(sc.start_xy_m)
        self._held = sc.start_airborne
        self._gust = GustModel(sc.gust, self._dt) if sc.gust.enabled else None
        self._t = 0.0
        self._k = 0
        self._sched_wall = time.perf_counter()
        self._lock = threading.Lock()
        self._int_hist = LatenessHistogram()
        self._tel_hist = LatenessHistogram()
        self._report_wall0 = time.perf_counter()
        self._report_steps0 = 0
        self._resyncs = 0
        self._overruns_total = 0
        self._last_att_t: Optional[float] = None
        self._frames: Deque[_FrameRecord] = deque(maxlen=sc.trace_max_samples)
        self._frame_index: Dict[int, _FrameRecord] = {}
        self._setpoints: Deque[Tuple[float, int]] = deque(maxlen=sc.trace_max_samples)
        self._setpoints_traced = 0
        self._lat_cursor = 0
        self._lat_used: set = set()
        self._sp_count = 0
        self._frames_published = 0
        self._failsafe = _Landing()
        self._failsafe_activations = 0
        self._failsafe_disarms = 0
        self._land = _Landing()
        self._commanded_landings = 0
        self._commanded_land_disarms = 0
        # Remaining charge [%], drained while the motors run; None: not reported.
        self._battery = sc.battery_start_pct if sc.battery_start_pct >= 0.0 else None
        self._gt_calls = 0
        self._gt_errors = 0
        self._gt_every = max(int(round(sc.rate_hz / sc.ground_truth_rate_hz)), 1)
        self._latest_gt: Optional[GroundTruth] = None
        self._last_u = [0.0, 0.0, 0.0]
        self._motors_on = False
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._closed = False
        self._loop_error: Optional[BaseException] = None
        self._lat_offset_s = float(sc.natnet.camera_latency_s + sc.natnet.software_latency_s)

        clock = self._sim_time
        self._ft: Dict[str, FaultyTransport] = {}
        self.vehicle = MavlinkVehicle(sc.mavlink, self.nominal.thrust_map)
        self._report_battery()
        try:
            self._ft['mavlink_tx'] = FaultyTransport(self.vehicle.sendto_raw,
                                                     sc.faults['mavlink_tx'], clock)
            self._ft['mavlink_rx'] = FaultyTransport(self._mavlink_deliver,
                                                     sc.faults['mavlink_rx'], clock)
            self.vehicle.set_send_hook(self._mavlink_send)
            self.vehicle.receive_hook = self._ft['mavlink_rx'].send
            self.natnet = NatNetServer(sc.natnet)
        except BaseException:
            self.vehicle.close()
            raise
        self._ft['natnet'] = FaultyTransport(self._natnet_wire, sc.faults['natnet'], clock)
        self.natnet.send_hook = self._natnet_send

    # ---- addresses ---------------------------------------------------------------------

    @property
    def mavlink_address(self) -> Tuple[str, int]:
        """(host, port) the simulated vehicle listens on."""
        return self.vehicle.address

    @property
    def natnet_command_address(self) -> Tuple[str, int]:
        """(host, port) of the NatNet command port."""
        return self.natnet.command_address

    def describe_ports(self) -> str:
        """One line naming the ports served (for logs)."""
        sc = self.scenario
        mh, mp = self.mavlink_address
        nh, npt = self.natnet_command_address
        nat = sc.natnet
        data = (f'multicast {nat.multicast_group}:{nat.data_port}' if nat.use_multicast
                else f'unicast to connected clients (data port {nat.data_port} announced)')
        return (f'MAVLink vehicle {mh}:{mp} -> {sc.mavlink.remote} ({sc.mavlink.profile}); '
                f'NatNet {nat.natnet_version} command {nh}:{npt}, {data}, '
                f'{nat.rate_hz:g} Hz, up axis {nat.up_axis}')

    # ---- lifecycle ---------------------------------------------------------------------

    def start(self) -> 'SimWorld':
        """Run the real-time loop in a background thread.

        Raises:
            SlungLoadError: If closed or already running.
        """
        if self._closed:
            raise SlungLoadError('SimWorld.start: the world is closed')
        if self._thread is not None:
            raise SlungLoadError('SimWorld.start: already running')
        self._stop.clear()
        self._thread = threading.Thread(target=self._thread_main, name='sim-world', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop and join the loop thread, then close every socket (ports free at once)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self.close()

    def close(self) -> None:
        """Close the sockets (idempotent); the loop must not be running."""
        if self._closed:
            return
        self._closed = True
        self.vehicle.close()
        self.natnet.close()

    @property
    def running(self) -> bool:
        """True while the loop thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def loop_error(self) -> Optional[BaseException]:
        """The exception that stopped the loop thread, if any."""
        return self._loop_error

    def __enter__(self) -> 'SimWorld':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def run_for(self, seconds: float) -> None:
        """Run the real-time loop in the calling thread for ``seconds`` of steps.

        Raises:
            SlungLoadError: If the world is closed or its thread is running.
        """
        if self._closed or self._thread is not None:
            raise SlungLoadError('SimWorld.run_for: closed, or running in its thread')
        self._stop.clear()
        self._loop(int(round(float(seconds) / self._dt)))

    def _thread_main(self) -> None:
        try:
            self._loop(None)
        except BaseException as exc:  # noqa: B902 - reported through loop_error and the log
            self._loop_error = exc
            _log.exception('simulated world loop stopped')

    def _loop(self, n_steps: Optional[int]) -> None:
        dt = self._dt
        catchup = self.scenario.max_catchup_s
        anchor_wall = time.perf_counter()
        anchor_k = self._k
        end_k = None if n_steps is None else self._k + n_steps
        perf = time.perf_counter
        while not self._stop.is_set() and (end_k is None or self._k < end_k):
            sched = anchor_wall + (self._k - anchor_k) * dt
            now = perf()
            if now < sched:
                time.sleep(sched - now)
                now = perf()
            late = now - sched
            self._int_hist.add(late)
            if late > catchup:
                # Far behind (machine stalled): start a new schedule instead of a burst.
                self._resyncs += 1
                anchor_wall, anchor_k, sched = now, self._k, now
            self._sched_wall = sched
            self._step()
            if perf() > sched + dt:
                self._int_hist.events += 1
                self._overruns_total += 1
            self._k += 1

    def _sim_time(self) -> float:
        return self._t

    # ---- one step ----------------------------------------------------------------------

    def _step(self) -> None:
        t = self._k * self._dt + _TIME_GUARD_S
        self._t = t
        vehicle = self.vehicle
        vehicle.poll(t)
        ft = self._ft
        ft['mavlink_rx'].pump(t)
        self.natnet.poll(t)
        vs = vehicle.state
        u, motors_on = self._command(vs, t)
        if self._battery is not None and motors_on:
            self._battery = max(0.0, self._battery
                                - self.scenario.battery_drain_pct_per_s * self._dt)
            self._report_battery()
        plant = self.plant
        vehicle.landed = plant.quad_on_ground
        roll, pitch = plant.attitude()
        droll, dpitch = plant.attitude_rates()
        yaw = self.vehicle_params.yaw
        cph, sph = math.cos(roll), math.sin(roll)
        vehicle.tick(t, AttitudeState(roll, pitch, yaw, droll, cph * dpitch, -sph * dpitch))
        if self.natnet.frame_due(t):
            self._publish_frame(t, roll, pitch, yaw)
        ft['mavlink_tx'].pump(t)
        ft['natnet'].pump(t)
        if self._k % self._gt_every == 0:
            self._ground_truth(vs)
        if self._gust is not None:
            self._gust.step()
            self._disturbance.force_quad = self._base_force_quad + self._gust.force_quad
            self._disturbance.force_load = self._base_force_load + self._gust.force_load
        self._last_u = u
        self._motors_on = motors_on
        if not self._held:
            plant.step(u, self._dt, motors_on)

    def _command(self, vs, t: float) -> Tuple[List[float], bool]:
        """The input of this step: setpoint, failsafe, land mode or idle."""
        fs = self._failsafe
        cfg = self.scenario.failsafe
        if not vs.armed or vs.killed:
            fs.active = False
            self._land.active = False
            return [0.0, 0.0, 0.0], False
        age = self.vehicle.setpoint_age(t)
        fresh = age <= cfg.setpoint_timeout_s
        if self._held and vs.offboard and fresh:
            self._held = False
            _log.info('airborne start released at t=%.3f s', t)
        if fs.active:
            profile = self.scenario.mavlink.profile
            if (profile == 'generic' and fresh) or (profile != 'generic' and vs.offboard):
                fs.active = False
                _log.info('failsafe ended at t=%.3f s: offboard setpoints again', t)
        elif vs.offboard and not fresh and not self._held:
            self._engage_failsafe(t, age)
        if fs.active:
            self._land.active = False
            return self._failsafe_command(t), True
        if vs.landing:
            # A land mode nobody's failsafe entered: a command asked the autopilot to land.
            if not self._land.active:
                self._land.begin()
                self._commanded_landings += 1
                _log.info('commanded landing (%s) at t=%.3f s', vs.mode, t)
            u, landed = self._land_command(t, self._land)
            if landed:
                self._land.active = False
                self._commanded_land_disarms += 1
                _log.info('commanded landing: on the floor, disarmed at t=%.3f s', t)
            return u, True
        self._land.active = False
        if vs.offboard and vs.setpoint is not None:
            sp = vs.setpoint
            return [sp.thrust_n, sp.roll, sp.pitch], True
        return [0.0, 0.0, 0.0], True

    def _engage_failsafe(self, t: float, age: float) -> None:
        self._failsafe.begin()
        self._failsafe_activations += 1
        # px4 and ardupilot report their land mode; generic has none and stays as it is.
        self.vehicle.enter_land_mode()
        _log.warning('offboard setpoint lost (%.2f s old) at t=%.3f s: failsafe %s', age, t,
                     self.scenario.failsafe.action)

    def _failsafe_command(self, t: float) -> List[float]:
        cfg = self.scenario.failsafe
        fs = self._failsafe
        hover = self.nominal.f_eq
        if cfg.action == 'level_descend':
            return [cfg.descend_thrust_fraction * hover, 0.0, 0.0]
        u, landed = self._land_command(t, fs)
        if landed:
            fs.active = False
            self._failsafe_disarms += 1
            _log.info('failsafe: landed, disarmed at t=%.3f s', t)
        return u

    def _land_command(self, t: float, st: _Landing) -> Tuple[List[float], bool]:
        """The autopilot's land controller: level attitude, PI on the vertical speed to
        ``sim.failsafe.land_speed_mps``, disarm ``disarm_delay_s`` after touchdown.

        A stand-in for PX4/ArduPilot landing on IMU and barometer: it does not hold the
        horizontal position. Returns the input and whether it disarmed the vehicle now.
        """
        cfg = self.scenario.failsafe
        if self.plant.quad_on_ground:
            if st.ground_since is None:
                st.ground_since = t
            if t - st.ground_since >= cfg.disarm_delay_s:
                self.vehicle.autopilot_disarm()
                return [0.0, 0.0, 0.0], True
            return [0.0, 0.0, 0.0], False
        st.ground_since = None
        _, v_q = self.plant.quad_kinematics()
        err = -cfg.land_speed_mps - v_q[2]
        st.integral = min(max(st.integral + err * self._dt, -5.0), 5.0)
        f = self.nominal.f_eq + cfg.land_kp * err + cfg.land_ki * st.integral
        return [min(max(f, 0.0), self.nominal.f_max), 0.0, 0.0], False

    def _report_battery(self) -> None:
        """Put the charge and the pack voltage it implies into the vehicle's SYS_STATUS."""
        sc = self.scenario
        if self._battery is None:
            return
        if sc.battery_report_pct:
            self.vehicle.battery_remaining_pct = int(round(self._battery))
        if sc.battery_cells > 0:
            self.vehicle.battery_voltage_v = sc.battery_cells * lipo_rest_cell_v(self._battery)

    def _publish_frame(self, t: float, roll: float, pitch: float, yaw: float) -> None:
        p_q, _, p_l, _ = self.plant.cartesian()
        number = self.natnet.frame_number + 1
        rec = _FrameRecord(number, time.time())
        with self._lock:
            if len(self._frames) == self._frames.maxlen:
                old = self._frames[0]
                self._frame_index.pop(old.number, None)
            self._frames.append(rec)
            self._frame_index[number] = rec
        w, x, y, z = rpy_to_quaternion(roll, pitch, yaw)
        self.natnet.publish(t, {'quad': (p_q, (x, y, z, w), True),
                                'load': (p_l, (0.0, 0.0, 0.0, 1.0), True)})
        self._frames_published += 1

    def _ground_truth(self, vs) -> None:
        s = self.plant.snapshot()
        fs = self._failsafe
        gt = GroundTruth(
            t=self._k * self._dt, wall_time=time.time(),
            quad_pos=tuple(s.quad_pos.tolist()), quad_vel=tuple(s.quad_vel.tolist()),
            load_pos=tuple(s.load_pos.tolist()), load_vel=tuple(s.load_vel.tolist()),
            **s.swing_attitude(),
            thrust_n=float(self._last_u[0]) if self._motors_on else 0.0,
            tension_n=s.tension_n, armed=bool(vs.armed), killed=bool(vs.killed),
            mode=self.vehicle.state.mode, cable_taut=s.cable_taut,
            quad_on_ground=s.quad_on_ground, load_on_ground=s.load_on_ground,
            failsafe=fs.active, held=self._held)
        self._latest_gt = gt
        cb = self.on_ground_truth
        if cb is None:
            return
        self._gt_calls += 1
        try:
            cb(gt)
        except Exception:  # noqa: BLE001 - a consumer must not stop the world
            self._gt_errors += 1
            if self._gt_errors == 1:
                _log.exception('on_ground_truth callback raised (further errors only counted)')

    # ---- link hooks --------------------------------------------------------------------

    def _mavlink_send(self, data: bytes, addr) -> None:
        if (len(data) > 9 and data[0] == 0xFD and data[7] == _MAVLINK_ATTITUDE_ID
                and data[8] == 0 and data[9] == 0):
            self._tel_hist.add(time.perf_counter() - self._sched_wall)
            intervals = self.vehicle.state.intervals_s
            interval = intervals.get(_MAVLINK_ATTITUDE_ID)
            last = self._last_att_t
            if last is not None and interval and self._t - last > 1.5 * interval:
                self._tel_hist.events += 1
            self._last_att_t = self._t
        self._ft['mavlink_tx'].send(data, addr)

    def _mavlink_deliver(self, data: bytes, addr) -> None:
        self.vehicle.handle_datagram(data, addr, self._t)
        n = self.vehicle.stats().setpoints_received
        if n != self._sp_count:
            self._sp_count = n
            sp = self.vehicle.state.setpoint
            if sp is not None:
                # Arrival at the vehicle's socket; a datagram the fault injection delayed
                # arrives now, when the delay hands it over.
                arrival = self.vehicle.arrival_wall
                with self._lock:
                    self._setpoints.append((time.time() if arrival is None else arrival,
                                            int(sp.time_boot_ms)))
                    self._setpoints_traced += 1

    def _natnet_send(self, packet: bytes, address, channel: str) -> None:
        if channel == 'data':
            self._ft['natnet'].send(packet, (address, channel))
        else:
            # Command replies are not faulted: the handshake is not what a fault run tests.
            self.natnet.raw_send(packet, address, channel)

    def _natnet_wire(self, packet: bytes, target) -> None:
        address, channel = target
        # Read before the send: a client in this process can answer, and its setpoint be
        # stamped by the kernel, before sendto returns (a negative latency otherwise).
        t_send = time.time()
        if (self.natnet.raw_send(packet, address, channel) and len(packet) >= 8
                and packet[0] == _NAT_FRAMEOFDATA and packet[1] == 0):
            number = int.from_bytes(packet[4:8], 'little', signed=True)
            rec = self._frame_index.get(number)
            if rec is not None and rec.send_wall is None:
                rec.send_wall = t_send

    # ---- live changes ------------------------------------------------------------------

    def set_disturbance(self, force_quad: Optional[Sequence[float]] = None,
                        force_load: Optional[Sequence[float]] = None,
                        attitude_bias: Optional[Sequence[float]] = None) -> None:
        """Change the constant forces [N] and the attitude bias [rad] of the running world."""
        if force_quad is not None:
            self._base_force_quad = np.array(force_quad, dtype=float).reshape(3)
            if self._gust is None:
                self._disturbance.force_quad = self._base_force_quad.copy()
        if force_load is not None:
            self._base_force_load = np.array(force_load, dtype=float).reshape(3)
            if self._gust is None:
                self._disturbance.force_load = self._base_force_load.copy()
        if attitude_bias is not None:
            self._disturbance.attitude_bias = np.array(attitude_bias, dtype=float).reshape(2)

    # ---- reports -----------------------------------------------------------------------

    def ground_truth(self) -> Optional[GroundTruth]:
        """The latest ground-truth sample (None before the first)."""
        return self._latest_gt

    @property
    def sim_time(self) -> float:
        """Simulation time [s] (steps times dt)."""
        return self._k * self._dt

    def reset_realtime_stats(self) -> None:
        """Start a new real-time measurement window."""
        self._int_hist.reset()
        self._tel_hist.reset()
        self._report_wall0 = time.perf_counter()
        self._report_steps0 = self._k
        self._resyncs = 0

    def realtime_report(self) -> RealtimeReport:
        """Lateness of steps and ATTITUDE sends since :meth:`reset_realtime_stats`."""
        return RealtimeReport(self._int_hist.summary(), self._tel_hist.summary(),
                              self._k - self._report_steps0,
                              time.perf_counter() - self._report_wall0, self._resyncs)

    def frame_trace(self) -> List[Tuple[int, float, Optional[float]]]:
        """(frame number, publish wall time, wire send wall time or None if lost) per frame."""
        with self._lock:
            return [(r.number, r.publish_wall, r.send_wall) for r in self._frames]

    def setpoint_trace(self) -> List[Tuple[float, int]]:
        """(receive wall time [s], time_boot_ms) per received SET_ATTITUDE_TARGET."""
        with self._lock:
            return list(self._setpoints)

    def latency_samples(self, tolerance_ms: float = 5.0) -> List[LatencySample]:
        """Match each setpoint to the mocap frame it was computed from.

        The drone bridge writes the low 32 bits of the source mocap stamp in ms into
        ``time_boot_ms``; the mocap bridge stamps a frame with its receive time minus the
        latency the frame reports (``camera_latency_s + software_latency_s`` of the server).
        So a setpoint belongs to the frame whose send time minus that latency, in epoch ms
        mod 2**32, is nearest to its ``time_boot_ms``, if within ``tolerance_ms``. Only the
        FIRST setpoint per frame counts (the bridge repeats the newest setpoint).

        Returns:
            One :class:`LatencySample` per matched frame, in setpoint order.
        """
        with self._lock:
            frames = [(r.send_wall, r.number, r.publish_wall) for r in self._frames
                      if r.send_wall is not None]
            setpoints = list(self._setpoints)
        return self._match(frames, setpoints, tolerance_ms, set())

    def new_latency_samples(self, tolerance_ms: float = 5.0) -> List[LatencySample]:
        """:meth:`latency_samples` of the setpoints received since the previous call.

        What the sim node streams on ``sim/latency``. The cost is that of the new setpoints
        against the frames of the last :data:`LATENCY_HORIZON_S`, not of the whole trace
        (which, redone every 0.5 s, took the GIL for milliseconds late in a flight). The
        first-setpoint-per-frame rule holds across calls.

        Returns:
            One :class:`LatencySample` per newly matched frame, in setpoint order.
        """
        with self._lock:
            n_new = min(self._setpoints_traced - self._lat_cursor, len(self._setpoints))
            self._lat_cursor = self._setpoints_traced
            if n_new <= 0:
                return []
            setpoints = [self._setpoints[i] for i in range(len(self._setpoints) - n_new,
                                                           len(self._setpoints))]
            horizon = setpoints[0][0] - LATENCY_HORIZON_S
            frames = []
            for r in reversed(self._frames):
                if r.send_wall is None:
                    continue
                if r.send_wall < horizon:
                    break
                frames.append((r.send_wall, r.number, r.publish_wall))
        used = self._lat_used
        out = self._match(frames, setpoints, tolerance_ms, used)
        if frames:
            oldest = min(f[1] for f in frames)
            self._lat_used = {n for n in used if n >= oldest}
        return out

    def _match(self, frames, setpoints, tolerance_ms: float, used: set) -> List[LatencySample]:
        frames.sort()
        keys = [(f[0] - self._lat_offset_s) * 1000.0 for f in frames]
        out: List[LatencySample] = []
        for recv, tbm in setpoints:
            # The absolute stamp [ms] congruent to time_boot_ms mod 2**32 just below the
            # receive time (1 s of slack for clock rounding; 2**32 ms is 49 days).
            ref = int(recv * 1000.0) + 1000
            stamp = ref - ((ref - tbm) & _MASK32)
            i = bisect_left(keys, stamp)
            best, best_err = None, tolerance_ms
            for j in (i - 1, i):
                if 0 <= j < len(keys) and abs(keys[j] - stamp) <= best_err:
                    best, best_err = j, abs(keys[j] - stamp)
            if best is None or frames[best][1] in used:
                continue
            send, number, publish = frames[best]
            used.add(number)
            out.append(LatencySample(number, send, publish, recv, tbm, recv - send,
                                     recv - publish))
        return out

    def stats(self) -> WorldStats:
        """Counters of the world, the vehicle, the server, the plant and the faults."""
        return WorldStats(
            steps=self._k, overruns=self._overruns_total, resyncs=self._resyncs,
            frames_published=self._frames_published, setpoints_traced=self._setpoints_traced,
            failsafe_activations=self._failsafe_activations,
            failsafe_disarms=self._failsafe_disarms,
            commanded_landings=self._commanded_landings,
            commanded_land_disarms=self._commanded_land_disarms,
            ground_truth_calls=self._gt_calls,
            ground_truth_errors=self._gt_errors, vehicle=self.vehicle.stats(),
            natnet=self.natnet.stats(), plant=self.plant.stats(),
            faults={k: v.stats() for k, v in self._ft.items()})
