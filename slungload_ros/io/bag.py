"""rosbag2 folders without rosbag2: writing, reading and summaries with ``rosbags`` (no ROS).

The recorder node and ``slungload record`` write through :class:`BagWriter`, the plots and the
tests read through :func:`read_bag`. A folder written here is what ``ros2 bag record`` writes
on Jazzy: ``metadata.yaml`` version 9 (``offered_qos_profiles`` as a list, the type
description hash of every topic) and one storage file (``<folder>.mcap`` or
``<folder>.db3``, listed in the metadata; no splitting) holding, per type, its ``ros2msg``
definition from the built-in Jazzy typestore of rosbags, and the CDR bytes exactly as they
came off the wire. So ``ros2 bag info`` and ``ros2 bag play`` of a real install accept it
(msg_docs/tools.md).

Topic specifications (``config/recorder.yaml``, ``slungload record --topics``) are
``name``, ``name:pkg/msg/Type`` or ``name:pkg/msg/Type:qos``; see :func:`parse_topic_spec`.
"""

from dataclasses import dataclass
import functools
import os
import time
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from ..core.errors import SlungLoadError

__all__ = ['BagError', 'QosSpec', 'TopicSpec', 'BagWriter', 'TopicSummary', 'BagInfo',
           'STORAGES', 'QOS_NAMES', 'BAG_VERSION', 'normalize_type', 'parse_topic_spec',
           'jazzy_typestore', 'known_type', 'read_bag', 'bag_info', 'format_bag_info',
           'qos_to_dict', 'Messages', 'message_times']

#: Storage plugins, as ``ros2 bag record -s`` names them; mcap is the Jazzy default.
STORAGES = ('mcap', 'sqlite3')
#: Named QoS of a topic spec: the graph's three profiles (nodes/qos.py) and their aliases.
QOS_NAMES = ('stream', 'sensor', 'latched', 'events', 'reliable')
#: metadata.yaml version that Jazzy's rosbag2 writes.
BAG_VERSION = 9

_INFINITE_NS = 9223372036854775807


class BagError(SlungLoadError):
    """A bag cannot be written or read (exists, bad spec, unknown type, unreadable)."""


def normalize_type(name: str) -> str:
    """'geometry_msgs/PoseStamped' or 'geometry_msgs/msg/PoseStamped' -> the latter.

    Raises:
        BagError: Not ``pkg/Type`` or ``pkg/msg|srv|action/Type``.
    """
    parts = [p for p in str(name).strip().split('/') if p]
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] not in ('msg', 'srv', 'action') or not all(
            p.replace('_', '').isalnum() for p in parts):
        raise BagError(f'type {name!r}: expected pkg/msg/Type')
    return '/'.join(parts)


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile without rclpy (what metadata.yaml stores per publisher).

    Attributes:
        reliability: 'reliable' or 'best_effort'.
        durability: 'volatile' or 'transient_local'.
        history: 'keep_last' or 'keep_all'.
        depth: History depth.
        deadline_ns, lifespan_ns, liveliness_lease_ns: Durations [ns]; the maximum int64 is
            "infinite", as rmw reports it.
        liveliness: 'automatic', 'manual_by_topic' or 'system_default'.
    """

    reliability: str = 'reliable'
    durability: str = 'volatile'
    history: str = 'keep_last'
    depth: int = 10
    deadline_ns: int = _INFINITE_NS
    lifespan_ns: int = _INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_ns: int = _INFINITE_NS

    @classmethod
    def named(cls, name: str) -> 'QosSpec':
        """The profiles of nodes/qos.py by name (STREAM, LATCHED, EVENTS; see QOS_NAMES)."""
        key = str(name).strip().lower()
        if key in ('stream', 'sensor'):
            return cls('best_effort', 'volatile', 'keep_last', 5)
        if key == 'latched':
            return cls('reliable', 'transient_local', 'keep_last', 1)
        if key in ('events', 'reliable'):
            return cls('reliable', 'volatile', 'keep_last', 10)
        raise BagError(f'qos {name!r}: expected one of {", ".join(QOS_NAMES)}')

    def to_rosbags(self):
        """The rosbags ``Qos`` tuple of this profile."""
        from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                        QosReliability, QosTime)

        def t(ns):
            return QosTime(*divmod(int(ns), 1_000_000_000))

        def enum(kind, value):
            try:
                return kind.__members__[str(value).upper()]
            except KeyError:
                return kind.UNKNOWN
        return Qos(enum(QosHistory, self.history), int(self.depth),
                   enum(QosReliability, self.reliability),
                   enum(QosDurability, self.durability), t(self.deadline_ns),
                   t(self.lifespan_ns), enum(QosLiveliness, self.liveliness),
                   t(self.liveliness_lease_ns), False)


def qos_to_dict(q: QosSpec) -> dict:
    """The metadata.yaml (version 9) form of one offered profile."""
    from rosbags.rosbag2.metadata import dump_qos_v9
    return dump_qos_v9([q.to_rosbags()])[0]


@dataclass(frozen=True)
class TopicSpec:
    """One topic to record.

    Attributes:
        name: Topic name as given (relative names resolve in the node's namespace).
        msgtype: 'pkg/msg/Type', or '' to take it from the graph.
        qos: Named QoS ('stream', 'latched', ...) to subscribe with before a publisher is
            seen, or '' to wait for a publisher and adapt to its offer.
    """

    name: str
    msgtype: str = ''
    qos: str = ''


def parse_topic_spec(text: str) -> TopicSpec:
    """'name', 'name:pkg/msg/Type' or 'name:pkg/msg/Type:qos' to a :class:`TopicSpec`.

    Topic names cannot contain ':', so the separator is unambiguous.

    Raises:
        BagError: Empty name, a bad type or an unknown QoS name.
    """
    parts = [p.strip() for p in str(text).split(':')]
    if not parts[0] or len(parts) > 3:
        raise BagError(f'topic {text!r}: expected name[:pkg/msg/Type[:qos]]')
    msgtype = normalize_type(parts[1]) if len(parts) > 1 and parts[1] else ''
    qos = parts[2].lower() if len(parts) > 2 else ''
    if qos:
        QosSpec.named(qos)
    if qos and not msgtype:
        raise BagError(f'topic {text!r}: a QoS needs the type too')
    return TopicSpec(parts[0], msgtype, qos)


@functools.lru_cache(maxsize=1)
def jazzy_typestore():
    """The rosbags typestore of ROS 2 Jazzy (message definitions and RIHS01 hashes)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def known_type(msgtype: str) -> bool:
    """True when the Jazzy typestore knows ``pkg/msg/Type`` (so it can be recorded)."""
    return normalize_type(msgtype) in jazzy_typestore().types


class BagWriter:
    """A rosbag2 folder being written (one storage file, metadata on :meth:`close`).

    Not thread-safe, and bound to one thread: the sqlite3 storage refuses to be used from
    another thread than the one that opened it. The recorder therefore creates it with
    ``open_now=False`` and opens, writes and closes it in its writer thread.

    Args:
        path: Bag folder to create; must not exist (as ``ros2 bag record -o``).
        storage: 'mcap' (Jazzy's default) or 'sqlite3'.
        version: metadata.yaml version, 8 or 9 (Jazzy writes 9).
        open_now: Create the folder and the storage file now (else :meth:`open` later).

    Raises:
        BagError: The folder exists, cannot be created, or the storage is unknown.
    """

    def __init__(self, path: str, storage: str = 'mcap', version: int = BAG_VERSION,
                 open_now: bool = True):
        from rosbags.rosbag2 import StoragePlugin, Writer
        if storage not in STORAGES:
            raise BagError(f'storage {storage!r}: expected one of {", ".join(STORAGES)}')
        if os.path.exists(path):
            raise BagError(f'{path}: exists already, not overwriting (choose another -o)')
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self.path = os.path.abspath(path)
        self.storage = storage
        self._writer = Writer(self.path, version=version, storage_plugin=plugin)
        self._opened_ns = 0
        self._conns: Dict[str, object] = {}
        self.counts: Dict[str, int] = {}
        self.opened = False
        self.closed = False
        if open_now:
            self.open()

    def open(self) -> None:
        """Create the folder and the storage file (in the thread that will write)."""
        from rosbags.rosbag2 import WriterError
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f'{self.path}: {exc}') from exc
        self._opened_ns = time.time_ns()
        self.opened = True

    def has_topic(self, topic: str) -> bool:
        """True when ``topic`` (fully qualified) has a connection."""
        return topic in self._conns

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[QosSpec] = (),
                  rihs01: Optional[str] = None) -> None:
        """Register a topic with its type definition and the publishers' offered QoS.

        Args:
            topic: Fully qualified name ('/mocap/quad/pose').
            msgtype: 'pkg/msg/Type' known to the Jazzy typestore.
            offered_qos: The offered profile of each publisher (metadata.yaml).
            rihs01: Type hash reported by the graph; checked against the typestore's.

        Raises:
            BagError: Unknown type, a hash that differs from Jazzy's, or a topic added twice.
        """
        msgtype = normalize_type(msgtype)
        store = jazzy_typestore()
        if msgtype not in store.types:
            raise BagError(f'{topic}: type {msgtype} is not in the Jazzy typestore')
        if topic in self._conns:
            raise BagError(f'{topic}: added twice')
        ours = store.hash_rihs01(msgtype)
        if rihs01 and rihs01.startswith('RIHS01_') and rihs01 != ours:
            raise BagError(f'{topic}: {msgtype} hash {rihs01} differs from Jazzy {ours}')
        self._conns[topic] = self._writer.add_connection(
            topic, msgtype, typestore=store,
            offered_qos_profiles=[q.to_rosbags() for q in offered_qos])
        self.counts[topic] = 0

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Append one serialized (CDR) message received at ``t_ns`` [ns since epoch]."""
        self._writer.write(self._conns[topic], int(t_ns), data)
        self.counts[topic] += 1

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml (idempotent)."""
        if self.opened and not self.closed:
            self.closed = True
            if not any(self.counts.values()):
                # An empty bag starts and ends when it was opened (rosbags would write the
                # int64 maximum as its start).
                self._writer.min_timestamp = self._writer.max_timestamp = self._opened_ns
            self._writer.close()

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


Messages = Dict[str, List[Tuple[int, object]]]


def message_times(path: str) -> Dict[str, List[int]]:
    """The receive times [ns since epoch] of every message of a bag, per topic, undecoded.

    For counts and rates (``slungload bench graph``), where decoding each message would cost
    more than the figure is worth.

    Raises:
        BagError: Not a readable bag.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from pathlib import Path
    out: Dict[str, List[int]] = {}
    try:
        with AnyReader([Path(path)], default_typestore=jazzy_typestore()) as reader:
            for c in reader.connections:
                out.setdefault(c.topic, [])
            for conn, t_ns, _raw in reader.messages(connections=reader.connections):
                out[conn.topic].append(int(t_ns))
    except (AnyReaderError, OSError, ValueError, KeyError) as exc:
        raise BagError(f'{path}: cannot read bag: {exc}') from exc
    return out


def read_bag(path: str, topics: Optional[Iterable[str]] = None) -> Messages:
    """Every message of a rosbag2 folder (or storage file), decoded, in time order per topic.

    Types come from the bag's own definitions, so a bag recorded elsewhere reads too.

    Args:
        path: Bag folder (with metadata.yaml) or a single .mcap/.db3 file.
        topics: Only these fully qualified topics (None: all).

    Returns:
        topic -> list of (receive time [ns since epoch], message); messages are rosbags
        dataclasses with the ROS field names (arrays as numpy arrays).

    Raises:
        BagError: Not a readable bag.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from pathlib import Path
    want = None if topics is None else set(topics)
    out: Messages = {}
    try:
        with AnyReader([Path(path)], default_typestore=jazzy_typestore()) as reader:
            conns = [c for c in reader.connections if want is None or c.topic in want]
            for c in conns:
                out.setdefault(c.topic, [])
            for conn, t_ns, raw in reader.messages(connections=conns):
                out[conn.topic].append((int(t_ns), reader.deserialize(raw, conn.msgtype)))
    except (AnyReaderError, OSError, ValueError, KeyError) as exc:
        raise BagError(f'{path}: cannot read bag: {exc}') from exc
    for items in out.values():
        items.sort(key=lambda item: item[0])
    return out


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: name, type, message count, serialization, offered QoS."""

    name: str
    msgtype: str
    count: int
    serialization_format: str
    offered_qos: Tuple[dict, ...]


@dataclass(frozen=True)
class BagInfo:
    """What ``ros2 bag info`` shows (from metadata.yaml)."""

    path: str
    version: int
    storage: str
    files: Tuple[str, ...]
    size_bytes: int
    start_ns: int
    duration_ns: int
    message_count: int
    topics: Tuple[TopicSummary, ...]


def bag_info(path: str) -> BagInfo:
    """Read a bag folder's metadata.yaml.

    Raises:
        BagError: No metadata.yaml, or not rosbag2 metadata.
    """
    import yaml
    meta_path = os.path.join(path, 'metadata.yaml')
    try:
        with open(meta_path) as fh:
            meta = yaml.safe_load(fh)['rosbag2_bagfile_information']
        topics = []
        for entry in meta['topics_with_message_count']:
            tm = entry['topic_metadata']
            qos = tm.get('offered_qos_profiles') or []
            if isinstance(qos, str):
                qos = yaml.safe_load(qos) or []
            topics.append(TopicSummary(tm['name'], tm['type'], int(entry['message_count']),
                                       tm['serialization_format'], tuple(qos)))
        files = tuple(meta['relative_file_paths'])
        size = sum(os.path.getsize(os.path.join(path, f)) for f in files
                   if os.path.exists(os.path.join(path, f)))
        return BagInfo(os.path.abspath(path), int(meta['version']),
                       str(meta['storage_identifier']), files, size,
                       int(meta['starting_time']['nanoseconds_since_epoch']),
                       int(meta['duration']['nanoseconds']), int(meta['message_count']),
                       tuple(topics))
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise BagError(f'{path}: not a rosbag2 folder ({exc})') from exc


def format_bag_info(info: BagInfo) -> str:
    """The summary in the layout of ``ros2 bag info``."""
    import datetime

    def when(ns):
        dt = datetime.datetime.fromtimestamp(ns / 1e9)
        return f'{dt.strftime("%b %d %Y %H:%M:%S.%f")[:-3]} ({ns // 10**9}.{ns % 10**9:09d})'
    lines = [f'Files:             {info.files[0] if info.files else ""}']
    lines += [f'                   {f}' for f in info.files[1:]]
    lines += [f'Bag size:          {info.size_bytes / 1024:.1f} KiB',
              f'Storage id:        {info.storage}',
              f'Duration:          {info.duration_ns // 10**9}.{info.duration_ns % 10**9:09d}s',
              f'Start:             {when(info.start_ns)}',
              f'End:               {when(info.start_ns + info.duration_ns)}',
              f'Messages:          {info.message_count}']
    for i, t in enumerate(info.topics):
        head = 'Topic information: ' if i == 0 else '                   '
        lines.append(f'{head}Topic: {t.name} | Type: {t.msgtype} | Count: {t.count} | '
                     f'Serialization Format: {t.serialization_format}')
    if not info.topics:
        lines.append('Topic information: ')
    return '\n'.join(lines)
