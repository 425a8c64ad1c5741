"""Wire protocols of slungload_ros (MAVLink, NatNet); no ROS imports."""

from .attitude_frames import enu_rpy_to_ned_quaternion  # noqa: F401
from .attitude_frames import ned_quaternion_to_enu_rpy  # noqa: F401
from .attitude_frames import ned_rpy_to_enu_rpy  # noqa: F401
from .faults import FaultConfig  # noqa: F401
from .faults import FaultStats  # noqa: F401
from .faults import FaultyTransport  # noqa: F401
from .mavlink_endpoint import AttitudeSample  # noqa: F401
from .mavlink_endpoint import AttitudeSetpoint  # noqa: F401
from .mavlink_endpoint import CommandResult  # noqa: F401
from .mavlink_endpoint import MavlinkConfig  # noqa: F401
from .mavlink_endpoint import MavlinkEndpoint  # noqa: F401
from .mavlink_endpoint import MavlinkStats  # noqa: F401
from .mavlink_endpoint import VehicleStatus  # noqa: F401
