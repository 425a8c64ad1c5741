"""The estimator's load identification: fed from its inputs, its filter rebuilt; no rclpy.

:class:`LoadIdFeed` gives the identifier (core/load_id.py) the paired mocap frames and the
thrust commands the estimator already takes, with the vertical share of the thrust from the
newest attitude. Once the identification is accepted, a
:class:`~slungload_ros.io.model_rebuild.ModelRebuilder` builds the filter for the identified
load in its own thread (linearisation and steady-state gains), and
:meth:`~slungload_ros.core.filter_feed.FilterFeed.adopt` swaps it in under the filter's
lock: a mocap callback or a filter step never waits for the build.
"""

import threading
from typing import Callable, Optional, Sequence, Tuple

from ..core.errors import SlungLoadError
from ..core.factory import build_controller, build_model
from ..core.filter_feed import FilterFeed
from ..core.load_id import LoadEstimate, LoadIdentifier, LoadIdParams
from ..core.params import VehicleParams
from .load_msg import load_from_fields
from .model_rebuild import ModelRebuilder

__all__ = ['LoadIdFeed', 'ControllerLoad']

Load = Tuple[float, float]


class LoadIdFeed:
    """Identification and filter rebuild of the estimator node.

    Args:
        p: Flat parameters (``load_id.*``, ``flight.ground_z_m``).
        vehicle: The configured vehicle (its load is the prior).
        feed: The estimator's filter feed (attitude, and the filter to rebuild).
        log: ``log(level, text)``, level 'info' or 'error'.
    """

    def __init__(self, p: dict, vehicle: VehicleParams, feed: FilterFeed,
                 log: Callable[[str, str], None]):
        self.ident = LoadIdentifier(LoadIdParams.from_params(p), vehicle.g)
        self.prior = vehicle
        self.feed = feed
        self._log = log
        self._lock = threading.Lock()
        #: The (mass, cable) the filter runs on since its last rebuild (None: the prior).
        self.applied: Optional[Load] = None
        self._submitted: Optional[Load] = None
        self._status = self.ident.status
        self.rebuilder = ModelRebuilder(self._build, self._apply, self._failed,
                                        name='estimator-load')

    def add_mocap(self, frame_ns: int, quad: Sequence[float], load: Sequence[float]) -> bool:
        """A paired frame; True when the identification's status changed (publish now)."""
        with self._lock:
            self.ident.on_mocap(frame_ns * 1e-9, quad, load)
            est = self.ident.estimate()
            changed = est.status != self._status
            self._status = est.status
        if est.accepted:
            key = (est.load_mass_kg, est.cable_length_m)
            if key != self._submitted:
                self._submitted = key
                self._log('info', f'load identified: cable {key[1]:.3f} m, mass '
                                  f'{key[0] * 1e3:.1f} g (configured {self.prior.l:.3f} m, '
                                  f'{self.prior.m_l * 1e3:.1f} g, vehicle '
                                  f'{est.vehicle_mass_kg:.3f} kg): rebuilding the filter')
                self.rebuilder.submit(key)
        return changed

    def add_thrust(self, arrival_ns: int, thrust_n: float) -> None:
        """A thrust command taken at ``arrival_ns`` [ns]."""
        r33 = float(self.feed.rotation()[2, 2])
        with self._lock:
            self.ident.on_thrust(arrival_ns * 1e-9, thrust_n, r33)

    def estimate(self) -> LoadEstimate:
        """The identification now."""
        with self._lock:
            return self.ident.estimate()

    @property
    def rejected(self) -> int:
        """Samples the identifier refused (not finite, out of order)."""
        return self.ident.rejected

    def _build(self, key: Load):
        vehicle = self.prior.with_load(*key)
        return vehicle, self.feed.build_filter(vehicle)

    def _apply(self, key: Load, built) -> None:
        vehicle, kf = built
        self.feed.adopt(kf, vehicle)
        self.applied = key
        self._log('info', f'filter rebuilt for the identified load (cable {vehicle.l:.3f} m, '
                          f'mass {vehicle.m_l * 1e3:.1f} g, pendulum '
                          f'{vehicle.pendulum_frequency:.3f} rad/s)')

    def _failed(self, key: Load, exc: Exception) -> None:
        kind = 'refused' if isinstance(exc, SlungLoadError) else 'failed'
        self._log('error', f'filter rebuild for cable {key[1]:.3f} m, mass '
                           f'{key[0] * 1e3:.1f} g {kind}: {exc}; the filter keeps '
                           f'{"the configured load" if self.applied is None else self.applied}')

    def stop(self) -> None:
        """Stop the rebuild thread."""
        self.rebuilder.stop()


class ControllerLoad:
    """The controller's side: estimator/load in, a tracker for the identified load out.

    An accepted identification with new values is built in a
    :class:`~slungload_ros.io.model_rebuild.ModelRebuilder` thread (linearisation, the
    DARE of the terminal cost, the condensed QP) and offered to the supervisor, which takes
    it at its next estimate outside tracking
    (:meth:`~slungload_ros.core.flight_supervisor.FlightLawSupervisor.offer_model`).

    Args:
        sup: The controller's flight-law supervisor.
        log: ``log(level, text)``, level 'info', 'warning_throttled' or 'error'.
    """

    def __init__(self, sup, log: Callable[[str, str], None]):
        self.sup = sup
        self._log = log
        self._submitted: Optional[Load] = None
        self.rejected = 0
        self.rebuilder = ModelRebuilder(self._build, self._apply, self._failed,
                                        name='controller-load')

    def on_load(self, names: Sequence[str], positions: Sequence[float]) -> Optional[str]:
        """estimator/load; returns why it was refused, or None."""
        est, why = load_from_fields(names, positions)
        if est is None:
            self.rejected += 1
            self._log('warning_throttled', f'estimator/load refused: {why}')
            return why
        if est.accepted:
            key = (est.load_mass_kg, est.cable_length_m)
            if key != self._submitted:
                self._submitted = key
                self.rebuilder.submit(key)
        return None

    def _build(self, key: Load):
        cp = self.sup.cp
        vehicle = self.sup.prior.with_load(*key)
        return vehicle, build_controller(vehicle, cp, build_model(vehicle, cp))

    def _apply(self, key: Load, built) -> None:
        self.sup.offer_model(*built)

    def _failed(self, key: Load, exc: Exception) -> None:
        self._log('error', f'{self.sup.cp.kind} rebuild for cable {key[1]:.3f} m, mass '
                           f'{key[0] * 1e3:.1f} g failed: {exc}; it keeps its model')

    def stop(self) -> None:
        """Stop the rebuild thread."""
        self.rebuilder.stop()
