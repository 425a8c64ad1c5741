"""Wire protocols of slungload_ros (MAVLink, NatNet); no ROS imports."""

from .attitude_frames import enu_rpy_to_ned_quaternion  # noqa: F401
from .attitude_frames import ned_quaternion_to_enu_rpy  # noqa: F401
from .attitude_frames import ned_rpy_to_enu_rpy  # noqa: F401
