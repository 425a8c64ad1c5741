"""Wire protocols of slungload_ros (MAVLink, NatNet); no ROS imports."""

from .attitude_frames import enu_rpy_to_ned_quaternion  # noqa: F401
from .attitude_frames import ned_quaternion_to_enu_rpy  # noqa: F401
from .attitude_frames import ned_rpy_to_enu_rpy  # noqa: F401
from .faults import FaultConfig  # noqa: F401
from .faults import FaultStats  # noqa: F401
from .faults import FaultyTransport  # noqa: F401
from .mavlink_messages import AttitudeSample
from .mavlink_messages import AttitudeSetpoint
from .mavlink_messages import CommandResult
from .mavlink_endpoint import MavlinkConfig  # noqa: F401
from .mavlink_endpoint import MavlinkEndpoint  # noqa: F401
from .mavlink_messages import MavlinkStats
from .mavlink_messages import VehicleStatus
from .natnet_client import NatNetClient  # noqa: F401
from .natnet_client import NatNetConfig  # noqa: F401
from .natnet_client import NatNetConnectionError  # noqa: F401
from .natnet_stats import NatNetStats
from .natnet_frames import MocapFrame
from .natnet_protocol import NatNetProtocolError  # noqa: F401
from .natnet_protocol import NatNetVersion  # noqa: F401
from .natnet_frames import RigidBodySample
from .natnet_protocol import ServerInfo  # noqa: F401

__all__ = [
    'enu_rpy_to_ned_quaternion', 'ned_quaternion_to_enu_rpy', 'ned_rpy_to_enu_rpy',
    'FaultConfig', 'FaultStats', 'FaultyTransport',
    'AttitudeSample', 'AttitudeSetpoint', 'CommandResult', 'MavlinkConfig', 'MavlinkEndpoint',
    'MavlinkStats', 'VehicleStatus',
    'NatNetClient', 'NatNetConfig', 'NatNetConnectionError', 'NatNetStats',
    'MocapFrame', 'NatNetProtocolError', 'NatNetVersion', 'RigidBodySample', 'ServerInfo',
]
