"""Message stamps: builtin_interfaces/Time <-> integer nanoseconds, seconds and MAVLink ms.

Every node and tool converts stamps here, so a stamp means the same everywhere: integer
nanoseconds since the epoch of the clock that stamped it (``sec * 1e9 + nanosec``).
Reading works on anything with ``sec`` and ``nanosec`` (a ROS message, or one that
``rosbags`` deserialised), so the ROS-free tools read bags with the same functions. Building
a ``Time`` imports ``builtin_interfaces`` on first use only, and never rclpy.
"""

from typing import Any

__all__ = ['NS_PER_S', 'stamp_ns', 'stamp_seconds', 'header_ns', 'stamp_ms32', 'time_from_ns',
           'time_from_seconds']

NS_PER_S = 1_000_000_000

_time_type: Any = None


def stamp_ns(stamp) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time`` (or any ``sec``/``nanosec``)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def header_ns(msg) -> int:
    """Integer nanoseconds of a stamped message's ``header.stamp``."""
    return stamp_ns(msg.header.stamp)


def stamp_seconds(stamp) -> float:
    """Seconds of a stamp [s] as a float (``sec + nanosec * 1e-9``).

    Float seconds since the epoch keep about 0.2 us; compare stamps with :func:`stamp_ns`.
    """
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_ms32(stamp) -> int:
    """Milliseconds of a stamp, wrapped to 32 bits (MAVLink ``time_boot_ms``)."""
    return (int(stamp.sec) * 1000 + int(stamp.nanosec) // 1_000_000) & 0xFFFFFFFF


def time_from_ns(ns: int):
    """A ``builtin_interfaces/Time`` of integer nanoseconds (floor division: ns >= 0)."""
    global _time_type
    if _time_type is None:
        # Imported here so that reading stamps (the bag tools) needs no ROS install.
        from builtin_interfaces.msg import Time
        _time_type = Time
    ns = int(ns)
    return _time_type(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def time_from_seconds(t: float):
    """A ``builtin_interfaces/Time`` of seconds [s], rounded to the nearest nanosecond."""
    return time_from_ns(int(round(float(t) * 1e9)))
