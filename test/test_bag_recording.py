"""BagRecording of io/recording.py: the recorder's queue, writer thread and counters (tier 1).

Real bags (rosbags, mcap) in tmp_path; samples are serialized with the Jazzy typestore, as
the middleware hands them to a raw subscription.
"""

import threading

import pytest

from slungload_ros.io.bag import (BagError, BagWriter, QosSpec, bag_info, jazzy_typestore,
                                  read_bag)
from slungload_ros.io.recording import ERROR, OK, WARN, BagRecording

STRING = 'std_msgs/msg/String'
LATCHED = QosSpec('reliable', 'transient_local', 'keep_last', 1)
STREAM = QosSpec('best_effort', 'volatile', 'keep_last', 5)


def _cdr(text):
    store = jazzy_typestore()
    return bytes(store.serialize_cdr(store.types[STRING](data=text), STRING))


class Log:
    def __init__(self):
        self.lines = []
        self.lock = threading.Lock()

    def __call__(self, level, text):
        with self.lock:
            self.lines.append((level, text))


def _recording(path, offer=lambda topic: None, queue_limit=100, log=None):
    return BagRecording(BagWriter(str(path), 'mcap', open_now=False), queue_limit, offer,
                        log or Log()).start(now=0.0)


def test_samples_are_written_with_the_offer_the_graph_showed(tmp_path):
    rec = _recording(tmp_path / 'bag')
    rec.subscribed('/mission/state', STRING, LATCHED)
    rec.note_offer('/mission/state', [LATCHED, LATCHED], jazzy_typestore().hash_rihs01(STRING))
    assert [rec.put('/mission/state', 1_000 + i, _cdr(s)) for i, s in
            enumerate(['Off', 'Idle'])] == [1, 2]
    rec.close()
    rec.close()                                           # idempotent
    assert [m.data for _, m in read_bag(str(tmp_path / 'bag'))['/mission/state']] == \
        ['Off', 'Idle']
    topic = bag_info(str(tmp_path / 'bag')).topics[0]
    assert topic.count == 2 and len(topic.offered_qos) == 2
    assert topic.offered_qos[0]['durability'] == 'transient_local'
    s = rec.stats()
    assert s.received == {'/mission/state': 2} and s.written == {'/mission/state': 2}


def test_without_an_offer_samples_wait_then_take_the_subscription_profile(tmp_path):
    asked = []

    def offer(topic):
        asked.append(topic)
        return None
    rec = _recording(tmp_path / 'bag', offer)
    rec.subscribed('/a', STRING, STREAM)
    rec.subscribed('/never', STRING, LATCHED)
    rec.put('/a', 5, _cdr('x'))
    rec.close()                          # the close writes what still waits
    assert '/a' in asked
    info = {t.name: t for t in bag_info(str(tmp_path / 'bag')).topics}
    # Every subscribed topic is listed, even one without a message, as ros2 bag record does.
    assert info['/a'].count == 1 and info['/never'].count == 0
    assert info['/a'].offered_qos[0]['reliability'] == 'best_effort'
    assert info['/never'].offered_qos[0]['durability'] == 'transient_local'
    assert rec.summary(['/a', '/never', '/silent']) == (
        f'bag closed: {rec.path}, 1 messages\n  /a: 1 written / 1 received\n'
        '  /never: 0 written / 0 received\n  never published: /silent')


def test_a_full_queue_drops_and_the_health_says_so(tmp_path):
    rec = _recording(tmp_path / 'bag', queue_limit=0)
    rec.subscribed('/a', STRING, STREAM)
    assert rec.put('/a', 1, _cdr('x')) is None
    level, text, values = rec.health(2.0, 0.5)
    assert level == ERROR and text == '1 dropped (queue full), 0 write errors'
    assert values['received'] == 1 and values['written'] == 0
    assert values['messages_per_s'] == pytest.approx(0.5)
    rec.close()
    assert rec.summary().endswith('dropped (queue full): 1')


def test_health_rates_over_each_window_and_warns_when_the_writer_is_behind(tmp_path):
    release = threading.Event()

    def slow_graph(topic):
        # The writer thread waits here with the first sample: the others stay queued.
        release.wait(10.0)
        return (STREAM,), None
    rec = _recording(tmp_path / 'bag', slow_graph, queue_limit=10)
    rec.subscribed('/a', STRING, STREAM)
    try:
        for i in range(7):
            rec.put('/a', i + 1, _cdr('x'))
        level, text, values = rec.health(2.0, 0.5)
        assert values['messages_per_s'] == pytest.approx(3.5)
        assert values['queued'] >= 6 and level == WARN and text.startswith('writer behind: ')
    finally:
        release.set()
    rec.close()                                      # drains the queue
    assert rec.stats().written == {'/a': 7}
    level, text, values = rec.health(4.0, 0.5)       # nothing new in this window
    assert (level, text) == (OK, 'recording 1 topics at 0 msg/s')
    assert values['messages_per_s'] == 0.0 and values['received'] == 7
    assert values['topics_subscribed'] == 1 and values['bag'] == rec.path


def test_a_topic_the_bag_refuses_is_counted_and_logged_not_fatal(tmp_path):
    log = Log()
    rec = _recording(tmp_path / 'bag', lambda t: ((STREAM,), None), log=log)
    rec.subscribed('/bad', STRING, STREAM)
    # A publisher whose type hash is not Jazzy's: the bag refuses the connection.
    rec.note_offer('/bad', [STREAM], 'RIHS01_' + '0' * 64)
    rec.put('/bad', 1, _cdr('x'))
    rec.subscribed('/a', STRING, STREAM)
    rec.put('/a', 2, _cdr('ok'))
    rec.skip('/other', 'my_pkg/msg/Other')
    rec.close()                                      # drains the queue
    assert rec.stats().written == {'/a': 1} and rec.stats().write_errors == 1
    assert [lvl for lvl, t in log.lines if t.startswith('/bad: not recorded')] == ['error']
    assert rec.is_skipped('/other') and rec.stats().skipped == {'/other': 'my_pkg/msg/Other'}


def test_a_bag_that_cannot_be_opened_fails_start(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    with pytest.raises(BagError):
        _recording(blocker / 'bag')
    assert not [t for t in threading.enumerate() if t.name == 'recorder-writer']


def test_a_batch_is_written_in_order_and_names_the_topics_it_starts(tmp_path):
    rec = _recording(tmp_path / 'bag', lambda topic: ((STREAM,), None), queue_limit=1000)
    rec.subscribed('/a', STRING, STREAM)
    rec.subscribed('/b', STRING, STREAM)
    assert rec.put_many([('/a', 1, _cdr('a1')), ('/b', 2, _cdr('b1')),
                         ('/a', 3, _cdr('a2'))]) == ['/a', '/b']
    assert rec.put_many([('/a', 4, _cdr('a3')), ('/b', 5, _cdr('b2'))]) == []
    assert rec.put_many([]) == []
    rec.close()
    bag = read_bag(str(tmp_path / 'bag'))
    assert [m.data for _, m in bag['/a']] == ['a1', 'a2', 'a3']
    assert [m.data for _, m in bag['/b']] == ['b1', 'b2']
    assert rec.stats().received == {'/a': 3, '/b': 2} and rec.queued() == 0


def test_a_batch_beyond_the_queue_limit_keeps_the_oldest_and_counts_the_rest(tmp_path):
    release = threading.Event()

    def slow_graph(topic):
        release.wait(10.0)        # the writer holds its first batch: the queue stays full
        return (STREAM,), None
    rec = _recording(tmp_path / 'bag', slow_graph, queue_limit=3)
    rec.subscribed('/a', STRING, STREAM)
    try:
        assert rec.put_many([('/a', i, _cdr(f'm{i}')) for i in range(1, 6)]) == ['/a']
        assert rec.queued() == 3
        assert rec.put('/a', 6, _cdr('m6')) is None
        assert rec.health(1.0, 0.5)[0] == ERROR
    finally:
        release.set()
    rec.close()
    assert [m.data for _, m in read_bag(str(tmp_path / 'bag'))['/a']] == ['m1', 'm2', 'm3']
    s = rec.stats()
    assert s.received == {'/a': 6} and s.written == {'/a': 3} and s.dropped_queue_full == 3
