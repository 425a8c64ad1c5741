"""Start the node graph as separate processes, wait for it, and stop it without leftovers.

Used by ``slungload fly`` and the multi-process tests; ``scripts/start_graph.sh`` does the same
from the shell. ROS-free (only subprocess, signals and YAML), so it can be imported anywhere.

* Every node runs in its own process and its own process group (``start_new_session``), so a
  signal to the group also reaches children (``ros2 run`` starts the node as a child).
* Each process gets a generated parameter file: the ``/**`` keys and the node's own section of
  every default config file, flattened, plus the overrides (``--set``), all under ``/**``.
  That works under any namespace (a ``node_name:`` section would only match the node
  without namespace) and converts an integer override of a float parameter (``--set
  a.b=2``) to 2.0, which rclpy would otherwise reject.
* stdout and stderr of each process go to ``<log_dir>/<name>.log``.
* :meth:`Graph.stop` sends SIGINT to every group, then SIGTERM, then SIGKILL to the groups that
  are still alive after each grace period, and checks that no process of any group is left.
"""

from dataclasses import dataclass, field
import os
import shutil
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import yaml

from ..core.errors import SlungLoadError
from ..core.params import default_config_dir, load_param_files
from ..core.registry import CHAIN_NODES, CONTROLLER_KINDS, GRAPH_ORDER, NODES
from ..params import resolve

__all__ = ['GraphError', 'NodeSpec', 'NodeProcess', 'Graph', 'NODE_MODULES', 'GRAPH_ORDER',
           'config_files', 'node_parameters', 'write_node_params', 'node_command',
           'group_alive', 'graph_nodes', 'graph_specs', 'port_offset_overrides',
           'free_port_offset']

#: Executable (= node name = parameter section) -> module with ``main()`` (core/registry.py).
NODE_MODULES = {name: spec['entry'].split(':')[0] for name, spec in NODES.items()}
_PACKAGE = 'slungload_ros'


class GraphError(SlungLoadError, RuntimeError):
    """A process of the graph failed to start, died, or the graph did not become ready."""


def config_files(config_dir: Optional[str] = None) -> List[str]:
    """Every ``*.yaml`` of the config dir, ``vehicle.yaml`` first (it holds the ``/**`` keys)."""
    d = config_dir or default_config_dir()
    names = sorted(n for n in os.listdir(d) if n.endswith('.yaml'))
    names.sort(key=lambda n: n != 'vehicle.yaml')
    return [os.path.join(d, n) for n in names]


def node_parameters(node: str, files: Sequence[str],
                    overrides: Optional[Mapping[str, object]] = None) -> Dict[str, object]:
    """The checked parameters a node gets: ``/**`` and its section of ``files``, then overrides.

    Through the schema (:func:`slungload_ros.params.resolve`), so a key the node does not
    declare stops the flight here, before any process starts, with the message the node
    would give; the result holds every key of the node (schema defaults filled in). The
    overrides are shared by the nodes (``--set``): each takes the keys it declares, and a
    key no node declares is an error.
    """
    return resolve(node, files, overrides, origin='--set', shared_overrides=True)


def write_node_params(node: str, files: Sequence[str], path: str,
                      overrides: Optional[Mapping[str, object]] = None) -> str:
    """Write the node's parameters as a ``/**`` ROS 2 parameter file; returns ``path``.

    ``node`` ``chain`` (the composed chain, nodes/chain.py) gets one ``/**/<node>`` section
    per node of :data:`~slungload_ros.core.registry.CHAIN_NODES` instead: each node of the
    process takes its own, under any namespace.
    """
    if node == 'chain':
        sections = {f'/**/{name}':
                    {'ros__parameters': _typed(node_parameters(name, files, overrides))}
                    for name in CHAIN_NODES}
    else:
        sections = {'/**': {'ros__parameters': _typed(node_parameters(node, files, overrides))}}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as fh:
        fh.write(f'# Generated for node {node!r} from: {", ".join(files)}\n')
        yaml.dump(sections, fh, Dumper=_QuotingDumper, default_flow_style=None,
                  sort_keys=True)
    return path


def _typed(flat: Mapping[str, object]) -> Dict[str, object]:
    # An empty list has no type in a ROS 2 parameter file; such a key keeps its default.
    return {k: v for k, v in flat.items() if not (isinstance(v, (list, tuple)) and not v)}


class _QuotingDumper(yaml.SafeDumper):
    """Quotes every string: rcl reads YAML 1.1, where a bare y, n, on or off is a bool."""


_QuotingDumper.add_representer(
    str, lambda dumper, value: dumper.represent_scalar('tag:yaml.org,2002:str', value,
                                                       style="'"))


def port_offset_overrides(offset: int, files: Sequence[str]) -> Tuple[Dict, Dict]:
    """Overrides that move every link port of one vehicle by ``offset``.

    Returns:
        (node overrides, sim overrides): MAVLink ground port (``mavlink.url``), vehicle bind and
        remote (``sim.mavlink.*``), NatNet command and data ports (both sides).
    """
    if not offset:
        return {}, {}
    bridge = load_param_files(files, node='drone_bridge')
    mocap = load_param_files(files, node='mocap_bridge')
    sim = load_param_files(files, node='sim')

    def shift(hostport: str) -> str:
        head, _, port = str(hostport).rpartition(':')
        return f'{head}:{int(port) + offset}'

    nodes = {'mavlink.url': shift(bridge.get('mavlink.url', 'udpin:127.0.0.1:14540')),
             'natnet.command_port': int(mocap.get('natnet.command_port', 1510)) + offset,
             'natnet.data_port': int(mocap.get('natnet.data_port', 1511)) + offset}
    sims = {'sim.mavlink.bind': shift(sim.get('sim.mavlink.bind', '127.0.0.1:14580')),
            'sim.mavlink.remote': shift(sim.get('sim.mavlink.remote', '127.0.0.1:14540')),
            'sim.natnet.command_port': int(sim.get('sim.natnet.command_port', 1510)) + offset,
            'sim.natnet.data_port': int(sim.get('sim.natnet.data_port', 1511)) + offset}
    return nodes, sims


def free_port_offset(start: int, step: int = 7, tries: int = 60,
                     ports: Sequence[int] = (14540, 14580, 1510, 1511)) -> int:
    """An offset N >= start such that every port + N can be bound on 127.0.0.1 (UDP) now.

    For tests and parallel runs; there is no reservation, so use the ports soon.

    Raises:
        GraphError: If no offset in the tried range is free.
    """
    import socket
    for offset in range(start, start + step * tries, step):
        socks = []
        try:
            for port in ports:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(('127.0.0.1', port + offset))
            return offset
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise GraphError(f'no free port offset from {start} in {tries} tries')


@dataclass
class NodeSpec:
    """One process of the graph.

    Attributes:
        name: Executable and node name (a key of :data:`NODE_MODULES`).
        params_file: ROS 2 parameter file passed with ``--params-file``.
        namespace: ROS namespace ('' = none).
        extra_ros_args: More arguments after ``--ros-args``.
    """

    name: str
    params_file: str
    namespace: str = ''
    extra_ros_args: List[str] = field(default_factory=list)


def _ros2_run_available() -> bool:
    if shutil.which('ros2') is None:
        return False
    try:
        out = subprocess.run(['ros2', 'pkg', 'prefix', _PACKAGE], capture_output=True,
                             timeout=20.0)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0


def node_command(spec: NodeSpec, launcher: str = 'python') -> List[str]:
    """The argv that starts a node.

    Args:
        spec: The node.
        launcher: 'ros2' (``ros2 run slungload_ros <exe>``), or 'python' (this interpreter
            imports the node module and calls its ``main()``: runs the code of this checkout
            or install without needing the console scripts on PATH).
    """
    ros_args = ['--ros-args', '--params-file', spec.params_file]
    if spec.namespace:
        ros_args += ['-r', f'__ns:=/{spec.namespace.strip("/")}']
    ros_args += list(spec.extra_ros_args)
    if launcher == 'ros2':
        return ['ros2', 'run', _PACKAGE, spec.name] + ros_args
    if launcher == 'python':
        module = NODE_MODULES[spec.name]
        code = f'import sys; from {module} import main; sys.exit(main())'
        return [sys.executable, '-c', code] + ros_args
    raise GraphError(f"launcher: expected 'ros2' or 'python', got {launcher!r}")


def group_alive(pgid: int) -> bool:
    """True while any process (zombies included) is in process group ``pgid``."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class NodeProcess:
    """A started node: its Popen, process group and log file."""

    def __init__(self, spec: NodeSpec, popen: subprocess.Popen, log_path: str,
                 started_at: float):
        self.spec = spec
        self.popen = popen
        self.pgid = popen.pid  # start_new_session makes the child its group leader
        self.log_path = log_path
        self.started_at = started_at

    @property
    def name(self) -> str:
        return self.spec.name

    def running(self) -> bool:
        """The main process has not exited."""
        return self.popen.poll() is None

    def log_tail(self, lines: int = 15) -> str:
        """The last lines of its log."""
        try:
            with open(self.log_path, errors='replace') as fh:
                return ''.join(fh.readlines()[-lines:])
        except OSError:
            return ''


class Graph:
    """A set of node processes started, watched and stopped together.

    Args:
        specs: The processes, in start order.
        log_dir: Where ``<name>.log`` files (and the pid file) go.
        env: Extra environment (e.g. ``ROS_DOMAIN_ID``).
        launcher: 'python', 'ros2', or 'auto' ('ros2' when ``ros2 run`` knows the package).
    """

    def __init__(self, specs: Sequence[NodeSpec], log_dir: str,
                 env: Optional[Mapping[str, str]] = None, launcher: str = 'python'):
        self.specs = list(specs)
        self.log_dir = log_dir
        self.env = dict(env or {})
        if launcher == 'auto':
            launcher = 'ros2' if _ros2_run_available() else 'python'
        self.launcher = launcher
        self.procs: List[NodeProcess] = []
        self.exit_codes: Dict[str, Optional[int]] = {}
        self._expected_exits: set = set()

    def __enter__(self) -> 'Graph':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def environment(self) -> Dict[str, str]:
        """The environment its processes start with (also for a helper process beside them)."""
        env = dict(os.environ)
        env.update(self.env)
        env.setdefault('PYTHONUNBUFFERED', '1')
        env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
        if self.launcher == 'python':
            # The child imports the same package as this process, installed or not.
            root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
            env['PYTHONPATH'] = root + (os.pathsep + env['PYTHONPATH']
                                        if env.get('PYTHONPATH') else '')
        return env

    def start(self, stagger_s: float = 0.0) -> None:
        """Start every process (in order, ``stagger_s`` apart) and write ``graph.pids``.

        Raises:
            GraphError: If a process cannot be started (the ones started are stopped).
        """
        os.makedirs(self.log_dir, exist_ok=True)
        env = self.environment()
        try:
            for spec in self.specs:
                cmd = node_command(spec, self.launcher)
                log_path = os.path.join(self.log_dir, f'{spec.name}.log')
                with open(log_path, 'w') as log:
                    log.write('$ ' + ' '.join(cmd) + '\n')
                    log.flush()
                    # Priorities are the nodes' own scheduling.* parameters
                    # (config/scheduling.yaml), so that `ros2 run` gets them too.
                    popen = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                             stdin=subprocess.DEVNULL, env=env,
                                             start_new_session=True)
                self.procs.append(NodeProcess(spec, popen, log_path, time.monotonic()))
                if stagger_s > 0.0:
                    time.sleep(stagger_s)
        except OSError as exc:
            self.stop()
            raise GraphError(f'cannot start {spec.name}: {exc}') from None
        self.write_pid_file(os.path.join(self.log_dir, 'graph.pids'))

    def write_pid_file(self, path: str) -> None:
        """One line per process: ``name pid pgid`` (what scripts/stop_graph.sh reads)."""
        with open(path, 'w') as fh:
            for p in self.procs:
                fh.write(f'{p.name} {p.popen.pid} {p.pgid}\n')

    def expect_exit(self, name: str) -> None:
        """Process ``name`` is about to be killed on purpose (a fault rehearsal): its exit
        no longer fails :meth:`check`."""
        self._expected_exits.add(name)

    def dead(self) -> List[NodeProcess]:
        """Processes whose main process has exited, except those expected to."""
        return [p for p in self.procs if not p.running() and p.name not in self._expected_exits]

    def check(self) -> None:
        """Raise if a process has exited.

        Raises:
            GraphError: Naming the process, its exit status and the tail of its log.
        """
        dead = self.dead()
        if dead:
            p = dead[0]
            raise GraphError(f'{p.name} exited with status {p.popen.returncode}; last lines of '
                             f'{p.log_path}:\n{p.log_tail()}')

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float, what: str,
                 poll_s: float = 0.05) -> None:
        """Wait until ``predicate()`` while every process stays alive.

        Raises:
            GraphError: On timeout (``what`` says what was awaited) or a dead process.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            self.check()
            if predicate():
                return
            if time.monotonic() > deadline:
                raise GraphError(f'timed out after {timeout_s:g} s waiting for {what}')
            time.sleep(poll_s)

    def stop(self, sigint_s: float = 8.0, sigterm_s: float = 3.0) -> Dict[str, Optional[int]]:
        """SIGINT every group, then SIGTERM, then SIGKILL what is left; reap everything.

        Returns:
            Exit status per process (negative: killed by that signal).

        Raises:
            GraphError: If a process group is still alive after SIGKILL.
        """
        procs = [p for p in self.procs]
        for sig, grace in ((signal.SIGINT, sigint_s), (signal.SIGTERM, sigterm_s),
                           (signal.SIGKILL, 5.0)):
            alive = [p for p in procs if p.running() or group_alive(p.pgid)]
            if not alive:
                break
            for p in alive:
                try:
                    os.killpg(p.pgid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline:
                for p in alive:
                    p.popen.poll()
                if not any(p.running() or group_alive(p.pgid) for p in alive):
                    break
                time.sleep(0.05)
        for p in procs:
            try:
                p.popen.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                pass
            self.exit_codes[p.name] = p.popen.returncode
        left = [p.name for p in procs if group_alive(p.pgid)]
        self.procs = []
        if left:
            raise GraphError(f'processes left running after SIGKILL: {left}')
        return dict(self.exit_codes)


def graph_nodes(nodes: Iterable[str] = GRAPH_ORDER, compose: bool = False) -> List[str]:
    """The processes to start: ``nodes``, or with ``compose`` one ``chain`` (nodes/chain.py)
    in place of those of :data:`~slungload_ros.core.registry.CHAIN_NODES`, where the first of
    them would start."""
    nodes = list(nodes)
    if compose:
        first = next((i for i, n in enumerate(nodes) if n in CHAIN_NODES), len(nodes))
        nodes = [n for n in nodes if n not in CHAIN_NODES]
        nodes.insert(first, 'chain')
    return nodes


def graph_specs(log_dir: str, namespace: str = '',
                overrides: Optional[Mapping[str, object]] = None,
                sim_overrides: Optional[Mapping[str, object]] = None,
                nodes: Iterable[str] = GRAPH_ORDER,
                files: Optional[Sequence[str]] = None, compose: bool = False) -> List[NodeSpec]:
    """Specs for the graph with generated parameter files in ``<log_dir>/params``.

    Args:
        log_dir: Output directory.
        namespace: ROS namespace of every node.
        overrides: Parameters for every node except the simulator (each node uses the keys
            it declares).
        sim_overrides: Parameters for the simulator only.
        nodes: Which nodes, in start order.
        files: Config files (default: :func:`config_files`).
        compose: One ``chain`` process in place of four (:func:`graph_nodes`).
    """
    files = list(files or config_files())
    nodes = graph_nodes(nodes, compose)
    out = []
    for name in nodes:
        extra = sim_overrides if name == 'sim' else overrides
        path = write_node_params(name, files, os.path.join(log_dir, 'params', f'{name}.yaml'),
                                 extra)
        out.append(NodeSpec(name, path, namespace))
    return out


def _main(argv=None) -> int:
    """``python -m slungload_ros.tools.graph write-params DIR [--set K=V]...`` or ``nodes``.

    ``write-params`` writes ``DIR/<node>.yaml`` for every node of the graph; ``nodes`` prints
    ``<name> <module>`` per node of the graph in start order (``--no-sim``: without the
    simulator; ``--compose``: the ``chain`` process in place of the four it runs);
    ``controllers`` prints the ``controller.type`` names. scripts/start_graph.sh uses them,
    so it keeps no list of its own.
    """
    import argparse
    from .common import parse_set
    parser = argparse.ArgumentParser(prog='python -m slungload_ros.tools.graph')
    sub = parser.add_subparsers(dest='cmd', required=True)
    wp = sub.add_parser('write-params', help='generate the per-node parameter files')
    wp.add_argument('out_dir')
    wp.add_argument('--config-dir', default=None)
    wp.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    wp.add_argument('--sim-set', action='append', default=[], metavar='KEY=VALUE')
    wp.add_argument('--port-offset', type=int, default=0)
    wp.add_argument('--compose', action='store_true', help='chain.yaml for the composed chain')
    nodes = sub.add_parser('nodes', help='the graph\'s nodes in start order: <name> <module>')
    nodes.add_argument('--no-sim', action='store_true')
    nodes.add_argument('--compose', action='store_true',
                       help='one chain process in place of the four it runs')
    sub.add_parser('controllers', help='the controller.type names, one a line')
    args = parser.parse_args(argv)
    if args.cmd == 'controllers':
        print('\n'.join(CONTROLLER_KINDS))
        return 0
    if args.cmd == 'nodes':
        for name in graph_nodes(GRAPH_ORDER, args.compose):
            if not (args.no_sim and name == 'sim'):
                print(name, NODE_MODULES[name])
        return 0
    files = config_files(args.config_dir)
    node_ov, sim_ov = port_offset_overrides(args.port_offset, files)
    node_ov.update(parse_set(args.set))
    sim_ov.update(parse_set(args.sim_set))
    for name in graph_nodes(GRAPH_ORDER, args.compose):
        path = write_node_params(name, files, os.path.join(args.out_dir, f'{name}.yaml'),
                                 sim_ov if name == 'sim' else node_ov)
        print(path)
    return 0


if __name__ == '__main__':
    sys.exit(_main())
