"""The LTV MPC's planner in a process of its own; no rclpy.

A leg's plan (:mod:`slungload_ros.core.trajectory_planner`, 0.2-0.4 s of Ipopt) and its
condensed tables (:func:`slungload_ros.core.ltv_mpc.prepare_plan`, 0.6-0.8 s of numpy) hold
the interpreter lock for most of their time: in a thread of the controller they stalled its
100 Hz loop by 8-13 ms (measured). :class:`PlanWorker` therefore runs them in a child
process, started with the 'spawn' context (a fork after ``rclpy.init`` would copy the
middleware's threads and locks half-held), which builds the planner's NLP once and then
serves one request at a time. It runs time-shared (SCHED_OTHER, ``nice`` above the
controller) even when the controller runs real time, so it never holds a core against the
control chain.

The tables are about 25 MB. Pickled through a pipe they would cost the controller tens of
milliseconds of unpickling under the lock, so the worker writes every array into one file
in ``/dev/shm`` (RAM) and sends only its layout; the controller maps the file read-only and
takes numpy views of it (no copy), then unlinks the name at once: the mapping lives as long
as the views, and nothing is left behind if the controller dies. A file of a request that
was superseded or abandoned is unlinked unread.

Requests carry a sequence number. The worker keeps only the newest one waiting (a reader
thread drains the pipe, so a request never blocks the controller) and drops a request that a
newer one superseded while it was planned or condensed; the controller drops any reply that
is not for its newest request. A worker that dies, is not ready, raises, or has not replied
within ``timeout_s`` yields a failed :class:`PlanReply` with the reason: the caller flies
that leg without a plan. A dead worker is started again at the next request.
"""

from dataclasses import dataclass
import mmap
import multiprocessing
import os
import signal
import tempfile
import threading
import time
from typing import Dict, Optional, Tuple

import numpy as np

from ..core.errors import ParameterError
from ..core.ltv_mpc import PlanTables, prepare_plan
from ..core.params import ControllerParams, VehicleParams
from ..core.model_casadi import structure_key
from ..core.trajectory_planner import Plan, TrajectoryPlanner

__all__ = ['PlanReply', 'PlanWorker', 'SHM_DIR']

#: Where the worker writes the arrays: RAM-backed on Linux, else the temporary folder.
SHM_DIR = '/dev/shm' if os.path.isdir('/dev/shm') else tempfile.gettempdir()
_ALIGN = 64
_PLAN_ARRAYS = ('t', 'x', 'u')
_TABLE_ARRAYS = ('H', 'F', 'e', 'G', 'S', 'o', 'K', 'du_ff', 'x_ref', 'u_prev')


@dataclass
class PlanReply:
    """The outcome of one request.

    Attributes:
        seq: The request's sequence number.
        tables: The plan's condensed tables (``tables.plan`` the plan); None on failure.
        reason: '' on success, else why there is no plan (timeout, worker death, error).
        worker_ms: Wall time in the worker: planning, condensing and writing [ms].
        take_ms: Wall time the controller spent taking the reply (receive, map, views) [ms].
        take_cpu_ms: Its thread CPU time [ms].
        wait_ms: Time from the request to the reply [ms].
    """

    seq: int
    tables: Optional[PlanTables]
    reason: str
    worker_ms: float = 0.0
    take_ms: float = 0.0
    take_cpu_ms: float = 0.0
    wait_ms: float = 0.0

    @property
    def ok(self) -> bool:
        return self.tables is not None


def _write_arrays(path: str, arrays: Dict[str, np.ndarray]) -> Tuple[int, dict]:
    """Write ``arrays`` into a new file at ``path``; returns (size, layout name -> (offset,
    shape, dtype))."""
    layout, off = {}, 0
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        layout[name] = (off, a.shape, a.dtype.str)
        off += -(-a.nbytes // _ALIGN) * _ALIGN
    size = max(off, 1)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.ftruncate(fd, size)
        with mmap.mmap(fd, size) as mm:
            for name, a in arrays.items():
                o, shape, dt = layout[name]
                view = np.ndarray(shape, dt, buffer=mm, offset=o)
                view[...] = a
                # The view holds the buffer: it must go before the map closes.
                del view
            mm.flush()
    finally:
        os.close(fd)
    return size, layout


def _map_arrays(path: str, size: int, layout: dict) -> Dict[str, np.ndarray]:
    """Read-only views of the arrays in the file at ``path``, which is unlinked here."""
    fd = os.open(path, os.O_RDONLY)
    try:
        mm = mmap.mmap(fd, size, access=mmap.ACCESS_READ)
    finally:
        os.close(fd)
        os.unlink(path)
    # Each view keeps the map alive; the map is unmapped when the last view goes.
    return {name: np.ndarray(shape, dt, buffer=mm, offset=o)
            for name, (o, shape, dt) in layout.items()}


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


class _Latest:
    """The newest request waiting, and the newest vehicle to build for, filled by the
    worker's reader thread."""

    def __init__(self, conn):
        self.cv = threading.Condition()
        self.request = None
        self.vehicle = None
        self.closed = False
        self._conn = conn
        threading.Thread(target=self._read, name='plan-requests', daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                msg = None
            with self.cv:
                if msg is None or msg[0] == 'stop':
                    self.closed = True
                elif msg[0] == 'vehicle':
                    self.vehicle = msg
                else:
                    self.request = msg
                self.cv.notify()
            if self.closed:
                return

    def newer_than(self, seq: int) -> bool:
        with self.cv:
            return self.closed or (self.request is not None and self.request[1] != seq)

    def take(self):
        with self.cv:
            while self.request is None and self.vehicle is None and not self.closed:
                self.cv.wait()
            if self.closed:
                return None
            if self.request is None:
                req, self.vehicle = self.vehicle, None
            else:
                # A request carries its own vehicle, sent after any vehicle waiting.
                req, self.request, self.vehicle = self.request, None, None
            return req


def _serve(conn, vehicle: VehicleParams, params: ControllerParams, prefix: str,
           nice: int) -> None:
    """The worker process: build the planner once, then plan and condense each request."""
    # A Ctrl-C or a graph stop signals the whole process group: the controller stops the
    # worker itself (and its end closes the pipe, which ends the worker too).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(os, 'sched_setscheduler'):
        # A child inherits the controller's SCHED_FIFO (the graph's nodes run real time):
        # at its priority the worker's second of work would hold a core against the 100 Hz
        # chain. Time-shared, every real-time thread preempts it.
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass  # already time-shared where the policy cannot be read back
    if nice:
        os.nice(nice)
    t0 = time.perf_counter()
    planners = {}

    def planner_for(veh: VehicleParams, pp) -> TrajectoryPlanner:
        # One build serves every load of the vehicle (the masses and the cable length are
        # NLP parameters): an identified load costs no rebuild.
        key = structure_key(veh) + (pp.intervals,)
        if key not in planners:
            planners.clear()
            pl = TrajectoryPlanner(veh, pp.intervals)
            pl.prepare(pp)
            planners[key] = pl
        return planners[key]

    try:
        planner_for(vehicle, params.planner)
    except Exception as exc:  # noqa: BLE001 - reported to the controller, which goes on.
        conn.send(('failed', -1, f'planner build: {exc}'))
        return
    conn.send(('ready', -1, (time.perf_counter() - t0) * 1e3))
    latest = _Latest(conn)
    while True:
        req = latest.take()
        if req is None:
            return
        if req[0] == 'vehicle':
            try:
                planner_for(req[2], req[3].planner)
            except Exception as exc:  # noqa: BLE001 - the next request reports it again.
                conn.send(('note', -1, f'planner build for a new vehicle: {exc}'))
            continue
        _, seq, start, goal, veh, cp, hover_A, hover_B = req
        t1 = time.perf_counter()
        try:
            plan = planner_for(veh, cp.planner).plan(start, goal, cp.planner, veh)
            if latest.newer_than(seq):
                conn.send(('dropped', seq, 'superseded while planning'))
                continue
            tables = prepare_plan(plan, veh, cp, hover_A, hover_B)
            if latest.newer_than(seq):
                conn.send(('dropped', seq, 'superseded while condensing'))
                continue
            arrays = {f'plan.{k}': getattr(plan, k) for k in _PLAN_ARRAYS}
            arrays.update({k: getattr(tables, k) for k in _TABLE_ARRAYS})
            path = os.path.join(SHM_DIR, f'{prefix}{seq}')
            size, layout = _write_arrays(path, arrays)
            scalars = {'duration_s': plan.duration_s, 'optimal': plan.optimal,
                       'status': plan.status, 'planner_time_ms': plan.planner_time_ms,
                       'iterations': plan.iterations, 'min_time_s': plan.min_time_s}
            conn.send(('plan', seq, (path, size, layout, scalars, tables.prepare_ms,
                                     (time.perf_counter() - t1) * 1e3)))
        except Exception as exc:  # noqa: BLE001 - one bad leg must not end the worker.
            try:
                conn.send(('error', seq, f'{type(exc).__name__}: {exc}'))
            except (OSError, ValueError):
                return


class PlanWorker:
    """The controller's side of the planning process (see the module docstring).

    Not thread-safe: one thread (the control loop) calls :meth:`request` and :meth:`poll`.

    Args:
        vehicle: The vehicle the LTV MPC flies (its aggressive tilt bound): the worker's
            first planner is built for it.
        params: The LTV MPC's parameters (``params.planner`` the planner's).
        timeout_s: A request with no reply after this long fails [s].
        nice: Niceness increment of the worker process (0: as the controller).
        start: Start the process now.

    Raises:
        ParameterError: ``params`` without planner settings, or a timeout that is not
            positive.
    """

    def __init__(self, vehicle: VehicleParams, params: ControllerParams, timeout_s: float,
                 nice: int = 0, start: bool = True):
        if params.planner is None:
            raise ParameterError('plan worker: controller parameters without planner settings '
                                 '(controller.type must be ltv_mpc)')
        if not timeout_s > 0.0:
            raise ParameterError(f'plan worker: timeout must be > 0 s, got {timeout_s}')
        self.vehicle = vehicle
        self.params = params
        self.timeout_s = float(timeout_s)
        self.nice = int(nice)
        self._ctx = multiprocessing.get_context('spawn')
        self._proc = None
        self._conn = None
        self._prefix = f'slungload_plan_{os.getpid()}_{id(self):x}_'
        #: 'stopped', 'starting', 'ready' or 'dead'.
        self.state = 'stopped'
        #: Why the worker is dead or failed to start ('' otherwise).
        self.death_reason = ''
        self.starts = 0
        self.build_ms: Optional[float] = None
        self._seq = 0
        self._pending: Optional[int] = None
        self._sent_at = 0.0
        self._abandoned = set()
        #: What the worker reported outside any request (a failed build for a new vehicle).
        self.notes = []
        if start:
            self.start()

    # ---- process ---------------------------------------------------------------------------

    def start(self) -> None:
        """Start the worker process (it reports ready once its planner is built)."""
        if self._proc is not None and self._proc.is_alive():
            return
        self._close()
        ours, theirs = self._ctx.Pipe(duplex=True)
        self._proc = self._ctx.Process(
            target=_serve, args=(theirs, self.vehicle, self.params, self._prefix, self.nice),
            name='slungload-plan-worker', daemon=True)
        self._proc.start()
        theirs.close()
        self._conn = ours
        self.state = 'starting'
        self.death_reason = ''
        self.starts += 1

    @property
    def pid(self) -> Optional[int]:
        return None if self._proc is None else self._proc.pid

    def _close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        self._proc = None

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the worker (asks, then terminates it) and remove any array file left."""
        if self._proc is not None:
            try:
                self._conn.send(('stop', -1))
            except (OSError, ValueError):
                pass
            self._proc.join(timeout_s)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout_s)
        self._close()
        self.state = 'stopped'
        self._pending = None
        self._sweep()

    def _sweep(self) -> None:
        for name in os.listdir(SHM_DIR):
            if name.startswith(self._prefix):
                _unlink(os.path.join(SHM_DIR, name))

    # ---- requests --------------------------------------------------------------------------

    @property
    def pending(self) -> bool:
        """Whether a request awaits its reply."""
        return self._pending is not None

    def request(self, start, goal, vehicle: VehicleParams, params: ControllerParams,
                hover_A: np.ndarray, hover_B: np.ndarray):
        """Ask for the plan from ``start`` to rest at ``goal`` [m] (3,) and its tables.

        Supersedes any request pending. Never blocks on the worker.

        Args:
            start: Start position [m] (3,) (the plan starts at rest there).
            goal: Goal position [m] (3,).
            vehicle: The LTV MPC's vehicle (its tilt bound and model).
            params: Its parameters.
            hover_A, hover_B: Its model at hover (:func:`prepare_plan`).

        Returns:
            The request's sequence number, or a failed :class:`PlanReply` at once when the
            worker cannot take it (not ready yet, or dead: it is then started again).
        """
        self._seq += 1
        seq = self._seq
        if self._pending is not None:
            self._abandoned.add(self._pending)
            self._pending = None
        self._check_alive()
        if self.state == 'dead':
            why = self.death_reason
            self.start()
            return PlanReply(seq, None, f'plan worker dead ({why}); started again')
        if self.state != 'ready':
            self._drain()
        if self.state != 'ready':
            return PlanReply(seq, None, f'plan worker {self.state}')
        msg = ('plan', seq, np.asarray(start, float).copy(), np.asarray(goal, float).copy(),
               vehicle, params, np.asarray(hover_A), np.asarray(hover_B))
        try:
            self._conn.send(msg)
        except (OSError, ValueError) as exc:
            self._died(f'request failed: {exc}')
            return PlanReply(seq, None, f'plan worker dead ({self.death_reason})')
        self._pending = seq
        self._sent_at = time.monotonic()
        return seq

    def prepare(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        """Build the planner for a new vehicle (an identified load) now, not at the next leg:
        the build takes seconds, which a leg's timeout would count. A request supersedes it
        (and builds the same). Never blocks."""
        self._check_alive()
        if self.state == 'starting':
            self.vehicle, self.params = vehicle, params
            return
        if self.state != 'ready':
            return
        try:
            self._conn.send(('vehicle', -1, vehicle, params))
        except (OSError, ValueError) as exc:
            self._died(f'request failed: {exc}')
        self.vehicle, self.params = vehicle, params

    def _check_alive(self) -> None:
        if self._proc is not None and self.state in ('starting', 'ready') \
                and not self._proc.is_alive():
            self._died(f'exit code {self._proc.exitcode}')

    def _died(self, why: str) -> None:
        self.state = 'dead'
        self.death_reason = why
        self._sweep()

    def _drain(self) -> Optional[PlanReply]:
        """Read every message waiting; returns the reply to the pending request, if any."""
        out = None
        while self._conn is not None:
            try:
                if not self._conn.poll(0):
                    break
                c0, t0 = time.thread_time(), time.perf_counter()
                kind, seq, body = self._conn.recv()
            except (EOFError, OSError) as exc:
                self._check_alive()
                if self.state != 'dead':
                    self._died(f'pipe closed: {exc or type(exc).__name__}')
                break
            if kind == 'ready':
                self.state, self.build_ms = 'ready', float(body)
                continue
            if kind == 'failed':
                self._died(body)
                break
            if kind == 'note':
                self.notes.append(body)
                continue
            current = seq == self._pending
            if kind == 'plan' and not current:
                _unlink(body[0])
            if not current:
                self._abandoned.discard(seq)
                continue
            self._pending = None
            wait = (time.monotonic() - self._sent_at) * 1e3
            if kind == 'plan':
                reply = self._take(seq, body, t0, c0)
                reply.wait_ms = wait
                out = reply
            else:
                out = PlanReply(seq, None, f'plan worker: {body}', wait_ms=wait)
        return out

    def _take(self, seq: int, body, t0: float, c0: float) -> PlanReply:
        path, size, layout, sc, prepare_ms, worker_ms = body
        a = _map_arrays(path, size, layout)
        plan = Plan(a['plan.t'], a['plan.x'], a['plan.u'], sc['duration_s'], sc['optimal'],
                    sc['status'], sc['planner_time_ms'], sc['iterations'], sc['min_time_s'])
        tables = PlanTables(plan, *(a[k] for k in _TABLE_ARRAYS), prepare_ms=prepare_ms)
        return PlanReply(seq, tables, '', worker_ms, (time.perf_counter() - t0) * 1e3,
                         (time.thread_time() - c0) * 1e3)

    def poll(self) -> Optional[PlanReply]:
        """The reply to the pending request if it came, failed or timed out; else None.

        Non-blocking: reads only what is already in the pipe.
        """
        if self._conn is None:
            return None
        reply = self._drain()
        if reply is not None or self._pending is None:
            return reply
        self._check_alive()
        if self.state == 'dead':
            seq, self._pending = self._pending, None
            return PlanReply(seq, None, f'plan worker died ({self.death_reason})')
        if time.monotonic() - self._sent_at > self.timeout_s:
            seq, self._pending = self._pending, None
            self._abandoned.add(seq)
            return PlanReply(seq, None, f'plan worker timed out after {self.timeout_s:g} s',
                             wait_ms=(time.monotonic() - self._sent_at) * 1e3)
        return None

    def wait_ready(self, timeout_s: float) -> bool:
        """Block until the worker is ready (tests and tools, never the control loop)."""
        deadline = time.monotonic() + timeout_s
        while self.state == 'starting' and time.monotonic() < deadline:
            if self._conn is not None and self._conn.poll(0.05):
                self._drain()
            self._check_alive()
        return self.state == 'ready'
