"""teleop node: the thesis's keyboard interface (Sec. 4-2) for the mission and Manual mode.

``ros2 run slungload_ros teleop`` (or ``python -m slungload_ros.nodes.teleop``) in a terminal:

* arrows move the Manual set point in x (right +x east, left -x) and y (up +y north, down -y)
  by ``teleop.step_xy_m``; ``r`` / ``f`` raise / lower it by ``teleop.step_z_m``. Each step
  publishes geometry_msgs/PointStamped on ``mission/goal`` (frame ``teleop.frame_id``,
  EVENTS QoS). The set point starts from the current ``mission/reference`` (latched) and
  follows it whenever the mission publishes a new one (an accepted goal, a waypoint); ``g``
  snaps back to it, e.g. after a goal the geofence refused.
* mission events, called asynchronously (the keyboard never waits) with the answer printed
  when it comes: ``i`` init, ``t`` takeoff, ``m`` manual, ``a`` automatic, ``l`` land,
  ``k`` KILL (emergency stop from any state); ``h`` help, ``q`` quit (or Ctrl-C).

The terminal is put in cbreak mode (keys arrive one by one, no echo; Ctrl-C still works) and
restored on every exit path. Without a terminal (stdin a pipe), keys are read as they come.
The terminal is this node's user interface, so it writes its key feedback to stdout; the
usual ROS log goes to stderr as always.
"""

import os
import queue
import select
import sys
import threading
import time
from typing import Dict, List, Optional, Tuple

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from std_srvs.srv import Trigger

from .qos import EVENTS, LATCHED
from .node_hooks import declare_static
from .node_main import StopSignals, run_stoppable

__all__ = ['Teleop', 'RawTerminal', 'KeyReader', 'parse_keys', 'teleop_defaults',
           'EVENT_KEYS', 'MOVE_KEYS', 'HELP', 'main']

#: key -> mission event (service mission/<event>).
EVENT_KEYS = {'i': 'init', 't': 'takeoff', 'm': 'manual', 'a': 'automatic', 'l': 'land',
              'k': 'kill'}
#: key -> unit step (x, y, z); arrows arrive as 'up', 'down', 'left', 'right'.
MOVE_KEYS = {'right': (1, 0, 0), 'left': (-1, 0, 0), 'up': (0, 1, 0), 'down': (0, -1, 0),
             'r': (0, 0, 1), 'f': (0, 0, -1)}
_ARROWS = {'A': 'up', 'B': 'down', 'C': 'right', 'D': 'left'}
HELP = ('keys: arrows x/y, r/f z (Manual set point on mission/goal) | i init, t takeoff, '
        'm manual, a automatic, l land, k KILL | g goal = reference, h help, q quit')


def parse_keys(buffer: str) -> Tuple[List[str], str]:
    """Split typed characters into keys; returns (keys, unfinished rest).

    Arrows are ESC [ A..D (or ESC O A..D in application mode) and become 'up', 'down',
    'right', 'left'; other escape sequences are dropped whole.
    """
    keys = []
    i = 0
    while i < len(buffer):
        c = buffer[i]
        if c != '\x1b':
            keys.append(c)
            i += 1
            continue
        if i + 1 >= len(buffer):
            break                                 # ESC alone so far: wait for the rest
        if buffer[i + 1] not in '[O':
            i += 1                                # a lone ESC: ignore it
            continue
        j = i + 2
        while j < len(buffer) and not ('@' <= buffer[j] <= '~'):
            j += 1
        if j >= len(buffer):
            break                                 # sequence not complete yet
        if j == i + 2 and buffer[j] in _ARROWS:
            keys.append(_ARROWS[buffer[j]])
        i = j + 1
    return keys, buffer[i:]


class RawTerminal:
    """cbreak mode on a terminal file descriptor for a ``with`` block (no-op on a pipe).

    Args:
        fd: File descriptor (stdin).
    """

    def __init__(self, fd: int):
        self.fd = fd
        self._saved = None

    def __enter__(self) -> 'RawTerminal':
        if os.isatty(self.fd):
            import termios
            import tty
            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd, termios.TCSANOW)
        return self

    def restore(self) -> None:
        """Put the saved terminal attributes back (idempotent)."""
        if self._saved is not None:
            import termios
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None

    def __exit__(self, *exc) -> bool:
        self.restore()
        return False


class KeyReader:
    """Reads keys from a file descriptor in a thread and hands them to a callback.

    Args:
        fd: Where keys come from.
        on_key: Called from the reader thread with each key (must be quick and thread-safe).
        on_eof: Called once when the input closes.
    """

    def __init__(self, fd: int, on_key, on_eof=None):
        self.fd = fd
        self._on_key = on_key
        self._on_eof = on_eof
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='teleop-keys', daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Stop and join the thread."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def _run(self) -> None:
        rest = ''
        while not self._stop.is_set():
            ready, _, _ = select.select([self.fd], [], [], 0.1)
            if not ready:
                if rest == '\x1b':
                    rest = ''                     # a lone ESC key press
                continue
            try:
                data = os.read(self.fd, 64)
            except OSError:
                data = b''
            if not data:
                if self._on_eof is not None:
                    self._on_eof()
                return
            keys, rest = parse_keys(rest + data.decode('latin-1'))
            for key in keys:
                self._on_key(key)


def teleop_defaults() -> Dict[str, object]:
    """The schema defaults of the ``teleop.*`` keys."""
    from ..params.schema import defaults_of
    return defaults_of('teleop.')


class Teleop(Node):
    """The teleop node (module docstring).

    Args:
        out: Where key feedback goes (default stdout).
        **kwargs: Passed to rclpy Node (``parameter_overrides``, ``namespace``, ``context``).
    """

    def __init__(self, node_name: str = 'teleop', out=None, **kwargs):
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True,
                         **kwargs)

        declare_static(self, 'teleop', cli_args=kwargs.get('cli_args'))
        gp = self.get_parameter
        self.step_xy = float(gp('teleop.step_xy_m').value)
        self.step_z = float(gp('teleop.step_z_m').value)
        self.timeout_s = float(gp('teleop.service_timeout_s').value)
        self.frame_id = str(gp('teleop.frame_id').value)
        self._out = out or sys.stdout
        self._keys: 'queue.SimpleQueue[str]' = queue.SimpleQueue()
        self.quit_requested = False
        self.goal: Optional[Tuple[float, float, float]] = None
        self.reference: Optional[Tuple[float, float, float]] = None
        self.goals_sent = 0
        self._pending: Dict[int, Tuple[str, float, object]] = {}
        self._goal_pub = self.create_publisher(PointStamped, 'mission/goal', EVENTS)
        self.create_subscription(PointStamped, 'mission/reference', self._on_reference,
                                 LATCHED)
        self._mission_clients = {e: self.create_client(Trigger, f'mission/{e}')
                                 for e in EVENT_KEYS.values()}
        self._wake = self.create_guard_condition(self._drain_keys)
        self.create_timer(0.25, self._check_pending)

    # ---- input (reader thread -> executor) ---------------------------------------------

    def push_key(self, key: str) -> None:
        """Queue a key (thread-safe) and wake the executor."""
        self._keys.put(key)
        self._wake.trigger()

    def input_closed(self) -> None:
        """The keyboard input ended (thread-safe): quit like 'q'."""
        self.push_key('q')

    def say(self, text: str) -> None:
        """One line of feedback on the terminal."""
        self._out.write(text + '\n')
        self._out.flush()

    def _drain_keys(self) -> None:
        while True:
            try:
                key = self._keys.get_nowait()
            except queue.Empty:
                return
            self.handle_key(key)

    def handle_key(self, key: str) -> None:
        """Act on one key (executor thread)."""
        if key in MOVE_KEYS:
            self._move(MOVE_KEYS[key])
        elif key in EVENT_KEYS:
            self._call(EVENT_KEYS[key])
        elif key == 'g':
            if self.reference is None:
                self.say('no mission/reference yet')
            else:
                self.goal = self.reference
                self.say(f'goal = reference {_fmt(self.goal)}')
        elif key in ('h', '?'):
            self.say(HELP)
        elif key in ('q', '\x04'):
            self.quit_requested = True
            self.say('quit')

    # ---- set point ---------------------------------------------------------------------

    def _on_reference(self, msg: PointStamped) -> None:
        ref = (float(msg.point.x), float(msg.point.y), float(msg.point.z))
        first = self.reference is None
        self.reference = ref
        if self.goal != ref:
            self.goal = ref
            if first:
                self.say(f'set point starts at mission/reference {_fmt(ref)}')

    def _move(self, unit) -> None:
        if self.goal is None:
            self.say('no mission/reference yet: cannot move the set point')
            return
        step = (unit[0] * self.step_xy, unit[1] * self.step_xy, unit[2] * self.step_z)
        self.goal = tuple(round(g + s, 9) for g, s in zip(self.goal, step))
        msg = PointStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.frame_id
        msg.point.x, msg.point.y, msg.point.z = self.goal
        self._goal_pub.publish(msg)
        self.goals_sent += 1
        self.say(f'goal {_fmt(self.goal)}')

    # ---- mission events ----------------------------------------------------------------

    def _call(self, event: str) -> None:
        client = self._mission_clients[event]
        name = self.resolve_service_name(f'mission/{event}')
        if not client.service_is_ready():
            self.say(f'{event}: {name} not available')
            return
        future = client.call_async(Trigger.Request())
        self._pending[id(future)] = (event, time.monotonic(), future)
        self.say(f'{event}: called {name}')
        future.add_done_callback(lambda f, e=event: self._answered(e, f))

    def _answered(self, event: str, future) -> None:
        self._pending.pop(id(future), None)
        try:
            r = future.result()
        except Exception as exc:  # noqa: BLE001 - any failure of the call is shown, not raised
            self.say(f'{event}: failed: {exc}')
            return
        if r is None:
            self.say(f'{event}: no answer')
            return
        self.say(f'{event}: {"OK" if r.success else "REFUSED"} {r.message}')

    def _check_pending(self) -> None:
        now = time.monotonic()
        for key, (event, t0, _future) in list(self._pending.items()):
            if now - t0 > self.timeout_s:
                del self._pending[key]
                self.say(f'{event}: no answer after {self.timeout_s:g} s')


def _fmt(p) -> str:
    return '(' + ', '.join(f'{v:.3f}' for v in p) + ')'


def main(args: Optional[List[str]] = None) -> None:
    """``ros2 run slungload_ros teleop`` (keys on this terminal)."""
    run_stoppable(Teleop, _spin_keys, args)


def _spin_keys(node: Teleop, executor, stop: StopSignals) -> None:
    fd = sys.stdin.fileno()
    reader = KeyReader(fd, node.push_key, node.input_closed)
    try:
        with RawTerminal(fd):
            node.say(HELP)
            reader.start()
            while not node.quit_requested and not stop.requested and node.context.ok():
                executor.spin_once(timeout_sec=0.1)
    finally:
        reader.stop()


if __name__ == '__main__':
    main()
