"""`slungload call`, `echo` and `topics`: ``ros2 service call``, ``ros2 topic echo/hz/list``.

For a machine with rclpy but no ros2 CLI. Names are relative to ``--ns`` (a namespaced
vehicle), as the nodes' own names are. The QoS of ``echo`` and ``topics --rates`` follows
the publishers' offered profiles (``get_publishers_info_by_topic``): best effort when any
publisher is best effort, transient-local when all are, so both the STREAM and the LATCHED
topics of the graph print; ``--qos`` overrides it.

Exit status:
    call:   0 success=True; 1 success=False (the reason is printed); 2 the service is not
            available or did not answer within ``--timeout``, or it is not a std_srvs/Trigger.
    echo:   0 printed what was asked (or stopped by Ctrl-C after messages); 2 the topic did not
            appear or no message came within ``--timeout``.
    topics: 0.
    Ctrl-C before anything happened: 130.
"""

import os
import sys
import time
from typing import Callable, Optional

__all__ = ['register', 'run_call', 'run_echo', 'run_topics', 'CliSession']

_QOS_CHOICES = ('sensor', 'latched', 'reliable')


def register(sub) -> None:
    from .common import add_namespace_arg
    c = sub.add_parser('call', help='call a std_srvs/Trigger service (ros2 service call)')
    c.add_argument('service', help='e.g. mission/takeoff (relative to --ns)')
    c.add_argument('--timeout', type=float, default=5.0, metavar='S',
                   help='wait this long for the service and for its answer (default 5)')
    add_namespace_arg(c)
    c.add_argument('--json', action='store_true',
                   help='print {"service", "success", "message"} instead (same exit codes)')
    c.set_defaults(func=run_call)

    e = sub.add_parser('echo', help='print messages of a topic (ros2 topic echo / hz)')
    e.add_argument('topic', help='e.g. mission/state (relative to --ns)')
    e.add_argument('--once', action='store_true', help='print one message and exit')
    e.add_argument('--count', type=int, default=0, metavar='N',
                   help='exit after N messages (0: until Ctrl-C)')
    e.add_argument('--rate', action='store_true',
                   help='print the measured rate every second instead (ros2 topic hz)')
    e.add_argument('--qos', choices=_QOS_CHOICES, default=None,
                   help='subscribe with this profile instead of adapting to the publishers')
    e.add_argument('--timeout', type=float, default=None, metavar='S',
                   help='exit 2 when the topic or a first message does not come within S')
    e.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after S seconds')
    e.add_argument('--type', default=None, metavar='pkg/msg/Type',
                   help='message type (default: from the graph)')
    e.add_argument('--truncate-length', type=int, default=128, metavar='N',
                   help='truncate arrays and strings longer than N (ros2 default 128)')
    add_namespace_arg(e)
    e.add_argument('--json', action='store_true',
                   help='one JSON object per message (per second with --rate)')
    e.set_defaults(func=run_echo)

    t = sub.add_parser('topics', help='topics with types, optionally measured rates '
                       '(ros2 topic list -t, ros2 topic hz)')
    t.add_argument('--rates', type=float, default=0.0, metavar='S',
                   help='measure every rate for S seconds')
    t.add_argument('--wait', type=float, default=3.0, metavar='S',
                   help='discovery time before listing (default 3)')
    add_namespace_arg(t, 'only topics under this namespace')
    t.add_argument('--json', action='store_true')
    t.set_defaults(func=run_topics)


class CliSession:
    """One rclpy context, node and executor for a command; spinning always with timeouts.

    rclpy's signal handlers are not installed, so Ctrl-C is an ordinary KeyboardInterrupt
    between two short waits, never a context torn down under a running executor.

    Args:
        command: For the node name ('slungload_<command>_<pid>').
        namespace: Namespace relative names resolve in.
    """

    def __init__(self, command: str, namespace: str = ''):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'slungload_{command}_{os.getpid()}',
                                      namespace=namespace or '', context=self.context,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin(self, seconds: Optional[float], until: Optional[Callable[[], bool]] = None,
             step: float = 0.1) -> bool:
        """Spin for ``seconds`` (None: forever) or until ``until()``; True if it came true."""
        deadline = None if seconds is None else time.monotonic() + seconds
        while True:
            if until is not None and until():
                return True
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return False
            self.executor.spin_once(timeout_sec=step if left is None else min(step, left))

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> 'CliSession':
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def _err(command: str, text: str) -> None:
    print(f'slungload {command}: {text}', file=sys.stderr, flush=True)


# ---- call ----------------------------------------------------------------------------


def run_call(args) -> int:
    from std_srvs.srv import Trigger
    with CliSession('call', args.ns) as s:
        name = s.node.resolve_service_name(args.service)
        client = s.node.create_client(Trigger, name)
        t0 = time.monotonic()
        if not s.spin(args.timeout, client.service_is_ready):
            types = dict(s.node.get_service_names_and_types()).get(name)
            if types and 'std_srvs/srv/Trigger' not in types:
                _err('call', f'{name} is a {", ".join(types)}, not std_srvs/srv/Trigger')
            else:
                _err('call', f'service {name} not available after {args.timeout:g} s')
            return 2
        request = Trigger.Request()
        if not args.json:
            print(f'requester: making request: {request!r}\n', flush=True)
        future = client.call_async(request)
        left = max(0.0, args.timeout - (time.monotonic() - t0))
        if not s.spin(max(left, 1.0), future.done):
            _err('call', f'service {name} did not answer within {args.timeout:g} s')
            return 2
        response = future.result()
        if args.json:
            from .common import emit_json
            emit_json({'service': name, 'success': bool(response.success),
                       'message': str(response.message)})
        else:
            print(f'response:\n{response!r}\n', flush=True)
        if not response.success:
            _err('call', f'{name} refused: {response.message}')
            return 1
        return 0


# ---- echo ----------------------------------------------------------------------------


def _wait_publishers(s: CliSession, topic: str, timeout: Optional[float]) -> list:
    found = []

    def ready():
        found[:] = s.node.get_publishers_info_by_topic(topic)
        return bool(found)
    s.spin(timeout, ready)
    return found


def run_echo(args) -> int:
    import json
    from ..io.rate import RateMeter, format_rate
    from ..nodes.rosutil import (adapt_qos, import_type, message_to_dict, message_to_yaml,
                                 named_qos)
    limit = 1 if args.once else max(0, args.count)
    with CliSession('echo', args.ns) as s:
        topic = s.node.resolve_topic_name(args.topic)
        pubs = []
        if args.type is None or args.qos is None:
            # The publishers give the type and the offered QoS to adapt to.
            pubs = _wait_publishers(s, topic, args.timeout)
            if not pubs:
                _err('echo', f'topic {topic} not published within {args.timeout:g} s')
                return 2
        cls = import_type(args.type or pubs[0].topic_type)
        qos = named_qos(args.qos) if args.qos else adapt_qos(pubs, 100 if args.rate else 10)
        state = {'n': 0, 'first': None}
        meter = RateMeter(window=10000)

        def on_msg(msg):
            state['n'] += 1
            if state['first'] is None:
                state['first'] = time.monotonic()
            if args.rate:
                meter.tick()
                return
            if limit and state['n'] > limit:
                return
            if args.json:
                sys.stdout.write(json.dumps(message_to_dict(msg, None), default=str) + '\n')
            else:
                sys.stdout.write(message_to_yaml(msg, args.truncate_length or None) + '---\n')
            sys.stdout.flush()
        s.node.create_subscription(cls, topic, on_msg, qos, raw=args.rate)
        t0 = time.monotonic()
        try:
            if args.timeout is not None and not s.spin(args.timeout, lambda: state['n'] > 0):
                _err('echo', f'no message on {topic} within {args.timeout:g} s')
                return 2
            if args.rate:
                while args.duration is None or time.monotonic() - t0 < args.duration:
                    left = None if args.duration is None else args.duration - (
                        time.monotonic() - t0)
                    s.spin(1.0 if left is None else max(0.0, min(1.0, left)))
                    if args.json:
                        print(json.dumps(meter.stats()), flush=True)
                    else:
                        print(format_rate(meter.stats()), flush=True)
            else:
                done = (lambda: state['n'] >= limit) if limit else None
                s.spin(None if args.duration is None else
                       max(0.0, args.duration - (time.monotonic() - t0)), done)
        except KeyboardInterrupt:
            if not state['n']:
                return 130
        if limit and state['n'] < limit:
            return 2
        return 0


# ---- topics --------------------------------------------------------------------------


def _discover(s: CliSession, wait: float) -> dict:
    """Topic -> types after spinning ``wait`` seconds for discovery (as ``ros2 topic list
    --no-daemon --spin-time``: endpoints are announced one by one, there is no 'complete')."""
    s.spin(wait, step=0.05)
    return {n: tuple(t) for n, t in s.node.get_topic_names_and_types()}


def run_topics(args) -> int:
    from .common import emit_json
    from ..io.rate import RateMeter
    from ..nodes.rosutil import adapt_qos, import_type
    with CliSession('topics', '') as s:
        topics = _discover(s, args.wait)
        if args.ns:
            prefix = '/' + args.ns.strip('/') + '/'
            topics = {n: t for n, t in topics.items() if n.startswith(prefix)}
        meters = {}
        if args.rates > 0:
            for name, types in topics.items():
                try:
                    cls = import_type(types[0])
                except Exception:  # noqa: BLE001 - a type we cannot load is listed, unmeasured
                    continue
                meter = meters[name] = RateMeter(window=10000)
                pubs = s.node.get_publishers_info_by_topic(name)
                s.node.create_subscription(cls, name, lambda _m, m=meter: m.tick(),
                                           adapt_qos(pubs, depth=100), raw=True)
            s.spin(args.rates)
        rows = []
        for name in sorted(topics):
            st = meters[name].stats() if name in meters else None
            rows.append({'topic': name, 'types': list(topics[name]),
                         'publishers': s.node.count_publishers(name),
                         'messages': meters[name].total if name in meters else None,
                         'rate_hz': None if st is None else round(st['rate'], 3)})
    if args.json:
        emit_json(rows)
        return 0
    for r in rows:
        line = f'{r["topic"]} [{", ".join(r["types"])}]'
        if args.rates > 0:
            rate = '-' if r['rate_hz'] is None else f'{r["rate_hz"]:.1f} Hz'
            line += f'  {rate}  ({r["messages"] or 0} msgs, {r["publishers"]} pub)'
        print(line)
    return 0
