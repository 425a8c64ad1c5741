"""Which topics the recorder records, and how it compares QoS profiles, without ROS.

The recorder's ``topics`` are ``name[:pkg/msg/Type[:qos]]`` (io/bag.py,
:func:`~slungload_ros.io.bag.parse_topic_spec`): plain names, resolved in the node's
namespace, and glob patterns (``extra/*``), matched against the topics the graph shows;
``all_topics`` takes every one. :class:`TopicSelection` holds them and says, for the graph's
topic names of the moment, which topics are wanted. The QoS helpers compare the
subscription's request with the publishers' offers as :class:`~slungload_ros.io.bag.QosSpec`.
"""

import datetime
import fnmatch
from typing import Callable, Dict, Iterable, List, Sequence

from ..core.errors import ParameterError
from ..params.schema import default_of
from .bag import QosSpec, TopicSpec, parse_topic_spec

__all__ = ['TopicSelection', 'default_topics', 'default_bag_name', 'offers_satisfy',
           'qos_text']

_GLOB_CHARS = '*?['


def default_topics() -> List[str]:
    """The schema default of ``topics`` (the list config/recorder.yaml also holds)."""
    return list(default_of('topics'))


def default_bag_name() -> str:
    """'rosbag2_YYYY_MM_DD-HH_MM_SS', the folder name ``ros2 bag record`` picks."""
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def offers_satisfy(request: QosSpec, offers: Iterable[QosSpec]) -> bool:
    """True when every publisher's offer satisfies the subscription's request.

    A reliable request needs reliable offers, a transient-local request transient-local
    ones (the DDS rules that matter for a recorder).
    """
    for offer in offers:
        if request.reliability == 'reliable' and offer.reliability != 'reliable':
            return False
        if request.durability == 'transient_local' and offer.durability != 'transient_local':
            return False
    return True


def qos_text(q: QosSpec) -> str:
    """'(reliable, volatile, depth 10)': a subscription profile in a log line."""
    rel = 'reliable' if q.reliability == 'reliable' else 'best_effort'
    dur = 'transient_local' if q.durability == 'transient_local' else 'volatile'
    return f'({rel}, {dur}, depth {q.depth})'


class TopicSelection:
    """The recorder's topics: fully qualified names, patterns, or all.

    Args:
        specs: Fully qualified name -> spec of each plain name.
        patterns: Fully qualified glob -> spec of each pattern.
        all_topics: Record every topic the graph shows.

    Raises:
        ParameterError: Nothing to record.
    """

    def __init__(self, specs: Dict[str, TopicSpec], patterns: Dict[str, TopicSpec],
                 all_topics: bool = False):
        if not specs and not patterns and not all_topics:
            raise ParameterError('topics: empty and all_topics is false: nothing to record')
        self.specs = dict(specs)
        self.patterns = dict(patterns)
        self.all_topics = bool(all_topics)

    @classmethod
    def parse(cls, texts: Sequence[str], resolve: Callable[[str], str], namespace: str,
              all_topics: bool = False) -> 'TopicSelection':
        """Parse the ``topics`` parameter.

        Args:
            texts: ``name[:pkg/msg/Type[:qos]]`` each; blank ones are skipped (rclpy has no
                empty string array, so the YAML writes one as ``['']``).
            resolve: Fully qualifies a plain name (the node's ``resolve_topic_name``; it may
                raise for an invalid name).
            namespace: The node's namespace, which relative patterns are put under.
            all_topics: Record every topic the graph shows.

        Raises:
            BagError: A malformed spec.
            ParameterError: Nothing to record.
        """
        specs: Dict[str, TopicSpec] = {}
        patterns: Dict[str, TopicSpec] = {}
        for text in texts or []:
            if not str(text).strip():
                continue
            spec = parse_topic_spec(text)
            if any(c in spec.name for c in _GLOB_CHARS):
                pattern = spec.name
                if not pattern.startswith('/'):
                    pattern = f'{namespace.rstrip("/")}/{pattern}'
                patterns[pattern] = spec
            else:
                specs[resolve(spec.name)] = spec
        return cls(specs, patterns, all_topics)

    @property
    def needs_graph(self) -> bool:
        """True when the wanted topics depend on the graph (patterns or all topics)."""
        return self.all_topics or bool(self.patterns)

    def wanted(self, graph_topics: Callable[[], Iterable[str]]) -> Dict[str, TopicSpec]:
        """Every topic to record now: the plain names, and the graph's matching topics.

        Args:
            graph_topics: Returns the graph's topic names; called only when
                :attr:`needs_graph`.

        Returns:
            Fully qualified name -> spec (a matched topic gets a spec without type or QoS).
        """
        wanted = dict(self.specs)
        if self.needs_graph:
            for name in graph_topics():
                if name in wanted:
                    continue
                if self.all_topics or any(fnmatch.fnmatchcase(name, pat)
                                          for pat in self.patterns):
                    wanted[name] = TopicSpec(name)
        return wanted

    def describe(self) -> str:
        """'all topics' or the names and patterns, for the start-up log line."""
        return 'all topics' if self.all_topics else ', '.join([*self.specs, *self.patterns])
