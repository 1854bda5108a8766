"""A guard against SCHED_FIFO child processes that hold every CPU (Linux /proc; no ROS import).

Real-time flights run the stack's nodes on SCHED_FIFO. A fault in them that spins (seen once: two node
processes, each with its main thread and its Fast DDS writer thread running in user space, for 29
minutes, docs/realtime.md) takes every CPU from everything on normal scheduling or a lower priority: the
process that started them, and so the test or the run that waits for them, never runs again. The
kernel leaves normal scheduling a share of every second: its real-time throttling
(kernel.sched_rt_runtime_us, 95 % of the period by default) or, where that is off as on this machine's
kernel (the runtime equal to the period), its server for normal tasks. That is enough for a thread that
wakes once a second; a SCHED_FIFO thread of the spinners' own priority gets nothing.

`FifoGuard` is such a thread. It samples the CPU time of the watched process's descendants that run on
SCHED_FIFO at or above a priority (`descendants`), and when together they have used at least `share` of
all CPUs for `hold_s` seconds in a row (`Saturation`), it kills those among them that used a quarter of
a CPU or more in the last interval (SIGKILL: a spinning process may never reach its signal handlers)
and keeps a line that says which ones and why. A flight of the stack at 500 Hz uses about half of this
2-core machine (62-103 % in the worst one second of a run of the fault tests: a late wake-up of the guard
inflates a one-second figure; never 80 % for 15 s); two spinning processes used 90-93 % of a CPU each,
the rest of what throttling allows going to the processes below them.
"""

import collections
import os
import signal
import threading
import time

SCHED_FIFO = 1   # the policy field of /proc/<pid>/stat
Process = collections.namedtuple('Process', 'pid name policy priority cpu_s')


def _stat(pid, proc):
    with open(f'{proc}/{pid}/stat') as f:
        text = f.read()
    name = text[text.index('(') + 1:text.rindex(')')]
    fields = text[text.rindex(')') + 2:].split()   # fields[0] is field 3 of proc(5), the state
    return name, int(fields[1]), fields


def descendants(root_pid, proc='/proc'):
    """Every live descendant of root_pid: Process(pid, name, policy, rt priority, user + system CPU s)."""
    tick = os.sysconf('SC_CLK_TCK')
    parent, stats = {}, {}
    for entry in os.listdir(proc):
        if not entry.isdigit():
            continue
        try:
            name, ppid, fields = _stat(entry, proc)
        except (OSError, ValueError, IndexError):
            continue   # exited while listed
        parent[int(entry)] = ppid
        stats[int(entry)] = (name, fields)
    found = []
    for pid in stats:
        ancestor = parent.get(pid)
        while ancestor not in (None, 0, 1, root_pid):
            ancestor = parent.get(ancestor)
        if ancestor == root_pid and pid != root_pid:
            name, fields = stats[pid]
            # proc(5) fields 14, 15 (utime, stime), 40 (rt_priority), 41 (policy)
            found.append(Process(pid, name, int(fields[38]), int(fields[37]),
                                 (int(fields[11]) + int(fields[12])) / tick))
    return found


class Saturation:
    """Decides, from successive samples of CPU time, when processes have held `share` of `cpus` CPUs for
    `hold_s` seconds in a row."""

    def __init__(self, cpus, share=0.9, hold_s=15.0):
        if not 0.0 < share <= 1.0:
            raise ValueError(f'share: {share!r} is not in (0, 1]')
        if not hold_s > 0.0:
            raise ValueError(f'hold_s: {hold_s!r} is not positive')
        self.cpus, self.share, self.hold_s = cpus, share, hold_s
        self._previous = None     # (time s, {pid: cpu s})
        self._since = None        # start of the current saturated stretch
        self.last_share = 0.0
        self.last_use = {}        # pid: CPUs it used over the last interval (pids seen in both samples)
        self.peak_share = 0.0     # the largest share of any one sample interval

    def sample(self, now_s, cpu_s_by_pid):
        """Feed one sample; True when the saturated stretch has lasted hold_s."""
        previous, self._previous = self._previous, (now_s, dict(cpu_s_by_pid))
        if previous is None or now_s <= previous[0]:
            return False
        dt = now_s - previous[0]
        self.last_use = {pid: (cpu - previous[1][pid]) / dt for pid, cpu in cpu_s_by_pid.items()
                         if pid in previous[1]}
        self.last_share = sum(self.last_use.values()) / self.cpus
        self.peak_share = max(self.peak_share, self.last_share)
        if self.last_share < self.share:
            self._since = None
            return False
        if self._since is None:
            self._since = previous[0]
        return now_s - self._since >= self.hold_s

    def restart(self):
        """Forget the samples and the stretch (after the processes were dealt with); the peak stays."""
        self._previous = self._since = None


class FifoGuard:
    """A daemon thread on normal scheduling: kills the SCHED_FIFO descendants (priority >= min_priority)
    of root_pid once they saturate the CPUs (`Saturation`); `events` keeps a line for each time it did."""

    SPINNING_CPUS = 0.25   # a process killed on saturation used at least this many CPUs in the last interval

    def __init__(self, min_priority=1, root_pid=None, share=0.8, hold_s=15.0, period_s=1.0, proc='/proc'):
        self.min_priority, self.root_pid = min_priority, root_pid or os.getpid()
        self.period_s, self.proc = period_s, proc
        self.saturation = Saturation(os.cpu_count() or 1, share, hold_s)
        self.events = []
        self.errors = []          # what a failed sample raised (the guard samples on)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='fifo_guard', daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _watched(self):
        return [p for p in descendants(self.root_pid, self.proc)
                if p.policy == SCHED_FIFO and p.priority >= self.min_priority]

    @property
    def alive(self):
        return self._thread.is_alive()

    def _run(self):
        while not self._stop.wait(self.period_s):
            try:
                self._check()
            except Exception as exc:   # noqa: BLE001 - a guard that stops guards nothing
                self.errors.append(repr(exc))

    def _check(self):
        watched = self._watched()
        if not self.saturation.sample(time.monotonic(), {p.pid: p.cpu_s for p in watched}):
            return
        use = self.saturation.last_use
        spinning = [p for p in watched if use.get(p.pid, 0.0) >= self.SPINNING_CPUS]
        for p in spinning:
            try:
                os.kill(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.events.append(
            f'SCHED_FIFO processes {", ".join(f"{p.name} ({p.pid}, priority {p.priority})" for p in spinning)} '
            f'held {self.saturation.last_share:.0%} of the {self.saturation.cpus} CPUs for '
            f'{self.saturation.hold_s:g} s or more: killed')
        self.saturation.restart()
