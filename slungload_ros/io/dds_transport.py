"""The DDS transport of the graph's processes: UDP, never Fast DDS shared memory (no ROS).

Fast DDS 2.14 (the Jazzy wheels) opens the shared-memory port of a newly discovered
participant on its first send there, and checks that port's listeners: one that has not
answered yet is waited for in steps of a third of a second (a third of
``healthy_check_timeout_ms``, 1 s), and the send, with every other send of the process,
waits too. A ``ros2`` command started on a busy ground station is exactly such a listener,
and the estimator or the simulator then published nothing for 0.23-0.36 s (docs/results.md,
"Participants joining a flight"), longer than the mission's estimate timeout. Over UDP a
send to a participant that does not read is a datagram the kernel drops.

:func:`graph_dds_environment` gives the variables a graph process sets before
``rclpy.init``:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (what ``slungload fly``, start_graph.sh and the
  launch file set): rmw_fastrtps would add shared memory itself, so the range becomes
  ``SYSTEM_DEFAULT`` and the profile ``config/fastdds_loopback.xml`` (UDP on 127.0.0.1,
  the loopback as a static peer) keeps the traffic on this machine as LOCALHOST does.
* ``SUBNET``, ``SYSTEM_DEFAULT`` or unset: Fast DDS's own transports, UDP only
  (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``).
* ``OFF`` (one process, the in-process tests), another RMW, or a Fast DDS profile or
  transport choice of the user's own (``FASTRTPS_DEFAULT_PROFILES_FILE``,
  ``FASTDDS_DEFAULT_PROFILES_FILE``, ``FASTDDS_BUILTIN_TRANSPORTS``): nothing changes.

Participants that are not part of the graph (``ros2`` commands, ``slungload call``) keep
their defaults and reach the graph over UDP.
"""

import os
import sys
from typing import Dict, Mapping, MutableMapping, Optional

__all__ = ['graph_dds_environment', 'apply_graph_dds_environment', 'LOOPBACK_PROFILE']

#: The Fast DDS profile of the LOCALHOST range, in the config folder.
LOOPBACK_PROFILE = 'fastdds_loopback.xml'
_USER_CHOICES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_BUILTIN_TRANSPORTS')


def _range(env: Mapping[str, str]) -> Optional[str]:
    """The discovery range the graph's choice follows, or None where it leaves things alone
    (another RMW, or a Fast DDS choice of the user's own)."""
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    if any(env.get(k) for k in _USER_CHOICES):
        return None
    rng = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper()
    if not rng and env.get('ROS_LOCALHOST_ONLY') == '1':
        rng = 'LOCALHOST'
    return rng


def graph_dds_environment(env: Mapping[str, str], config_dir: str) -> Dict[str, str]:
    """The variables to set in a graph process before ``rclpy.init`` (module docstring).

    Args:
        env: The process environment.
        config_dir: Folder holding :data:`LOOPBACK_PROFILE` (the installed config).

    Returns:
        Variable -> value; empty when nothing changes.
    """
    rng = _range(env)
    if rng == 'LOCALHOST':
        profile = os.path.join(config_dir, LOOPBACK_PROFILE)
        if not os.path.isfile(profile):
            return {}
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
                'FASTRTPS_DEFAULT_PROFILES_FILE': profile}
    if rng in ('', 'SUBNET', 'SYSTEM_DEFAULT'):
        return {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
    return {}


def apply_graph_dds_environment(env: Optional[MutableMapping[str, str]] = None
                                ) -> Dict[str, str]:
    """Set :func:`graph_dds_environment` in ``env`` (default ``os.environ``); returns it.

    Call before ``rclpy.init``: the middleware reads the variables when the participant is
    created.
    """
    from ..core.params import default_config_dir
    env = os.environ if env is None else env
    config_dir = default_config_dir()
    changes = graph_dds_environment(env, config_dir)
    if not changes and _range(env) == 'LOCALHOST':
        # Before rclpy.init there is no ROS logger yet.
        print(f'dds: {LOOPBACK_PROFILE} is not in {config_dir}: this process uses Fast '
              'DDS shared memory, and a participant that joins slowly can hold up its '
              'publishing (reinstall the package)', file=sys.stderr)
    env.update(changes)
    return changes
