"""Autopilot profiles of the MAVLink link: flight modes, thrust semantics, profile checks.

PX4, ArduPilot (ArduCopter) and a generic autopilot name their flight modes differently in
HEARTBEAT.custom_mode and read SET_ATTITUDE_TARGET.thrust differently. The ground station's
endpoint (links/mavlink_endpoint.py) and the simulated vehicle (sim/mavlink_vehicle.py) both
decide by profile, so both read these tables and run :func:`check_profile`. ROS-free.
"""

from typing import Tuple

from pymavlink.dialects.v20 import common as mavlink2

from ..core.errors import ParameterError
from ..core.thrust_map import ThrustMap

__all__ = ['PROFILES', 'ARDUPILOT_THRUST_MODES', 'PX4_MAIN_MODES', 'PX4_AUTO_SUB_MODES',
           'PX4_MAIN_MODE_OFFBOARD', 'PX4_MAIN_MODE_AUTO', 'PX4_AUTO_SUB_MODE_LAND',
           'COPTER_MODES', 'COPTER_MODE_GUIDED_NOGPS', 'COPTER_MODE_LAND', 'FORCE_DISARM_MAGIC',
           'SETPOINT_TYPE_MASK', 'check_profile', 'uses_climb_rate', 'thrust_to_command',
           'command_to_thrust', 'mode_name', 'offboard_mode', 'land_mode', 'mode_key']

PROFILES = ('px4', 'ardupilot', 'generic')
ARDUPILOT_THRUST_MODES = ('thrust', 'climb_rate')
#: PX4 ``custom_mode`` main modes (bits 16-23 of HEARTBEAT.custom_mode).
PX4_MAIN_MODES = {1: 'MANUAL', 2: 'ALTCTL', 3: 'POSCTL', 4: 'AUTO', 5: 'ACRO', 6: 'OFFBOARD',
                  7: 'STABILIZED', 8: 'RATTITUDE', 9: 'SIMPLE', 10: 'TERMINATION'}
#: PX4 AUTO sub-modes (bits 24-31 of HEARTBEAT.custom_mode).
PX4_AUTO_SUB_MODES = {1: 'READY', 2: 'TAKEOFF', 3: 'LOITER', 4: 'MISSION', 5: 'RTL', 6: 'LAND',
                      8: 'FOLLOW_TARGET', 9: 'PRECLAND'}
PX4_MAIN_MODE_OFFBOARD = 6
PX4_MAIN_MODE_AUTO = 4
PX4_AUTO_SUB_MODE_LAND = 6
#: ArduCopter flight mode numbers (HEARTBEAT.custom_mode, MAV_CMD_DO_SET_MODE param2).
COPTER_MODES = {0: 'STABILIZE', 1: 'ACRO', 2: 'ALT_HOLD', 3: 'AUTO', 4: 'GUIDED', 5: 'LOITER',
                6: 'RTL', 7: 'CIRCLE', 9: 'LAND', 11: 'DRIFT', 13: 'SPORT', 14: 'FLIP',
                15: 'AUTOTUNE', 16: 'POSHOLD', 17: 'BRAKE', 18: 'THROW', 19: 'AVOID_ADSB',
                20: 'GUIDED_NOGPS', 21: 'SMART_RTL', 22: 'FLOWHOLD', 23: 'FOLLOW', 24: 'ZIGZAG',
                25: 'SYSTEMID', 26: 'AUTOROTATE', 27: 'AUTO_RTL'}
COPTER_MODE_GUIDED_NOGPS = 20
COPTER_MODE_LAND = 9
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in flight (motor kill).
FORCE_DISARM_MAGIC = 21196
#: SET_ATTITUDE_TARGET.type_mask: use the quaternion and the thrust, ignore the body rates.
SETPOINT_TYPE_MASK = (mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                      | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                      | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)


def thrust_to_command(thrust_n: float, thrust_map: ThrustMap, climb_rate: bool = False,
                      hover_n: float = 0.0, span_n: float = 1.0) -> float:
    """Collective thrust [N] to the normalised SET_ATTITUDE_TARGET.thrust (0..1).

    PX4, generic and ArduPilot with GUID_OPTIONS bit 3 read the field as collective thrust, so
    the thrust map (Eq. 4-1) gives it. ArduPilot without that bit reads it as a climb rate,
    0.5 = hold altitude; there the thrust error around hover maps linearly,
    ``0.5 + 0.5 (f - hover_n) / span_n``, clipped to 0..1: more thrust than hover asks for a
    climb in proportion, which keeps the sign of the vertical command, not its size.
    """
    if climb_rate:
        return min(max(0.5 + 0.5 * (float(thrust_n) - hover_n) / span_n, 0.0), 1.0)
    return thrust_map.to_normalised(thrust_n)


def command_to_thrust(cmd: float, thrust_map: ThrustMap, climb_rate: bool = False,
                      hover_n: float = 0.0, span_n: float = 1.0) -> float:
    """Inverse of :func:`thrust_to_command` [N], clipped to the map's thrust range."""
    if climb_rate:
        lo, hi = thrust_map.f_range_n
        f = hover_n + (min(max(float(cmd), 0.0), 1.0) - 0.5) * 2.0 * span_n
        return min(max(f, lo), hi)
    return thrust_map.from_normalised(cmd)


def mode_name(profile: str, custom_mode: int) -> str:
    """Readable flight mode from HEARTBEAT.custom_mode for a profile."""
    custom_mode = int(custom_mode)
    if profile == 'px4':
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        name = PX4_MAIN_MODES.get(main, f'PX4_MAIN_{main}')
        if main == 4 and sub:
            return f'{name}.{PX4_AUTO_SUB_MODES.get(sub, sub)}'
        return name
    if profile == 'ardupilot':
        return COPTER_MODES.get(custom_mode, f'MODE_{custom_mode}')
    return f'CUSTOM_{custom_mode}'


def offboard_mode(profile: str, custom_mode: int) -> bool:
    """Whether HEARTBEAT.custom_mode is the mode in which the vehicle follows our setpoints.

    px4: OFFBOARD (main mode 6); ardupilot: GUIDED_NOGPS (copter mode 20), the modes that
    drone/arm asks for. A generic autopilot has no such mode, so it always follows.
    """
    if profile == 'px4':
        return (int(custom_mode) >> 16) & 0xFF == PX4_MAIN_MODE_OFFBOARD
    if profile == 'ardupilot':
        return int(custom_mode) == COPTER_MODE_GUIDED_NOGPS
    return True


def land_mode(profile: str, custom_mode: int) -> bool:
    """Whether HEARTBEAT.custom_mode is the autopilot's own landing mode.

    px4: AUTO.LAND (main mode 4, sub mode 6); ardupilot: LAND (copter mode 9). A generic
    autopilot has no land mode we know of: always False.
    """
    if profile == 'px4':
        cm = int(custom_mode)
        return ((cm >> 16) & 0xFF == PX4_MAIN_MODE_AUTO
                and (cm >> 24) & 0xFF == PX4_AUTO_SUB_MODE_LAND)
    if profile == 'ardupilot':
        return int(custom_mode) == COPTER_MODE_LAND
    return False


def mode_key(profile: str, custom_mode: int) -> int:
    """The part of HEARTBEAT.custom_mode that names the mode (to compare two modes).

    PX4 keeps main and sub mode in the upper 16 bits; the low 16 are reserved.
    """
    cm = int(custom_mode) & 0xFFFFFFFF
    return cm & 0xFFFF0000 if profile == 'px4' else cm


def uses_climb_rate(profile: str, ardupilot_thrust_mode: str) -> bool:
    """True when the thrust field is an ArduPilot climb-rate command, not a thrust."""
    return profile == 'ardupilot' and ardupilot_thrust_mode == 'climb_rate'


def check_profile(prefix: str, profile: str, ardupilot_thrust_mode: str,
                  climb_rate_hover_thrust_n: float) -> Tuple[str, str]:
    """Check a link's profile and thrust semantics; the endpoint and the vehicle share it.

    Args:
        prefix: Parameter prefix for the messages ('mavlink.' or 'sim.mavlink.').
        profile: One of :data:`PROFILES`.
        ardupilot_thrust_mode: One of :data:`ARDUPILOT_THRUST_MODES`.
        climb_rate_hover_thrust_n: Hover thrust [N] that climb-rate mode maps to 0.5.

    Returns:
        (profile, ardupilot_thrust_mode), unchanged.

    Raises:
        ParameterError: Naming the parameter with the bad value.
    """
    if profile not in PROFILES:
        raise ParameterError(f'{prefix}profile: expected one of {PROFILES}, got {profile!r}')
    if ardupilot_thrust_mode not in ARDUPILOT_THRUST_MODES:
        raise ParameterError(f'{prefix}ardupilot_thrust_mode: expected one of '
                             f'{ARDUPILOT_THRUST_MODES}, got {ardupilot_thrust_mode!r}')
    if uses_climb_rate(profile, ardupilot_thrust_mode) and not climb_rate_hover_thrust_n > 0.0:
        raise ParameterError(f'{prefix}climb_rate_hover_thrust_n: must be > 0 N when '
                             "ardupilot_thrust_mode is 'climb_rate', got "
                             f'{climb_rate_hover_thrust_n}')
    return profile, ardupilot_thrust_mode
