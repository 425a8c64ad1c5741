"""Pairing the quad and load poses of one motion-capture frame by stamp; ROS-free.

The mocap bridge publishes both bodies of a frame back to back with the frame's stamp; the
estimator needs both for one measurement. A pose waits briefly for its partner (a few frames
cover any jitter); a pose whose partner never comes is counted as unpaired.
"""

from typing import Dict, List, Optional, Sequence, Tuple

__all__ = ['PosePairer', 'BODIES']

BODIES = ('quad', 'load')
Position = Sequence[float]


class PosePairer:
    """Matches quad and load positions whose stamps differ by at most a tolerance.

    Args:
        tolerance_ns: Largest stamp difference of one frame's two poses [ns].
        keep: Poses of one body kept while waiting for the other.
    """

    def __init__(self, tolerance_ns: int, keep: int = 4):
        self.tolerance_ns = int(tolerance_ns)
        self.keep = int(keep)
        self._waiting: Dict[str, List[Tuple[int, Position]]] = {b: [] for b in BODIES}
        #: Poses dropped without a partner.
        self.unpaired = 0

    def add(self, body: str, ns: int,
            pos: Position) -> Optional[Tuple[int, Position, Position]]:
        """One body's pose (in order per body, already checked).

        Args:
            body: 'quad' or 'load'. ns: Its stamp [ns]. pos: Its position [m].

        Returns:
            (frame stamp [ns] = the quad's, quad position, load position) once the pair is
            complete, else None.
        """
        other_body = 'load' if body == 'quad' else 'quad'
        mine, other = self._waiting[body], self._waiting[other_body]
        match = next((o for o in other if abs(o[0] - ns) <= self.tolerance_ns), None)
        if match is None:
            mine.append((ns, pos))
            while len(mine) > self.keep:
                mine.pop(0)
                self.unpaired += 1
            return None
        quad = pos if body == 'quad' else match[1]
        load = match[1] if body == 'quad' else pos
        frame_ns = ns if body == 'quad' else match[0]
        # Older poses of the other body can no longer pair: this frame is newer.
        self.unpaired += sum(1 for o in other if o[0] < match[0])
        other[:] = [o for o in other if o[0] > match[0]]
        mine[:] = [m for m in mine if m[0] > ns]
        return frame_ns, quad, load
