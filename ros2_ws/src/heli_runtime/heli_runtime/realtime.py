"""Real-time settings of a node's process: SCHED_FIFO priority, CPU affinity, locked memory and the
Python garbage collector kept out of the control loop. No ROS import.

Each setting is applied by one function that returns True when the OS accepted it. Where the OS refuses
(no CAP_SYS_NICE, RLIMIT_MEMLOCK too small, a CPU that does not exist) the function calls `warn` with one
line naming the setting, the value and the reason, and the process keeps normal scheduling: a refused
setting never stops the node. Bad *values* (a priority out of 0..99, an unparsable CPU list) raise
ValueError naming the parameter and the value.

The garbage collector: CPython runs a collection whenever allocations outnumber frees by a threshold,
inside whatever callback is running, so a control step can pay for a full collection of the start-up
objects. `GcPolicy('freeze')` collects once after start-up, moves every surviving object into the
permanent generation (gc.freeze: never scanned again), disables the automatic collection and collects
the youngest generation only at chosen moments: `maybe_collect(now)` between callbacks, at most once per
`collect_period` seconds.
"""

import contextlib
import ctypes
import ctypes.util
import gc
import os

MCL_CURRENT, MCL_FUTURE = 1, 2
GC_MODES = ('auto', 'freeze')


def parse_cpus(text, name='cpu_affinity'):
    """'' -> () (every CPU); '1' -> (1,); '0,2-3' -> (0, 2, 3). Refuses anything else, naming `name`."""
    text = (text or '').strip()
    if not text:
        return ()
    cpus = set()
    for part in text.split(','):
        part = part.strip()
        try:
            if '-' in part:
                lo, hi = (int(v) for v in part.split('-', 1))
                if lo > hi or lo < 0:
                    raise ValueError
                cpus.update(range(lo, hi + 1))
            else:
                cpu = int(part)
                if cpu < 0:
                    raise ValueError
                cpus.add(cpu)
        except ValueError:
            raise ValueError(f"{name}: expected CPU ids like '1' or '0,2-3', got {text!r}") from None
    return tuple(sorted(cpus))


def process_threads(pid=None):
    """Thread ids of this process, or of the running process `pid` (OSError if it is gone). Linux applies a
    scheduling policy and an affinity per thread, and a new thread inherits its creator's: set after
    start-up, they must be set on every thread (the DDS receive and event threads exist by then), or the
    loop waits on threads left at normal priority."""
    if pid is not None:
        return sorted(int(t) for t in os.listdir(f'/proc/{pid}/task'))
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def normal_scheduling(tid=0):
    """Thread `tid` (0: the calling one) off a real-time policy, onto normal scheduling; whether it was moved.
    As a subprocess preexec_fn: the child leaves a real-time policy it inherited before it runs its program,
    so that its start-up (imports, DDS set-up) does not run at that priority (docs/realtime.md).
    SCHED_RESET_ON_FORK would not do: Linux resets the threads a real-time thread starts as well, and the
    DDS threads of a node must keep its priority."""
    if os.sched_getscheduler(tid) in (os.SCHED_FIFO, os.SCHED_RR):
        os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        return True
    return False


def leave_fifo():
    """Every thread of this process that runs on SCHED_FIFO or SCHED_RR back on normal scheduling; the number
    moved. For the clean-up after a stop signal, which has no deadline: same-priority FIFO threads that
    busy-wait on each other (seen inside Fast DDS, docs/realtime.md) never give up a CPU to one another,
    nor to the process's own stop watchdogs at their priority; the kernel keeps a few percent of each CPU
    for normal scheduling only. On normal scheduling the kernel shares the CPUs among them all. A thread
    that is gone or refuses is left as it is."""
    moved = 0
    for tid in process_threads():
        try:
            moved += normal_scheduling(tid)
        except OSError:
            pass
    return moved


def set_process_fifo(pid, priority):
    """Every thread of the running process `pid` on SCHED_FIFO `priority` (raises OSError where refused): for
    a process that has no real-time setting of its own, once it is up."""
    for tid in process_threads(pid):
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))


def set_fifo_priority(priority, warn=print, name='rt_priority'):
    """SCHED_FIFO at `priority` (1..99) for every thread of the process; 0 leaves normal scheduling."""
    if not isinstance(priority, int) or isinstance(priority, bool) or not 0 <= priority <= 99:
        raise ValueError(f'{name}: expected an integer in 0..99 (0: normal scheduling), got {priority!r}')
    if priority == 0:
        return False
    try:
        for tid in process_threads():
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        warn(f'{name} {priority}: SCHED_FIFO refused by the OS ({exc.strerror or exc}); normal scheduling')
        return False
    return True


@contextlib.contextmanager
def fifo_thread(priority):
    """The calling thread (and the threads it starts meanwhile) on SCHED_FIFO `priority` for the block,
    then back to its former policy; yields False, with the policy unchanged, where the OS refuses. A process
    started from it inherits the priority for its start-up unless started with preexec_fn=normal_scheduling."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError):
        yield False
        return
    try:
        yield True
    finally:
        os.sched_setscheduler(0, policy, param)


def fifo_permitted():
    """True where this process may use SCHED_FIFO (root, CAP_SYS_NICE or an rtprio limit)."""
    with fifo_thread(1) as permitted:
        return permitted


def set_affinity(cpus, warn=print, name='cpu_affinity'):
    """Pin every thread of the process to `cpus` (a tuple of CPU ids); () leaves every CPU."""
    if not cpus:
        return False
    try:
        for tid in process_threads():
            os.sched_setaffinity(tid, set(cpus))
    except OSError as exc:
        warn(f'{name} {",".join(map(str, cpus))}: refused by the OS ({exc.strerror or exc}); every CPU')
        return False
    return True


def lock_memory(warn=print, name='lock_memory', libc=None):
    """mlockall(MCL_CURRENT | MCL_FUTURE): no page of the process is paged out (nor faulted in later
    from swap) during the loop."""
    try:
        libc = libc or ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)
        rc = libc.mlockall(MCL_CURRENT | MCL_FUTURE)
    except (OSError, AttributeError) as exc:
        warn(f'{name}: mlockall unavailable ({exc}); memory not locked')
        return False
    if rc != 0:
        err = ctypes.get_errno()
        warn(f'{name}: mlockall refused by the OS ({os.strerror(err)}; raise RLIMIT_MEMLOCK, '
             f'`ulimit -l unlimited`); memory not locked')
        return False
    return True


class GcPolicy:
    """'auto': Python's own collection (nothing changes). 'freeze': see the module's docstring."""

    def __init__(self, mode='auto', collect_period=1.0, name='gc_mode'):
        if mode not in GC_MODES:
            raise ValueError(f"{name}: expected one of {', '.join(GC_MODES)}, got {mode!r}")
        if not collect_period > 0:
            raise ValueError(f'gc_collect_period: expected > 0 s, got {collect_period!r}')
        self.mode = mode
        self.collect_period = float(collect_period)
        self.collections = 0
        self._next = None

    def after_startup(self, now):
        """Call once when the node is built, before its loop; `now` in seconds (any monotonic clock)."""
        if self.mode != 'freeze':
            return
        gc.collect()
        gc.freeze()
        gc.disable()
        self._next = now + self.collect_period

    def maybe_collect(self, now):
        """Between callbacks: collect generation 0 if its period is up. True if it collected."""
        if self._next is None or now < self._next:
            return False
        gc.collect(0)
        self.collections += 1
        self._next = now + self.collect_period
        return True

    def release(self):
        """Back to Python's automatic collection (at shutdown, and for tests)."""
        if self.mode == 'freeze':
            gc.unfreeze()
            gc.enable()
            self._next = None


def apply_settings(priority=0, cpus='', memory_locked=False, warn=print):
    """The three OS settings at once; {setting: applied?}. Affinity first: a FIFO thread is placed on
    its CPUs before it can run at its priority."""
    cpu_ids = parse_cpus(cpus)
    return {'cpu_affinity': set_affinity(cpu_ids, warn),
            'rt_priority': set_fifo_priority(priority, warn),
            'lock_memory': lock_memory(warn) if memory_locked else False}
