"""Small rclpy helpers of the recorder node and the ros2 stand-ins (``slungload echo/record``).

* Types: :func:`import_type` turns 'pkg/msg/Type' (or 'pkg/Type', 'pkg/srv/Type') into the
  Python class, :func:`type_name` goes back.
* Graph: :func:`wait_for_publishers` polls the rmw graph cache (no spinning needed, discovery
  runs in the middleware's threads); :func:`adapt_qos` chooses a subscription profile that
  every offered publisher profile is compatible with, as ``ros2 topic echo`` and ``ros2 bag
  record`` do: reliable only when every publisher is reliable, transient-local only when
  every publisher is; :func:`qos_spec` converts a profile for metadata.yaml.
* Output: :func:`message_to_yaml` prints a message the way ``ros2 topic echo`` does (block
  YAML, fields in definition order, arrays and strings longer than 128 truncated with
  '...'). io/rate.py does what ``ros2 topic hz`` prints.
"""

import importlib
import sys
import time
from typing import Dict, List, Optional, Sequence

from ..io.bag import BagError, QosSpec, normalize_type

__all__ = ['import_type', 'type_name', 'named_qos', 'adapt_qos', 'qos_spec',
           'wait_for_publishers', 'topic_types', 'message_to_dict', 'message_to_yaml',
           'TRUNCATE_LENGTH']

#: ros2 topic echo's default --truncate-length.
TRUNCATE_LENGTH = 128


def import_type(name: str):
    """The Python class of 'pkg/msg/Type' (also 'pkg/Type' and 'pkg/srv/Type').

    Raises:
        BagError: Malformed name, or the package or type is not installed.
    """
    full = normalize_type(name)
    pkg, kind, cls = full.split('/')
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
        return getattr(module, cls)
    except (ImportError, AttributeError) as exc:
        raise BagError(f'type {full}: not installed ({exc})') from exc


def type_name(cls) -> str:
    """'pkg/msg/Type' of a message (or service) class."""
    module = cls.__module__.split('.')
    return f'{module[0]}/{module[1]}/{cls.__name__}'


def named_qos(name: str):
    """The graph profile of a QoS name: stream/sensor, latched, events/reliable."""
    from ..nodes.qos import EVENTS, LATCHED, STREAM
    key = str(name).strip().lower()
    QosSpec.named(key)
    return {'stream': STREAM, 'sensor': STREAM, 'latched': LATCHED, 'events': EVENTS,
            'reliable': EVENTS}[key]


def adapt_qos(endpoints: Sequence, depth: int = 10):
    """A subscription profile compatible with every publisher's offered profile.

    Args:
        endpoints: ``TopicEndpointInfo`` of the publishers (empty: reliable, volatile).
        depth: History depth of the subscription (a recorder wants a deep queue).
    """
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from ..nodes.qos import profile
    offers = [e.qos_profile for e in endpoints]
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    latched = bool(offers) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                   for q in offers)
    if latched:
        # A late joiner gets up to the publishers' depth of history; keep all of it.
        depth = max(depth, max(int(q.depth) for q in offers))
    return profile(depth, reliable=reliable, latched=latched)


def _duration_ns(d) -> int:
    ns = getattr(d, 'nanoseconds', None)
    return 9223372036854775807 if ns is None or ns <= 0 else int(ns)


def qos_spec(profile) -> QosSpec:
    """An rclpy ``QoSProfile`` as a :class:`QosSpec` (for metadata.yaml).

    Profiles from graph discovery have history 'unknown' and depth 0 (DDS does not announce
    them); they are kept so, as ``ros2 bag record`` writes them.
    """
    return QosSpec(profile.reliability.name.lower(), profile.durability.name.lower(),
                   profile.history.name.lower(), int(profile.depth),
                   _duration_ns(profile.deadline), _duration_ns(profile.lifespan),
                   profile.liveliness.name.lower(),
                   _duration_ns(profile.liveliness_lease_duration))


def topic_types(node, topic: str) -> List[str]:
    """Types the graph reports for a fully qualified topic ([] if unknown)."""
    for name, types in node.get_topic_names_and_types():
        if name == topic:
            return list(types)
    return []


def wait_for_publishers(node, topic: str, timeout_s: Optional[float],
                        poll_s: float = 0.05) -> List:
    """Publishers of ``topic`` (fully qualified), waiting up to ``timeout_s`` (None: forever).

    Returns:
        Their ``TopicEndpointInfo`` list; empty when none appeared in time.
    """
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        infos = node.get_publishers_info_by_topic(topic)
        if infos:
            return list(infos)
        if deadline is not None and time.monotonic() >= deadline:
            return []
        time.sleep(poll_s)


def _plain(value, truncate: Optional[int]):
    if hasattr(value, 'get_fields_and_field_types'):
        return message_to_dict(value, truncate)
    if isinstance(value, str):
        if truncate is not None and len(value) > truncate:
            return value[:truncate] + '...'
        return value
    if isinstance(value, bytes) and len(value) == 1:
        # A ``byte`` field (DiagnosticStatus.level): ros2 topic echo shows it as a
        # one-character string, e.g. "\\0" for OK.
        return value.decode('latin-1')
    if isinstance(value, (bytes, bytearray)):
        value = list(value)
    if hasattr(value, 'tolist'):
        value = value.tolist()
    elif not isinstance(value, list) and hasattr(value, '__len__') and not isinstance(
            value, dict):
        value = list(value)
    if isinstance(value, list):
        items = value if truncate is None else value[:truncate]
        out = [_plain(v, truncate) for v in items]
        if truncate is not None and len(value) > truncate:
            out.append('...')
        return out
    return value


def message_to_dict(msg, truncate: Optional[int] = TRUNCATE_LENGTH) -> Dict[str, object]:
    """Fields of an rclpy message as plain Python values, in definition order."""
    return {name: _plain(getattr(msg, name), truncate)
            for name in msg.get_fields_and_field_types()}


def message_to_yaml(msg, truncate: Optional[int] = TRUNCATE_LENGTH) -> str:
    """The text ``ros2 topic echo`` prints for one message (without the '---' line)."""
    import yaml
    return yaml.dump(message_to_dict(msg, truncate), default_flow_style=False,
                     sort_keys=False, allow_unicode=True, width=sys.maxsize)
