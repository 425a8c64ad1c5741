"""The load identification in the estimator node (tier 2): a probe flies a take-off at it.

The probe publishes the poses, attitude and thrust of a synthetic take-off (the generator of
test_load_id.py, in real time), and reads estimator/load: the node identifies the load,
rebuilds its filter in its own thread, and keeps estimating at the control rate meanwhile.
"""

import math
import time

import numpy as np

from test_estimator_node import Rig
from test_load_id import GROUND, takeoff

ENV = {'ROS_DOMAIN_ID': '174', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}


class Recorder:
    """Collects the take-off generator's samples instead of identifying."""

    def __init__(self):
        self.thrust, self.mocap = [], []

    def on_thrust(self, t, f, r33):
        self.thrust.append((t, f, r33))

    def on_mocap(self, t, quad, load):
        self.mocap.append((t, np.array(quad), np.array(load)))

    def estimate(self):
        return None


def test_the_node_identifies_the_load_and_rebuilds_its_filter(ros):
    from sensor_msgs.msg import JointState
    from slungload_ros.io.load_msg import load_from_fields
    from slungload_ros.nodes.qos import LATCHED
    rig = Rig(ros, '-p', 'controller.type:=mpc_du', '-p', f'flight.ground_z_m:={GROUND}')
    loads = []
    rig.probe.create_subscription(JointState, 'estimator/load', loads.append, LATCHED)
    try:
        rec = Recorder()
        # Hanging long enough that a window dropped for a gap (a loaded CI host) leaves three.
        takeoff(rec, 0.451 * 1.3, 0.15, 0.8, duration=14.0)
        thrust = iter(rec.thrust)
        t0 = time.monotonic()
        pending = next(thrust)
        for t, quad, load in rec.mocap:
            while time.monotonic() - t0 < t:
                rig.ex.spin_once(timeout_sec=0.001)
            ns = rig.now_ns()
            while pending is not None and pending[0] <= t:
                tilt = math.acos(pending[2])
                rig.pub_att.publish(rig.imu(ns, 0.0, tilt))
                rig.command([pending[1], 0.0, 0.0])
                pending = next(thrust, None)
            rig.pub_quad.publish(rig.pose(ns, quad))
            rig.pub_load.publish(rig.pose(ns, load))
        assert rig.spin_until(lambda: rig.node.load_id.applied is not None, timeout=5.0), (
            rig.node.load_id.estimate(), len(rec.mocap), rig.node.load_id.rejected)
        est, why = load_from_fields(loads[-1].name, loads[-1].position)
        assert est is not None, why
        assert est.accepted, est
        assert abs(est.cable_length_m - 0.8) < 0.02
        assert abs(est.load_mass_kg - 0.15) < 0.15 * 0.15
        # The filter runs on the identified load now; the estimates never stopped.
        kf = rig.node.feed.kf
        assert kf.model.u_eq[0] == np.float64((0.451 + est.load_mass_kg) * 9.81)
        n_states = len(rig.states)
        rig.stream(1.0, [0.0, 0.0, 1.0], [0.0, 0.0, 0.2], u=[kf.model.u_eq[0], 0.0, 0.0])
        assert len(rig.states) - n_states > 50
        assert rig.spin_until(lambda: rig.diag_values(': load')[1].get('rebuilt') == '1',
                              timeout=3.0)
    finally:
        rig.close()


def test_bad_load_messages_are_refused_with_the_reason():
    from slungload_ros.io.load_msg import LOAD_NAMES, load_from_fields
    est, why = load_from_fields(['status'], [3.0])
    assert est is None and 'expected' in why
    est, why = load_from_fields(LOAD_NAMES, [7.0] + [0.0] * 6)
    assert est is None and 'status code' in why
    est, why = load_from_fields(LOAD_NAMES, [3.0, math.nan, 0.1, 0.5, 0.0, 0.0, 3.0])
    assert est is None and 'finite and positive' in why
    est, why = load_from_fields(LOAD_NAMES, [2.0] + [math.nan] * 6)
    assert est is not None and est.status == 'load_hanging' and est.windows == 0


def test_the_fly_summary_reads_the_newest_estimator_load():
    from slungload_ros.core.load_id import LoadEstimate
    from slungload_ros.io.load_msg import LOAD_NAMES, load_positions
    from slungload_ros.tools.flight_load import (describe_summary_load, identified_load,
                                                 load_accepted)
    from slungload_ros.tools.flight_probe import FlightRecord
    rec = FlightRecord()
    assert identified_load(rec) is None and not load_accepted(rec.load)
    est = LoadEstimate('converged', 0.8, 0.1499, 0.5861, 0.001, 0.002, 3)
    rec.load = (list(LOAD_NAMES), load_positions(est))
    s = identified_load(rec)
    assert s == {'status': 'converged', 'cable_length_m': 0.8, 'load_mass_kg': 0.1499,
                 'vehicle_mass_kg': 0.5861, 'windows': 3}
    assert load_accepted(rec.load) and '149.900 g' in describe_summary_load(s)
    rec.load = (['status'], [3.0])
    assert identified_load(rec)['status'].startswith('refused: ') and not load_accepted(rec.load)
