"""The mission's battery and ground checks: why a flight may not start, or must end.

Part of :class:`~slungload_ros.core.mission.Mission`, which inherits it: the pack's charge
and voltage per cell against ``mission.battery.*`` (too low to take off; low for
``battery_low_for_s`` in flight), and the quadrotor's z on the floor against
``flight.ground_z_m``. Each returns the reason as text, '' when all is well. No ROS.
"""

from typing import Optional

__all__ = ['MissionGuards', 'CELL_V_RANGE']

#: Voltages per cell a threshold may take [V]: Li-ion empty under load to LiHV full.
CELL_V_RANGE = (2.8, 4.45)


class MissionGuards:
    """Battery and ground checks of the mission; needs its ``cfg``, ``landing``,
    ``_pose``, ``_battery_v``, ``_battery_pct`` and ``_battery_low_since``."""

    def _cell_v(self) -> Optional[float]:
        """The pack voltage per cell [V], None when unknown or not checked."""
        if self.cfg.battery_cells <= 0 or self._battery_v is None:
            return None
        return self._battery_v / self.cfg.battery_cells

    def _volts(self, cell: float) -> str:
        return (f'{self._battery_v:.2f} V ({cell:.2f} V per cell of '
                f'{self.cfg.battery_cells})')

    def _battery_too_low(self) -> str:
        """Why the pack is too low to start a flight, or ''."""
        limit = self.cfg.battery_min_start_pct
        pct = self._battery_pct
        if limit > 0.0 and pct is not None and pct < limit:
            return (f'battery at {pct:.0f} %, below mission.battery.min_start_pct '
                    f'{limit:.0f} %')
        v_limit, cell = self.cfg.battery_min_start_cell_v, self._cell_v()
        if cell is not None and cell > CELL_V_RANGE[1]:
            # More than a full LiHV cell: the pack has more cells than configured, and its
            # per-cell voltage would never read low.
            return (f'battery at {self._volts(cell)}, above a full cell '
                    f'({CELL_V_RANGE[1]:.2f} V): is mission.battery.cells right?')
        if v_limit > 0.0 and cell is not None and cell < v_limit:
            return (f'battery at {self._volts(cell)}, below '
                    f'mission.battery.min_start_cell_v {v_limit:.2f} V')
        return ''

    def _ground_mismatch(self) -> str:
        """Why the quadrotor's mocap z on the ground contradicts flight.ground_z_m, or ''."""
        limit = self.cfg.ground_check_m
        quad = self._pose.get('quad')
        if limit <= 0.0 or quad is None:
            return ''
        ground = self.landing.ground_z_m
        off = float(quad[2]) - ground
        if abs(off) <= limit:
            return ''
        effect = (f'the landing would end {-off:.2f} m above the floor' if off < 0.0 else
                  f'touchdown would be expected {off:.2f} m below the floor')
        return (f'the quadrotor stands at z {quad[2]:.3f} m but flight.ground_z_m is '
                f'{ground:.3f} m ({abs(off):.2f} m apart, limit landing.ground_check_m '
                f'{limit:.2f} m): {effect}. Set flight.ground_z_m to the z of the quadrotor '
                'standing on the floor')

    def _battery_empty(self, now: float) -> str:
        """Why the flight must end for the battery, or '' (tracks how long it was low).

        The pack is low while its charge is below ``battery_land_pct`` or its voltage per
        cell below ``battery_land_cell_v``; either may carry the low time on.
        """
        cfg = self.cfg
        pct, cell = self._battery_pct, self._cell_v()
        low, limits = [], []
        if cfg.battery_land_pct > 0.0 and pct is not None and pct < cfg.battery_land_pct:
            low.append(f'{pct:.0f} %')
            limits.append(f'mission.battery.land_pct {cfg.battery_land_pct:.0f} %')
        if cfg.battery_land_cell_v > 0.0 and cell is not None and cell < cfg.battery_land_cell_v:
            low.append(self._volts(cell))
            limits.append(f'mission.battery.land_cell_v {cfg.battery_land_cell_v:.2f} V')
        if not low:
            self._battery_low_since = None
            return ''
        if self._battery_low_since is None:
            self._battery_low_since = now
        low_for = now - self._battery_low_since
        if low_for < cfg.battery_low_for_s:
            return ''
        self._battery_low_since = None
        return f'battery low: {" and ".join(low)} for {low_for:.1f} s ({", ".join(limits)})'
