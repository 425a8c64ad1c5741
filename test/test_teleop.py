"""teleop as its own process on a pseudo-terminal, against a fake mission in this process.

The fake mission publishes a latched mission/reference and serves the six mission/*
std_srvs/Trigger services (automatic refuses), a probe records mission/goal. Keys written to
the pty master must produce the expected goals and service calls; the terminal must be in
cbreak mode while teleop runs and exactly as before once it quit (by 'q' or by SIGINT).
"""

import os
import select
import signal
import subprocess
import sys
import termios
import threading
import time

from geometry_msgs.msg import PointStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

from slungload_ros.nodes.qos import EVENTS, LATCHED
from slungload_ros.nodes.teleop import parse_keys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOMAIN_ID = 94
EVENTS_ = ('init', 'takeoff', 'manual', 'automatic', 'land', 'kill')


class FakeMission:
    """Latched reference, six Trigger services, and a probe on mission/goal."""

    def __init__(self, context):
        self.node = rclpy.create_node('fake_mission', context=context)
        self.lock = threading.Lock()
        self.calls = []
        self.goals = []
        self.ref_pub = self.node.create_publisher(PointStamped, 'mission/reference', LATCHED)
        self.publish_reference(1.0, 2.0, 1.5)
        for e in EVENTS_:
            self.node.create_service(Trigger, f'mission/{e}', self._handler(e))
        self.node.create_subscription(PointStamped, 'mission/goal', self._on_goal, EVENTS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name='fake-mission')
        self.thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def publish_reference(self, x, y, z):
        msg = PointStamped()
        msg.header.frame_id = 'map'
        msg.point.x, msg.point.y, msg.point.z = x, y, z
        self.ref_pub.publish(msg)

    def _handler(self, event):
        def cb(request, response):
            with self.lock:
                self.calls.append(event)
            response.success = event != 'automatic'
            response.message = f'ok {event}' if response.success else 'refused: not hovering'
            return response
        return cb

    def _on_goal(self, msg):
        with self.lock:
            self.goals.append((msg.header.frame_id, msg.point.x, msg.point.y, msg.point.z))

    def close(self):
        self._stop.set()
        self.thread.join()
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture(scope='module')
def mission():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    fake = FakeMission(ctx)
    yield fake
    fake.close()
    rclpy.shutdown(context=ctx)


class TeleopProcess:
    """``python -m slungload_ros.nodes.teleop`` with a pty as stdin and stdout."""

    def __init__(self, tmp_path):
        self.master, self.slave = os.openpty()
        self.before = termios.tcgetattr(self.slave)
        self.log = open(tmp_path / 'teleop.log', 'w')
        env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHONPATH=ROOT)
        self.proc = subprocess.Popen([sys.executable, '-m', 'slungload_ros.nodes.teleop'],
                                     cwd=ROOT, env=env, stdin=self.slave, stdout=self.slave,
                                     stderr=self.log)
        self.out = ''
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, name='pty-reader')
        self._reader.start()

    def _read(self):
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    return
                with self._lock:
                    self.out += data.decode(errors='replace')

    def text(self):
        with self._lock:
            return self.out

    def wait_for(self, needle, timeout=15.0, start=0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if needle in self.text()[start:]:
                return True
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        return needle in self.text()[start:]

    def key(self, data: bytes):
        os.write(self.master, data)

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        self._stop.set()
        self._reader.join()
        os.close(self.master)
        os.close(self.slave)
        self.log.close()


def _goals(mission):
    with mission.lock:
        return list(mission.goals)


def _wait(pred, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def _press_event(tele, mission, key: bytes, event: str):
    """Press an event key until the service was reachable (discovery may lag)."""
    for _ in range(20):
        mark = len(tele.text())
        tele.key(key)
        assert tele.wait_for(f'{event}: ', start=mark)
        if tele.wait_for(f'{event}: called', timeout=1.0, start=mark):
            assert _wait(lambda: event in mission.calls)
            return mark
        time.sleep(0.3)
    raise AssertionError(f'{event} never reachable:\n{tele.text()}')


def test_parse_keys_arrows_partial_sequences_and_junk():
    assert parse_keys('\x1b[Ar\x1bOB') == (['up', 'r', 'down'], '')
    assert parse_keys('t\x1b[') == (['t'], '\x1b[')
    assert parse_keys('\x1b[1;5C' + 'q') == (['q'], '')      # ctrl+right: dropped whole
    assert parse_keys('\x1b') == ([], '\x1b')
    keys, rest = parse_keys('\x1b[')
    assert keys == [] and parse_keys(rest + 'D') == (['left'], '')


def test_keys_move_the_goal_and_call_the_mission(mission, tmp_path):
    tele = TeleopProcess(tmp_path)
    try:
        assert tele.wait_for('set point starts at mission/reference (1.000, 2.000, 1.500)'), \
            tele.text()
        lflag = termios.tcgetattr(tele.slave)[3]
        assert not lflag & termios.ICANON and not lflag & termios.ECHO   # cbreak while running
        steps = [(b'\x1b[C', (1.1, 2.0, 1.5)), (b'\x1b[A', (1.1, 2.1, 1.5)),
                 (b'r', (1.1, 2.1, 1.6)), (b'f', (1.1, 2.1, 1.5)),
                 (b'\x1b[D', (1.0, 2.1, 1.5)), (b'\x1b[B', (1.0, 2.0, 1.5))]
        for i, (key, want) in enumerate(steps):
            tele.key(key)
            assert _wait(lambda: len(_goals(mission)) > i), tele.text()
            frame, *xyz = _goals(mission)[i]
            assert frame == 'map'
            assert xyz == pytest.approx(want, abs=1e-9), (key, xyz)
        # A new reference from the mission (a waypoint, an accepted goal) is the new base.
        mission.publish_reference(5.0, 5.0, 2.0)
        time.sleep(0.5)
        tele.key(b'\x1b[C')
        assert _wait(lambda: len(_goals(mission)) == len(steps) + 1)
        assert _goals(mission)[-1][1:] == pytest.approx((5.1, 5.0, 2.0), abs=1e-9)

        mark = _press_event(tele, mission, b't', 'takeoff')
        assert tele.wait_for('takeoff: OK ok takeoff', start=mark), tele.text()
        mark = _press_event(tele, mission, b'a', 'automatic')
        assert tele.wait_for('automatic: REFUSED refused: not hovering', start=mark)
        for key, event in ((b'i', 'init'), (b'm', 'manual'), (b'l', 'land'), (b'k', 'kill')):
            mark = _press_event(tele, mission, key, event)
            assert tele.wait_for(f'{event}: OK ok {event}', start=mark)
        with mission.lock:
            assert [c for c in mission.calls if c in ('takeoff', 'automatic', 'init', 'manual',
                                                      'land', 'kill')][-6:] == [
                'takeoff', 'automatic', 'init', 'manual', 'land', 'kill']
        tele.key(b'q')
        assert tele.proc.wait(timeout=10) == 0
        assert termios.tcgetattr(tele.slave) == tele.before          # terminal restored
    finally:
        tele.close()


def test_sigint_quits_and_restores_the_terminal(mission, tmp_path):
    tele = TeleopProcess(tmp_path)
    try:
        assert tele.wait_for('set point starts at mission/reference'), tele.text()
        assert termios.tcgetattr(tele.slave) != tele.before
        tele.proc.send_signal(signal.SIGINT)
        assert tele.proc.wait(timeout=10) == 0
        assert termios.tcgetattr(tele.slave) == tele.before
    finally:
        tele.close()
