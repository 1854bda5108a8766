"""Evidence that the host starved a set of processes (Linux /proc; no ROS import).

A real-time flight of the Python stack on a shared machine can fail because the machine ran something
else: the failure then says nothing about the code. The direct measure is run-queue wait, the time a
thread was ready to run and got no CPU (/proc/<pid>/task/<tid>/schedstat, field 2), sampled over short
intervals so that a stall shows even when a whole attempt averages it away; and the VM host's steal time
(/proc/stat). `StarvationWatch` samples the main thread (where the executor spins) of each watched
process in a thread of its own and names what it saw: a process that waited for a CPU more than
`threshold` of an interval, or steal above `steal_threshold_percent` over the watch.
"""

import threading
import time


def run_queue(pid):
    """(ns on a CPU, ns waiting on a run queue) of the main thread of `pid`, or None (gone, unreadable)."""
    try:
        with open(f'/proc/{pid}/task/{pid}/schedstat') as fh:
            fields = fh.read().split()
        return int(fields[0]), int(fields[1])
    except (OSError, ValueError, IndexError):
        return None


def cpu_steal():
    """(steal, total) jiffies of all CPUs (/proc/stat), or (0, 0) where unreadable."""
    try:
        with open('/proc/stat') as fh:
            fields = [int(v) for v in fh.readline().split()[1:]]
        return fields[7], sum(fields[:8])
    except (OSError, ValueError, IndexError):
        return 0, 0


class StarvationWatch:
    """Samples run-queue wait of `processes()` ({name: pid}, asked at every sample, so processes that start
    later are watched from then on) every `interval` seconds until `stop()`."""

    def __init__(self, processes, interval=0.5, threshold=0.15, steal_threshold_percent=10.0):
        self.processes = processes
        self.interval = interval
        self.threshold = threshold
        self.steal_threshold_percent = steal_threshold_percent
        self.worst = {}                 # name: largest share of an interval spent waiting for a CPU
        self._last = {}                 # name: (pid, wall ns, wait ns)
        self._steal0 = cpu_steal()
        self._steal1 = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(self.interval):
            self.sample()

    def sample(self):
        for name, pid in dict(self.processes()).items():
            # The clock is read after the file: this thread may itself be held off between the two, and
            # the interval then comes out longer, never the share larger than it was.
            stat = run_queue(pid)
            now = time.monotonic_ns()
            if stat is None:
                continue
            last = self._last.get(name)
            if last is not None and last[0] == pid and now > last[1]:
                share = (stat[1] - last[2]) / (now - last[1])
                if 0.0 <= share <= 1.0:        # beyond 1: a counter discontinuity, not evidence
                    self.worst[name] = max(self.worst.get(name, 0.0), share)
            self._last[name] = (pid, now, stat[1])

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self._steal1 = cpu_steal()

    def steal_percent(self):
        (s0, t0), (s1, t1) = self._steal0, self._steal1 or cpu_steal()
        return 100.0 * (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0

    def evidence(self):
        """What shows the host starved the processes (empty: nothing)."""
        found = [f'{name} waited for a CPU {100 * share:.0f} % of a {self.interval:g} s interval'
                 for name, share in sorted(self.worst.items()) if share > self.threshold]
        steal = self.steal_percent()
        if steal > self.steal_threshold_percent:
            found.append(f'host CPU steal {steal:.1f} %')
        return found

    def describe(self):
        return ', '.join(f'{name} {100 * share:.0f} %' for name, share in sorted(self.worst.items())) or 'none'
