"""PosePairer (core/pose_pairing.py) and the estimator's message codec, without rclpy."""

import math

import numpy as np

from slungload_ros.core.estimator import MEASURED, StateEstimate
from slungload_ros.core.pose_pairing import PosePairer
from slungload_ros.io.msg_layout import COMMAND_NAMES, STATE_FIELDS
from slungload_ros.nodes.state_codec import StateDecoder, parse_command, state_positions

MS = 1_000_000


def test_pairs_by_stamp_in_either_order():
    p = PosePairer(tolerance_ns=2 * MS)
    assert p.add('quad', 100 * MS, (1, 2, 3)) is None
    assert p.add('load', 101 * MS, (1, 2, 2)) == (100 * MS, (1, 2, 3), (1, 2, 2))
    assert p.add('load', 120 * MS, (0, 0, 0)) is None
    # The frame stamp is the quad's, whichever body completes the pair.
    assert p.add('quad', 119 * MS, (0, 0, 1)) == (119 * MS, (0, 0, 1), (0, 0, 0))
    assert p.unpaired == 0


def test_poses_without_partner_are_dropped_and_counted():
    p = PosePairer(tolerance_ns=MS, keep=4)
    for i in range(6):
        assert p.add('quad', i * 20 * MS, (0, 0, 1)) is None
    assert p.unpaired == 2
    # A load pose matching the newest quad pairs it and drops the older ones.
    assert p.add('load', 100 * MS, (0, 0, 0)) is not None
    assert p.unpaired == 5


def test_state_round_trip_and_command_parsing():
    xi = np.arange(14, dtype=float)
    est = StateEstimate(1.5, xi, None, np.zeros(3), np.zeros(14), mocap_age_s=math.inf,
                        health=MEASURED)
    pos = state_positions(est)
    assert len(pos) == len(STATE_FIELDS) and pos[-2] == -1.0
    back, reason, _ = StateDecoder().decode(STATE_FIELDS, pos, 1.5)
    assert reason == '' and np.array_equal(back.xi, xi) and back.u_hat is None
    assert back.health == MEASURED and math.isinf(back.mocap_age_s)
    assert StateDecoder().decode(STATE_FIELDS[:10], pos[:10], 1.5)[1] == 'names'
    assert StateDecoder().decode(STATE_FIELDS, [math.nan] * len(pos), 1.5)[1] == 'not_finite'
    # Without a health field an estimate counts as lost.
    assert StateDecoder().decode(STATE_FIELDS[:14], pos[:14], 1.5)[0].health == 'lost'
    u, reason, _ = parse_command(COMMAND_NAMES, [4.0, 0.1, -0.1, 0.0])
    assert reason == '' and u.tolist() == [4.0, 0.1, -0.1]
    assert parse_command(['a'], [1.0])[1] == 'names'
    assert parse_command(COMMAND_NAMES, [math.inf, 0, 0, 0])[1] == 'not_finite'
