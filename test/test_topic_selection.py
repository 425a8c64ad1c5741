"""TopicSelection and the QoS helpers of io/topic_selection.py (tier 1, no ROS)."""

import re

import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.io.bag import BagError, QosSpec
from slungload_ros.io.topic_selection import (TopicSelection, default_bag_name,
                                              default_topics, offers_satisfy, qos_text)


def _resolve(name):
    # What rclpy's resolve_topic_name does in namespace /uav1.
    return name if name.startswith('/') else f'/uav1/{name}'


def test_names_resolve_in_the_namespace_and_patterns_match_the_graph():
    sel = TopicSelection.parse(['mocap/quad/pose:geometry_msgs/msg/PoseStamped:stream',
                                '/diagnostics', 'extra/*', '/abs/?', ''], _resolve, '/uav1/')
    assert list(sel.specs) == ['/uav1/mocap/quad/pose', '/diagnostics']
    assert list(sel.patterns) == ['/uav1/extra/*', '/abs/?']
    assert sel.specs['/uav1/mocap/quad/pose'].qos == 'stream'
    graph = ['/uav1/extra/one', '/extra/two', '/abs/x', '/abs/xy', '/diagnostics']
    wanted = sel.wanted(lambda: graph)
    assert list(wanted) == ['/uav1/mocap/quad/pose', '/diagnostics', '/uav1/extra/one',
                            '/abs/x']
    assert wanted['/diagnostics'] is sel.specs['/diagnostics']
    assert wanted['/abs/x'].msgtype in ('', None)
    assert sel.describe() == '/uav1/mocap/quad/pose, /diagnostics, /uav1/extra/*, /abs/?'


def test_plain_names_never_ask_the_graph_and_all_topics_takes_every_one():
    def no_graph():
        raise AssertionError('the graph was asked')
    sel = TopicSelection.parse(['a', 'b'], _resolve, '/uav1')
    assert not sel.needs_graph and list(sel.wanted(no_graph)) == ['/uav1/a', '/uav1/b']
    every = TopicSelection.parse([''], _resolve, '/', all_topics=True)
    assert every.needs_graph and every.describe() == 'all topics'
    assert list(every.wanted(lambda: ['/x', '/y'])) == ['/x', '/y']


def test_nothing_to_record_and_malformed_specs_are_refused():
    with pytest.raises(ParameterError, match='nothing to record'):
        TopicSelection.parse([''], _resolve, '/')
    with pytest.raises(BagError):
        TopicSelection.parse(['x:not a type'], _resolve, '/')


def test_offers_satisfy_the_request_as_dds_matches():
    reliable, best_effort = QosSpec('reliable'), QosSpec('best_effort')
    latched = QosSpec('reliable', 'transient_local', depth=1)
    assert offers_satisfy(best_effort, [reliable, best_effort])
    assert offers_satisfy(reliable, [reliable, latched])
    assert not offers_satisfy(reliable, [reliable, best_effort])
    assert offers_satisfy(latched, [latched])
    assert not offers_satisfy(latched, [latched, reliable])
    assert offers_satisfy(latched, [])
    assert qos_text(latched) == '(reliable, transient_local, depth 1)'
    assert qos_text(QosSpec('best_effort', depth=5)) == '(best_effort, volatile, depth 5)'


def test_defaults():
    assert re.fullmatch(r'rosbag2_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d', default_bag_name())
    assert '/diagnostics' in [t.split(':')[0] for t in default_topics()]
