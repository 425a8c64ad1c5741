"""Linux scheduling of a node process: SCHED_FIFO for the control chain, nice for the rest.

ROS-free (only :mod:`os`), so it is tested alone; :func:`~slungload_ros.nodes.executors.run_node`
reads the ``scheduling.*`` parameters of every node and calls :func:`apply_scheduling` once the
node is built.

Why: on a 2-core ground station the mocap -> estimator -> controller -> drone chain shares the
cores with the simulator, the recorder, the mission supervisor and whatever else the user runs.
Under the default policy (SCHED_OTHER) a chain process that wakes for a mocap frame can wait
several milliseconds for a core, which alone exceeds the 5 ms latency budget. A SCHED_FIFO
thread preempts every SCHED_OTHER thread, so the chain runs as soon as its input arrives; the
others (nice > 0) fill the gaps. This is the standard set-up of Linux control software
(ros2_control's ``realtime_tools``, PX4 on Linux), with the same requirement: the process needs
CAP_SYS_NICE (root, ``setcap``) or an ``rtprio`` limit (``/etc/security/limits.conf``).

Linux applies a policy per thread, and a new thread inherits its creator's. The node's threads
(DDS, socket readers, the filter clock) exist once the node is built, so every thread listed in
``/proc/self/task`` is set, and the listing is repeated until no new thread appears; threads
started later (the executor's pool) inherit it.

The kernel keeps 5 % of each second for SCHED_OTHER (``sched_rt_runtime_us``), so even a
runaway real-time thread cannot lock the machine up.
"""

from dataclasses import dataclass
import errno
import os
import sys
from typing import Dict, List, Optional

from ..core.errors import ParameterError

__all__ = ['POLICIES', 'SchedulingRequest', 'SchedulingResult', 'apply_scheduling',
           'thread_ids', 'describe_thread', 'process_scheduling']

#: Policy names of the ``scheduling.policy`` parameter -> ``os`` constant name.
POLICIES: Dict[str, str] = {'other': 'SCHED_OTHER', 'fifo': 'SCHED_FIFO', 'rr': 'SCHED_RR'}
_REALTIME = ('fifo', 'rr')
_MAX_PASSES = 5


@dataclass(frozen=True)
class SchedulingRequest:
    """What a node asks for (the ``scheduling.*`` parameters).

    Attributes:
        policy: 'other' (the default time sharing), 'fifo' or 'rr' (real time).
        priority: Real-time priority, 1 (lowest) to 99; must be 0 for 'other'.
        nice: Niceness, -20 (most favoured) to 19; used by 'other' (and kept for a fallback
            to 'other' when real time is refused).
        reset_on_fork: Processes (and threads) this one starts afterwards begin time-shared
            at nice 0 (``SCHED_RESET_ON_FORK``), for a process that starts others which must
            not inherit its real-time policy.
    """

    policy: str = 'other'
    priority: int = 0
    nice: int = 0
    reset_on_fork: bool = False

    def __post_init__(self):
        if self.policy not in POLICIES:
            raise ParameterError(f'scheduling.policy: {self.policy!r} is not one of '
                                 f'{", ".join(POLICIES)}')
        if self.policy in _REALTIME and not 1 <= self.priority <= 99:
            raise ParameterError(f'scheduling.priority: {self.priority} is outside 1..99 for '
                                 f'policy {self.policy!r}')
        if self.policy not in _REALTIME and self.priority != 0:
            raise ParameterError(f'scheduling.priority: {self.priority} needs policy fifo or '
                                 f'rr (policy is {self.policy!r}); use 0')
        if not -20 <= self.nice <= 19:
            raise ParameterError(f'scheduling.nice: {self.nice} is outside -20..19')

    @classmethod
    def from_params(cls, params: Dict[str, object]) -> 'SchedulingRequest':
        """From flat ``scheduling.policy``, ``.priority`` and ``.nice`` (missing: default)."""
        return cls(policy=str(params.get('scheduling.policy', 'other')),
                   priority=int(params.get('scheduling.priority', 0)),
                   nice=int(params.get('scheduling.nice', 0)))

    @property
    def default(self) -> bool:
        """True when nothing is to be changed (time sharing at nice 0)."""
        return self.policy == 'other' and self.nice == 0


@dataclass(frozen=True)
class SchedulingResult:
    """What :func:`apply_scheduling` did.

    Attributes:
        request: What was asked.
        policy: The policy now in force ('other', 'fifo', 'rr').
        priority: Its real-time priority (0 for 'other').
        nice: The niceness now in force.
        threads: Threads that were set.
        error: Why (part of) the request was refused, None when all of it holds.
    """

    request: SchedulingRequest
    policy: str
    priority: int
    nice: int
    threads: int
    error: Optional[str] = None

    @property
    def ok(self) -> bool:
        """True when the whole request is in force."""
        return self.error is None

    def summary(self) -> str:
        """One line for the node's log."""
        now = (f'SCHED_{self.policy.upper()} priority {self.priority}'
               if self.policy in _REALTIME else f'SCHED_OTHER nice {self.nice}')
        line = f'scheduling: {now}' + (f' on {self.threads} threads' if self.threads else '')
        if self.error:
            line += f' ({self.error})'
        return line


def thread_ids(pid: Optional[int] = None) -> List[int]:
    """The thread ids of process ``pid`` (default: this process), from ``/proc``."""
    base = f'/proc/{pid or os.getpid()}/task'
    return sorted(int(t) for t in os.listdir(base))


def describe_thread(tid: int) -> str:
    """``'fifo 50'`` or ``'other nice 10'`` for a thread or process id (Linux)."""
    # The kernel reports the reset-on-fork flag inside the policy.
    policy = os.sched_getscheduler(tid) & ~getattr(os, 'SCHED_RESET_ON_FORK', 0)
    names = {getattr(os, c): n for n, c in POLICIES.items() if hasattr(os, c)}
    name = names.get(policy, str(policy))
    if name in _REALTIME:
        return f'{name} {os.sched_getparam(tid).sched_priority}'
    return f'{name} nice {os.getpriority(os.PRIO_PROCESS, tid)}'


def process_scheduling(pid: int) -> str:
    """What the threads of process ``pid`` run with: ``'fifo 50'``, or each kind with counts.

    For the flight summary: one description when every thread has the same, else e.g.
    ``'fifo 50 (17 threads), other nice 0 (1 thread)'``; ``'unknown'`` if it has exited.
    """
    counts: Dict[str, int] = {}
    try:
        for tid in thread_ids(pid):
            try:
                d = describe_thread(tid)
            except (ProcessLookupError, PermissionError):
                continue
            counts[d] = counts.get(d, 0) + 1
    except (FileNotFoundError, ProcessLookupError):
        pass
    if not counts:
        return 'unknown'
    if len(counts) == 1:
        return next(iter(counts))
    return ', '.join(f'{d} ({n} thread{"s" if n > 1 else ""})'
                     for d, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def _set_all(setter, done: set) -> None:
    """Call ``setter(tid)`` on every thread not in ``done`` until no new thread appears."""
    for _ in range(_MAX_PASSES):
        new = [t for t in thread_ids() if t not in done]
        if not new:
            return
        for tid in new:
            try:
                setter(tid)
            except ProcessLookupError:
                pass        # the thread ended since the listing
            done.add(tid)


def _why(exc: OSError, what: str) -> str:
    if exc.errno in (errno.EPERM, errno.EACCES):
        return (f'{what} refused: not permitted (needs CAP_SYS_NICE, root, or an rtprio / '
                f'nice limit in /etc/security/limits.conf)')
    return f'{what} refused: {exc.strerror or exc}'


def apply_scheduling(request: SchedulingRequest) -> SchedulingResult:
    """Apply ``request`` to every thread of this process.

    A refusal by the kernel is not an exception: the result says what is in force and why,
    and the node logs it. A refused real-time policy leaves the threads at SCHED_OTHER with
    the requested niceness if that is permitted.

    Args:
        request: Policy, priority and niceness.

    Returns:
        What is in force now.
    """
    if request.default:
        return SchedulingResult(request, 'other', 0, 0, 0)
    if not hasattr(os, 'sched_setscheduler') or not os.path.isdir('/proc/self/task'):
        return SchedulingResult(request, 'other', 0, 0, 0,
                                f'scheduling refused: not supported on {sys.platform}')
    errors: List[str] = []
    policy, priority = 'other', 0
    done: set = set()
    nice = _apply_nice(request.nice, done, errors)
    if request.policy in _REALTIME:
        const = getattr(os, POLICIES[request.policy])
        if request.reset_on_fork:
            const |= getattr(os, 'SCHED_RESET_ON_FORK', 0)
        param = os.sched_param(request.priority)
        done_rt: set = set()
        try:
            _set_all(lambda tid: os.sched_setscheduler(tid, const, param), done_rt)
            policy, priority = request.policy, request.priority
        except OSError as exc:
            errors.append(_why(exc, f'SCHED_{request.policy.upper()} {request.priority}'))
            # Threads set before the refusal go back, so that the process has one policy.
            stuck = 0
            for tid in done_rt:
                try:
                    os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                except ProcessLookupError:
                    continue
                except OSError:
                    stuck += 1
            if stuck:
                errors.append(f'{stuck} threads could not return to SCHED_OTHER')
        done |= done_rt
    return SchedulingResult(request, policy, priority, nice, len(done),
                            '; '.join(errors) or None)


def _apply_nice(nice: int, done: set, errors: List[str]) -> int:
    if nice == 0:
        return os.getpriority(os.PRIO_PROCESS, 0)
    try:
        _set_all(lambda tid: os.setpriority(os.PRIO_PROCESS, tid, nice), done)
        return nice
    except OSError as exc:
        errors.append(_why(exc, f'nice {nice}'))
        return os.getpriority(os.PRIO_PROCESS, 0)
