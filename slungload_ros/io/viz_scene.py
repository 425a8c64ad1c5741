"""What the RViz and Foxglove views draw, without ROS: bodies, cable, set point, fence, paths.

:class:`VizScene` turns the latest quadrotor and load poses, the controller's set point, the
mission's target and the geofence into a fixed list of :class:`Primitive` (one stable id
each, so a viewer updates a marker in place; what is not known is hidden, not dropped).
:class:`PathTrail` keeps a flown or commanded path, decimated by distance, bounded in length.
The viz node (nodes/viz_node.py) only converts these to visualization_msgs and nav_msgs.
"""

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Deque, List, Optional, Sequence, Tuple

import numpy as np

from ..core.errors import ParameterError, check_shape

__all__ = ['Primitive', 'VizScene', 'PathTrail', 'box_edges', 'PRIMITIVE_IDS']

Vec3 = Tuple[float, float, float]
RGBA = Tuple[float, float, float, float]

#: Marker id of each primitive, in drawing order.
PRIMITIVE_IDS = {'quad': 0, 'load': 1, 'cable': 2, 'set_point': 3, 'target': 4, 'fence': 5}

_COLOURS = {'quad': (0.1, 0.4, 0.9, 1.0), 'load': (0.9, 0.5, 0.1, 1.0),
            'cable': (0.2, 0.2, 0.2, 1.0), 'set_point': (0.1, 0.8, 0.2, 0.9),
            'target': (0.9, 0.1, 0.1, 0.6), 'fence': (0.9, 0.8, 0.1, 0.8)}


@dataclass(frozen=True)
class Primitive:
    """One drawable thing, in the world frame.

    Attributes:
        name: Key of :data:`PRIMITIVE_IDS` (the marker namespace).
        kind: 'cube', 'sphere', 'line_strip' or 'line_list'.
        visible: False: the viewer must hide it (its input is not known yet).
        position: Centre [m] (shapes).
        orientation: Quaternion x, y, z, w (shapes).
        scale: Size along x, y, z [m]; lines use x as their width.
        colour: Red, green, blue, alpha in 0..1.
        points: Vertices [m] (lines; a line list pairs them).
    """

    name: str
    kind: str
    visible: bool
    position: Vec3 = (0.0, 0.0, 0.0)
    orientation: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: Vec3 = (0.0, 0.0, 0.0)
    colour: RGBA = (1.0, 1.0, 1.0, 1.0)
    points: Tuple[Vec3, ...] = ()

    @property
    def id(self) -> int:
        """Stable marker id."""
        return PRIMITIVE_IDS[self.name]


def _vec(name: str, value) -> Optional[np.ndarray]:
    if value is None:
        return None
    v = np.asarray(value, dtype=float)
    check_shape(name, v, (3,))
    return v if np.all(np.isfinite(v)) else None


def box_edges(lo: Sequence[float], hi: Sequence[float]) -> Tuple[Vec3, ...]:
    """The 12 edges of an axis-aligned box as 24 points, paired for a line list [m]."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    corners = [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
               for z in (lo[2], hi[2])]
    pts: List[Vec3] = []
    for i, a in enumerate(corners):
        for b in corners[i + 1:]:
            # An edge joins corners that differ in exactly one coordinate.
            if sum(p != q for p, q in zip(a, b)) == 1:
                pts.extend([tuple(map(float, a)), tuple(map(float, b))])
    return tuple(pts)


class VizScene:
    """The scene of one vehicle.

    Args:
        fence_lo, fence_hi: Geofence corners, world frame [m], (3,) each; None: not known
            yet (the fence is hidden until :meth:`set_fence`).
        quad_size_m: Edge of the quadrotor's box (its rotor span) [m].
        load_size_m: Diameter of the load's sphere [m].
        cable_width_m: Line width of the cable [m].

    Raises:
        ParameterError: A size that is not a positive number, or a fence corner of the
            wrong shape or with lo > hi.
    """

    def __init__(self, fence_lo=None, fence_hi=None, quad_size_m: float = 0.35,
                 load_size_m: float = 0.08, cable_width_m: float = 0.01):
        for name, v in (('quad_size_m', quad_size_m), ('load_size_m', load_size_m),
                        ('cable_width_m', cable_width_m)):
            if not (math.isfinite(v) and v > 0.0):
                raise ParameterError(f'viz scene: {name} must be a positive number, got {v}')
        self.quad_size_m, self.load_size_m = quad_size_m, load_size_m
        self.cable_width_m = cable_width_m
        self._fence: Tuple[Vec3, ...] = ()
        if fence_lo is not None or fence_hi is not None:
            self.set_fence(fence_lo, fence_hi)

    def set_fence(self, lo, hi) -> None:
        """Set the geofence box, world frame [m], (3,) each."""
        lo_v, hi_v = _vec('fence_lo', lo), _vec('fence_hi', hi)
        if lo_v is None or hi_v is None or np.any(lo_v > hi_v):
            raise ParameterError(f'viz scene: geofence {lo} .. {hi} is not a box (finite, '
                                 'min <= max on each axis)')
        self._fence = box_edges(lo_v, hi_v)

    def primitives(self, quad=None, quad_orientation=None, load=None, set_point=None,
                   target=None) -> List[Primitive]:
        """Every primitive, in :data:`PRIMITIVE_IDS` order.

        Args:
            quad: Quadrotor position [m], (3,), or None when not seen.
            quad_orientation: Its attitude as a quaternion x, y, z, w, or None (level).
            load: Load position [m], (3,), or None.
            set_point: The controller's set point [m], (3,), or None.
            target: The mission's target [m], (3,), or None.

        Raises:
            ShapeError: A position that is not of shape (3,).
        """
        q, lo, sp, tg = (_vec('quad', quad), _vec('load', load),
                         _vec('set_point', set_point), _vec('target', target))
        att = (0.0, 0.0, 0.0, 1.0)
        if quad_orientation is not None:
            a = np.asarray(quad_orientation, dtype=float)
            n = float(np.linalg.norm(a)) if a.shape == (4,) else 0.0
            if n > 0.0 and math.isfinite(n):
                att = tuple(float(c) for c in a / n)
        s, r = self.quad_size_m, self.load_size_m

        def shape(name, kind, pos, scale, orientation=(0.0, 0.0, 0.0, 1.0)):
            if pos is None:
                return Primitive(name, kind, False, colour=_COLOURS[name])
            return Primitive(name, kind, True, tuple(map(float, pos)), orientation, scale,
                             _COLOURS[name])

        cable = (Primitive('cable', 'line_strip', True, scale=(self.cable_width_m, 0.0, 0.0),
                           colour=_COLOURS['cable'],
                           points=(tuple(map(float, q)), tuple(map(float, lo))))
                 if q is not None and lo is not None else
                 Primitive('cable', 'line_strip', False, colour=_COLOURS['cable']))
        fence = Primitive('fence', 'line_list', bool(self._fence),
                          scale=(0.02, 0.0, 0.0), colour=_COLOURS['fence'], points=self._fence)
        return [shape('quad', 'cube', q, (s, s, 0.06), att),
                shape('load', 'sphere', lo, (r, r, r)),
                cable,
                shape('set_point', 'sphere', sp, (0.05, 0.05, 0.05)),
                shape('target', 'sphere', tg, (0.12, 0.12, 0.12)),
                fence]


@dataclass
class PathTrail:
    """A path that grows by distance and keeps its newest points.

    Attributes:
        min_step_m: A point closer than this to the last kept one is skipped [m], >= 0.
        max_points: At most this many points; the oldest go first, >= 2.
    """

    min_step_m: float = 0.02
    max_points: int = 2000
    _points: Deque[Tuple[float, Vec3]] = field(default_factory=deque, init=False, repr=False)

    def __post_init__(self):
        if not (math.isfinite(self.min_step_m) and self.min_step_m >= 0.0):
            raise ParameterError(f'path trail: min_step_m must be >= 0, got {self.min_step_m}')
        if int(self.max_points) < 2:
            raise ParameterError(f'path trail: max_points must be >= 2, got {self.max_points}')
        self._points = deque(maxlen=int(self.max_points))

    def add(self, stamp: float, point) -> bool:
        """Offer a point; returns whether it was kept.

        Args:
            stamp: Its time [s].
            point: Position [m], (3,); a non-finite one is refused (returns False).

        Raises:
            ShapeError: Not of shape (3,).
        """
        p = _vec('point', point)
        if p is None:
            return False
        if self._points and np.linalg.norm(p - np.asarray(self._points[-1][1])) < \
                self.min_step_m:
            return False
        self._points.append((float(stamp), tuple(map(float, p))))
        return True

    def clear(self) -> None:
        """Forget every point (a new flight)."""
        self._points.clear()

    @property
    def points(self) -> List[Tuple[float, Vec3]]:
        """(stamp [s], position [m]) of each kept point, oldest first."""
        return list(self._points)

    def __len__(self) -> int:
        return len(self._points)
