"""The simulated pack's voltage: a LiPo cell's resting voltage as a function of its charge.

Only what the mission's checks need to be rehearsed: the voltage a vehicle would report in
SYS_STATUS for the charge the simulator drains. The curve is a typical LiPo resting (open
circuit) voltage per cell; published tables differ by about 0.05 V, and the sag under load
(0.1-0.3 V per cell at hover for a small pack) is not modelled, so a flight that should land
on voltage must drain the charge far enough (about 3 % for 3.5 V per cell).
"""

import bisect

__all__ = ['LIPO_REST_CELL_V', 'lipo_rest_cell_v']

#: (charge [%], resting voltage per cell [V]), increasing in both.
LIPO_REST_CELL_V = (
    (0.0, 3.27), (5.0, 3.61), (10.0, 3.69), (20.0, 3.74), (30.0, 3.77), (40.0, 3.80),
    (50.0, 3.84), (60.0, 3.87), (70.0, 3.94), (80.0, 4.01), (90.0, 4.09), (100.0, 4.20))


_PCT, _VOLTS = zip(*LIPO_REST_CELL_V)


def lipo_rest_cell_v(charge_pct: float) -> float:
    """Resting voltage of one cell at ``charge_pct`` (clipped to 0..100 %) [V].

    Called on every step of the 1 kHz loop while the pack drains, hence plain Python on a
    scalar rather than ``np.interp``.
    """
    c = min(max(float(charge_pct), 0.0), 100.0)
    i = min(bisect.bisect_right(_PCT, c), len(_PCT) - 1)
    p0, p1, v0, v1 = _PCT[i - 1], _PCT[i], _VOLTS[i - 1], _VOLTS[i]
    return v0 + (v1 - v0) * (c - p0) / (p1 - p0)
