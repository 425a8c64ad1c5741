"""The identified load in the mission: Auto's guard and the taut-cable test; no ROS.

Part of :class:`~slungload_ros.core.mission.Mission`, which inherits it. The configured
cable (``vehicle.cable_length_m``) is a prior: once the estimator has identified the load
(core/load_id.py, ``estimator/load``) the take-off's "load hangs free" test measures the
cable against the identified length, and ``automatic`` is refused, with the reason, until
the identification has converged within its configured limits (``load_id.*``).
"""

import math
from typing import Optional

from .load_id import CONVERGED, FAILED, OUT_OF_LIMITS, WAITING, LoadEstimate

__all__ = ['MissionLoad']


class MissionLoad:
    """Load checks of the mission; needs its ``cfg`` (``cable_length_m``)."""

    #: The newest identification received (None: none yet).
    load: Optional[LoadEstimate] = None

    def on_load(self, now: float, estimate: LoadEstimate) -> None:
        """estimator/load arrived at ``now`` [s] (already checked by io/load_msg.py)."""
        self.load = estimate

    def cable_length(self) -> float:
        """The cable the take-off measures against [m]: the identified one once accepted,
        else the configured prior."""
        est = self.load
        if est is not None and est.accepted and math.isfinite(est.cable_length_m):
            return est.cable_length_m
        return self.cfg.cable_length_m

    def cable_source(self) -> str:
        """'identified' or 'configured', for messages."""
        est = self.load
        return 'identified' if est is not None and est.accepted else 'configured'

    def load_refusal(self) -> str:
        """Why the load does not allow Auto, or '' once it is identified within limits."""
        est = self.load
        if est is None:
            return ('the load is not identified: no estimator/load received (the estimator '
                    'measures cable and mass in Hover)')
        if est.status == CONVERGED:
            return ''
        figures = ''
        if math.isfinite(est.cable_length_m):
            figures = (f' (cable {est.cable_length_m:.3f} m, mass '
                       f'{est.load_mass_kg * 1e3:.1f} g after {est.windows} windows)')
        if est.status == OUT_OF_LIMITS:
            return (f'the identified load is outside the load_id limits{figures}: check the '
                    'load, or the limits (/diagnostics of the estimator says which)')
        if est.status == FAILED:
            return ('the load could not be identified: the vehicle alone was not measured '
                    'long enough during the take-off; land and take off again')
        if est.status == WAITING:
            return 'the load is not identified yet: the take-off measures it'
        return f'the load identification has not converged{figures}; hover until it does'
