"""Evidence that the host starved a set of processes, tied to a failure (Linux /proc; no ROS import).

A real-time flight of the Python stack on a shared machine can fail because the machine ran something
else: the failure then says nothing about the code. The direct measure is run-queue wait, the time a
thread was ready to run and got no CPU (/proc/<pid>/task/<tid>/schedstat, field 2), and the VM host's
steal time (/proc/stat). `StarvationWatch` samples both over short intervals (SAMPLE_S) and keeps every
sample with its wall-clock interval, so that the waiting can be placed in time.

Only the stack's processes and the host are evidence. A test's observers (its probe or monitor, the bag
recorder) are sampled apart (`StarvationWatch(observers=...)`, `observer_samples`) and never enter
`explain`: an observer held off says that its own counts may be wrong, not that the stack starved.

Waiting is normal on two shared cores: in flights that passed, some process of the stack waited for a CPU
more than 15 % of a 0.5 s interval in nearly every flight. Such waiting is spread thin (a few ms at a
time) and does not stop the loop. So a failure counts as the host's only when `explain` finds starvation
that could have caused it (`Failure`):
- in its window: the interval in which the failed assertion's event happened (the unexpected failsafe's
  stamp back to its input_timeout before it, the tracking window that broke, the pause of a stream);
  a sample that lies partly outside counts pro rata, by the part of it inside (a 0.5 s sample that
  overlaps the window by 0.1 s counts a fifth of its waiting), and so does one longer than the span;
- of its size: `gap_s` is the pause of the loop that the failure needs (the failsafe's input_timeout,
  the time a stream's missing messages span, the loop delay the plant reported); some watched process
  must have waited for a CPU at least EXPLAINS_SHARE of `gap_s` within a span of `gap_s` plus two sample
  intervals inside the window, or the host must have stolen that much of every CPU there.
Waiting spread over a long window does not add up to a stall: it is counted only within such a span.
Some failures need no single pause (`Failure.kind`):
- 'pause' (the default): one pause of `gap_s` causes it (a failsafe, a crash, tracking after a long stall);
- 'pauses': one pause or many short ones over the window (`stream_short`: a stream short of messages; the
  controller skips to the newest measurement after each stall of its own);
- 'slow_host': no pause long enough to cause it was seen (`slow_host`: tracking beyond its bound with the
  loop's stalls all short): only a host slow over the whole window explains it.
For 'pauses' and 'slow_host', the host's steal over the whole window (of a second or more) explains the
failure in proportion only: a steal share explains a shortfall of at most that share (`Failure.shortfall`:
the share of a stream's messages missing, the share of a tracking error beyond its bound), and only from
STEAL_FLOOR_SHARE of every CPU on (twice the most a normal flight sees). 10 % steal explains a stream 5 %
short, not one 12 % short. Steal is the host's alone: no defect of the stack raises it; a run-queue wait
it is not (the stack's own processes make that), so waiting counts for one pause only.
"""

import bisect
import collections
import math
import os
import threading
import time

# Run-queue wait and steal are sampled over intervals this long (the sampler reads one small file a
# process: about 20 us a sample of six processes).
SAMPLE_S = 0.05
# A stall of `gap_s` explains a failure when a process waited for a CPU at least this share of `gap_s`
# within a span of `gap_s` + 2 SAMPLE_S: a stall about as long as the gap (a process held off by the host
# is ready to run the whole time; a tenth is left for the part of a period it would have slept anyway).
# Measured in normal flights against it: NORMAL_WAIT_S.
EXPLAINS_SHARE = 0.9
# The most any node process of the realtime stack waited for a CPU within a span of 0.15 / 0.35 / 1 s
# (./heli bench run_queue_wait, 15 s flights under heli_launch, the machine shared with another
# job's CPU benchmarks, load average 3-6, three flights at each rate): in the two that flew through (one at
# 500 Hz, one at 250 Hz) at most 78 / 210 / 448 ms (the controller); in the four that crashed, 97-101 /
# 244-254 / 493-717 ms. So a failsafe at the default 0.25 s input_timeout needs 225 ms of waiting within
# 0.35 s: more than the flights that flew showed, less than each crashed one. (Waiting more than 15 % of a
# 0.5 s interval, the evidence these tests took before, was in every one of the six flights.)
NORMAL_WAIT_S = {0.15: 0.078, 0.35: 0.210, 1.0: 0.448}

# Steal over a whole window explains a failure of kind 'pauses' or 'slow_host' only when the window lasts
# STEAL_WINDOW_S or more, the host took at least STEAL_FLOOR_SHARE of every CPU there (twice the 5 % of
# normal flights: less is no evidence at all), and that share is at least the failure's shortfall
# (`Failure.shortfall`): the host that took a share of the CPUs can have cost the stack that share of its
# messages, or that share of a tracking error, and no more. Flights here see 0.1-5 % steal. The attempts
# that showed the need, in one hour: servo_command at 486.8-488.6 Hz over 10 s (2.3-2.6 % short; the
# controller skipped to the newest measurement 134-176 times, after short stalls) with 15-30 % steal over
# the window; then yaw 0.35 deg against 0.25 (29 % of the error beyond the bound) with 12 % steal and no
# loop stall over 34 ms, which this rule no longer explains. In the same hour a bare timer thread at
# SCHED_FIFO 40 on the otherwise idle machine woke more than one 2 ms period late 2.5-3.1 % of the time, and
# the bare-rclpy floor of `./heli bench realtime` had 8-15 % of its periods over 2x (0.01-0.02 % in a
# normal hour). (Before, a tenth of every CPU excused any shortfall of a tracking bound, whatever its size,
# and a quarter of every CPU over a second any pause: neither was in proportion to the failure.)
STEAL_FLOOR_SHARE = 0.10
STEAL_WINDOW_S = 1.0

# The watch's own sampling is evidence about the process it runs in, a test's observer: when it took fewer
# than this share of its samples over a window, that process was held off (`StarvationWatch.
# observer_starved`). Seen in CI: every stream counted at 20-58 Hz of 500 by a probe whose watch sampled 4
# times in 3.8 s, while the nodes ran as usual (the plant on a CPU 31 % of the window, waiting 3 %). It is
# printed beside a failure, never evidence for it: the observer is not the stack (module docstring).
OBSERVER_STARVED_SHARE = 0.25

# A start gate (realtime_start_answers prompt answers in a row, about 0.1 s) that stays shut over a whole
# window needs the host to hold the loop off throughout: some process waiting at least this share of the
# window (the flights that flew, above, waited at most 45 % of their worst second).
SUSTAINED_SHARE = 0.5

# The shortest stall of the loop (the plant's 'loop delay max (state periods)' on /diagnostics,
# heli_sim.closed_loop.LoopDelay) that explains a tracking failure or a crash. Offline (the paper's
# scenario at 500 Hz without noise, the controller's command held once from t = 10 s, max |e1| from t = 5 s,
# roll / pitch / yaw deg): no hold 0.007 / 0.018 / 0.042; held 0.02 s 0.019 / 0.019 / 0.042; 0.05 s 0.089 /
# 0.051 / 0.136; 0.08 s 0.21 / 0.08 / 0.34; 0.1 s 0.32 / 0.09 / 0.51; 0.2 s 1.16 / 0.43 / 1.84. From 0.05 s
# a hold adds a tenth of a degree to a real-time flight's own error (0.088 / 0.128 / 0.53 deg measured),
# enough to cross the tightest bound; a shorter one adds a few hundredths. Normal flights (above) reported
# loop delays up to 22 periods of 500 Hz (44 ms) and 14 of 250 Hz (56 ms).
SHORTEST_EXPLAINING_STALL_S = 0.05
# The shortest stall of the loop that explains a crash (80 deg). Offline, the same scenario with the command
# held once: held 0.2 / 0.3 / 0.4 / 0.5 s from t = 0.5 s, max |e1| yaw 5.6 / 5.6 / 10.6 / 27 deg, no crash;
# 0.7 s: crash; from t = 10 s, held 0.5 s 17 deg, 0.7 s 25 deg, no crash; 1.0 s: crash. A crash after a
# shorter stall than this is not the host's.
SHORTEST_CRASH_STALL_S = 0.5

# One process, one interval: the main thread's run-queue wait and time on a CPU over it, and the kernel
# function it was sleeping in when the interval ended ('' running or unknown: /proc/<pid>/task/<pid>/wchan).
Sample = collections.namedtuple('Sample', 'name start_ns end_ns wait_ns run_ns wchan', defaults=(None, ''))
StealSample = collections.namedtuple('StealSample', 'start_ns end_ns steal_ns')  # ns stolen of each CPU
Verdict = collections.namedtuple('Verdict', 'explained evidence seen')
KINDS = ('pause', 'pauses', 'slow_host')


class Failure(collections.namedtuple('Failure', 'what start_ns end_ns gap_s processes span_s kind shortfall')):
    """A failed assertion as starvation would have to explain it: `what` (its message), the window
    [start_ns, end_ns) (wall-clock ns, the clock the realtime nodes stamp with) in which its event
    happened, `gap_s` the pause of the loop that causes it (None: no pause causes it, a node that exited,
    more messages than the grid holds), `processes` the names of the stack's processes whose waiting counts
    (None: every watched process of the stack; (): none, only the host's steal), `span_s` the span the
    waiting is summed over (None: `gap_s` and a sample either side; the window, for a failure that needs
    the host to hold the loop off throughout, such as a start gate that never opened), `kind` what may
    cause it (module docstring: 'pause', 'pauses', 'slow_host'), `shortfall` the share of the failure that
    the host's steal over the window must account for (kinds 'pauses' and 'slow_host'; None: the share of
    the window that `gap_s` spans, a stream's missing messages; required for 'slow_host')."""

    def __new__(cls, what, start_ns, end_ns, gap_s, processes=None, span_s=None, kind='pause', shortfall=None):
        if not end_ns >= start_ns:
            raise ValueError(f'failure window: end_ns {end_ns} before start_ns {start_ns}')
        if gap_s is not None and not gap_s > 0:
            raise ValueError(f'failure gap_s must be > 0 s, got {gap_s}')
        if kind not in KINDS:
            raise ValueError(f"failure kind: expected one of {', '.join(KINDS)}, got {kind!r}")
        if shortfall is not None and not 0 < shortfall <= 1:
            raise ValueError(f'failure shortfall: expected a share in (0, 1], got {shortfall}')
        if kind == 'slow_host' and shortfall is None:
            raise ValueError('failure of kind slow_host: its shortfall (the share of the error beyond its bound) '
                             'is needed')
        return super().__new__(cls, what, int(start_ns), int(end_ns), None if gap_s is None else float(gap_s),
                               None if processes is None else tuple(processes), span_s, kind,
                               None if shortfall is None else float(shortfall))

    def shortfall_share(self):
        """The share of the failure that steal over its window must account for (`shortfall`, or the share
        of the window that `gap_s` spans, at most 1)."""
        if self.shortfall is not None:
            return self.shortfall
        window_s = (self.end_ns - self.start_ns) / 1e9
        if self.gap_s is None or not window_s > 0:
            return 1.0
        return min(1.0, self.gap_s / window_s)


def excess_share(values, bounds):
    """The share of the largest error beyond its bound, over the axes: max of (value - bound) / value where
    a value exceeds its bound (1 where it is not finite), 0 where none does. The part of a tracking error
    that something beyond the stack's normal running must account for."""
    worst = 0.0
    for value, bound in zip(values, bounds):
        if value <= bound:
            continue
        worst = max(worst, 1.0 if not math.isfinite(value) else min(1.0, (value - bound) / value))
    return worst


def run_queue(pid):
    """(ns on a CPU, ns waiting on a run queue) of the main thread of `pid`, or None (gone, unreadable)."""
    try:
        with open(f'/proc/{pid}/task/{pid}/schedstat') as fh:
            fields = fh.read().split()
        return int(fields[0]), int(fields[1])
    except (OSError, ValueError, IndexError):
        return None


def sleeping_in(pid):
    """The kernel function the main thread of `pid` sleeps in ('' when it runs, is gone or unreadable)."""
    try:
        with open(f'/proc/{pid}/task/{pid}/wchan') as fh:
            where = fh.read().strip()
    except OSError:
        return ''
    return '' if where == '0' else where


def cpu_steal():
    """(steal, total) jiffies of all CPUs (/proc/stat), or (0, 0) where unreadable."""
    try:
        with open('/proc/stat') as fh:
            fields = [int(v) for v in fh.readline().split()[1:]]
        return fields[7], sum(fields[:8])
    except (OSError, ValueError, IndexError):
        return 0, 0


def _overlap(a, b, lo, hi):
    """The length of [a, b) inside [lo, hi)."""
    return max(0, min(b, hi) - max(a, lo))


def _weighed(intervals, lo, hi):
    """The sum of the values of (start, end, value) intervals, each weighed by the share of it that lies
    inside [lo, hi) (pro rata: a 0.5 s interval overlapping it by 0.1 s counts a fifth of its value)."""
    return sum(v * _overlap(a, b, lo, hi) / (b - a) for a, b, v in intervals if b > a)


def _most_in_span(intervals, start_ns, end_ns, span_ns):
    """The largest weighed sum (`_weighed`) of the (start, end, value) intervals over any span of `span_ns`
    inside [start_ns, end_ns] (the whole of it when it is shorter than the span). An interval counts by
    the part of it inside the span, however long it is."""
    inside = sorted((a, b, v) for a, b, v in intervals if b > a and b > start_ns and a < end_ns)
    if not inside:
        return 0
    if end_ns - start_ns <= span_ns:
        return _weighed(inside, start_ns, end_ns)
    last = end_ns - span_ns
    # The weighed sum is piecewise linear in the span's start, so it is largest where an edge of the span
    # meets an edge of an interval, or at either end.
    starts = {start_ns, last}
    for a, b, _ in inside:
        starts.update(t for t in (a, b, a - span_ns, b - span_ns) if start_ns < t < last)
    firsts = [a for a, _, _ in inside]
    ends = [b for _, b, _ in inside]
    ordered = all(x <= y for x, y in zip(ends, ends[1:]))   # consecutive samples (one process, or steal)
    best = 0
    for t in starts:
        i = bisect.bisect_right(ends, t) if ordered else 0
        j = bisect.bisect_left(firsts, t + span_ns)
        best = max(best, _weighed(inside[i:j], t, t + span_ns))
    return best


def explain(failure, samples, steal_samples=(), share=EXPLAINS_SHARE, interval_s=SAMPLE_S):
    """Verdict(explained, evidence, seen) of `failure` against the run-queue `samples` of the stack's
    processes and the host's `steal_samples` (module docstring). `evidence` names what explains the
    failure (empty when nothing does); `seen` names the most each process waited for a CPU in such a span
    of the window, and the steal, in any case."""
    if failure.gap_s is None:
        return Verdict(False, [], 'no stall of the host causes this')
    pad = int(interval_s * 1e9)
    lo, hi = failure.start_ns - pad, failure.end_ns + pad
    span = int(failure.gap_s * 1e9) + 2 * pad if failure.span_s is None else int(failure.span_s * 1e9)
    need = share * failure.gap_s
    by_name = collections.defaultdict(list)
    for s in samples:
        if failure.processes is None or s.name in failure.processes:
            by_name[s.name].append((s.start_ns, s.end_ns, s.wait_ns))
    waited = {name: _most_in_span(v, lo, hi, span) / 1e9 for name, v in by_name.items()}
    stolen = _most_in_span(steal_samples, lo, hi, span) / 1e9
    one_pause = failure.kind != 'slow_host'
    evidence = [f'{name} waited for a CPU {1e3 * w:.0f} ms within {span / 1e9:.2f} s of the window'
                for name, w in sorted(waited.items()) if one_pause and w >= need]
    if one_pause and stolen >= need:
        evidence.append(f'the VM host took {1e3 * stolen:.0f} ms of every CPU within {span / 1e9:.2f} s of the '
                        'window')
    spread = ''
    if failure.kind != 'pause':
        # Steal over the whole window, each sample pro rata: explains a shortfall of at most its share.
        window_s = (failure.end_ns - failure.start_ns) / 1e9
        over = _weighed(steal_samples, failure.start_ns, failure.end_ns) / 1e9
        taken = over / window_s if window_s > 0 else 0.0
        short = failure.shortfall_share()
        spread = (f'; host steal over the {window_s:.2f} s window {100 * taken:.1f} % against a shortfall of '
                  f'{100 * short:.1f} %')
        if window_s >= STEAL_WINDOW_S and taken >= STEAL_FLOOR_SHARE and taken >= short:
            evidence.append(f'the VM host took {1e3 * over:.0f} ms of every CPU over the {window_s:.2f} s window '
                            f'({100 * taken:.1f} %: at least {100 * STEAL_FLOOR_SHARE:.0f} % and the failure\'s '
                            f'{100 * short:.1f} % shortfall)')
    window = f'{(hi - lo) / 1e9:.2f} s window'
    if not waited and not steal_samples:
        seen = f'no run-queue samples in the {window}'
    else:
        seen = (f'the most waited for a CPU within {span / 1e9:.2f} s of the {window}: '
                + (', '.join(f'{name} {1e3 * w:.0f} ms' for name, w in sorted(waited.items())) or 'no process')
                + f'; host steal {1e3 * stolen:.0f} ms; a {1e3 * failure.gap_s:.0f} ms pause needs '
                f'{1e3 * need:.0f} ms' + spread)
    if not evidence:
        doing = activity(samples, lo, hi, failure.processes)
        if doing:
            seen += f'; over the window {doing}'
    return Verdict(bool(evidence), evidence, seen)


def _main_thread_samples(samples, start_ns, end_ns, processes=None):
    """[(name, its samples)] by name, of the samples inside [start, end) that carry time on a CPU, of
    `processes` (None: all)."""
    by_name = collections.defaultdict(list)
    for smp in samples:
        if smp.run_ns is not None and smp.start_ns >= start_ns and smp.end_ns <= end_ns and (
                processes is None or smp.name in processes):
            by_name[smp.name].append(smp)
    return sorted(by_name.items())


# A process counts as blocked over a window when its main thread ran less than this share of the sampled
# time there and waited for a CPU less than it too: asleep in the kernel (on a lock, I/O), not starved and
# not working. A realtime node at 500 Hz is on a CPU about 20-50 % of the time. Seen in the fault tests:
# the plant's true_state paused 0.67 s while its main thread ran 5 ms of 736 ms, waited 11 ms, and slept
# in futex_do_wait in every sample (a new participant had just joined the domain each time; the lock was
# not identified).
BLOCKED_RUN_SHARE = 0.05


def blocked(samples, start_ns, end_ns, processes=None, share=BLOCKED_RUN_SHARE):
    """The processes (of `processes`, or all) whose main thread was blocked over [start, end) (see
    BLOCKED_RUN_SHARE), with what it did there (`activity`); '' if none was, or no sample says."""
    found = []
    for name, inside in _main_thread_samples(samples, start_ns, end_ns, processes):
        span = sum(x.end_ns - x.start_ns for x in inside)
        if span and sum(x.run_ns for x in inside) < share * span and sum(x.wait_ns for x in inside) < share * span:
            found.append(name)
    return activity(samples, start_ns, end_ns, found) if found else ''


def activity(samples, start_ns, end_ns, processes=None):
    """What each process's main thread did over [start, end), from the samples that lie inside it: time
    on a CPU, waiting for one, and the rest off the CPU (asleep: blocked on a lock, I/O or a timer), with
    the kernel functions it was found sleeping in. A pause that the host did not cause shows here as
    running (its own work: a compile, a collection) or as sleeping (blocked). '' without such samples."""
    parts = []
    for name, found in _main_thread_samples(samples, start_ns, end_ns, processes):
        span = sum(x.end_ns - x.start_ns for x in found)
        run, wait = sum(x.run_ns for x in found), sum(x.wait_ns for x in found)
        where = collections.Counter(x.wchan for x in found if x.wchan)
        asleep = ', '.join(f'{w} {n}x' for w, n in where.most_common(3))
        parts.append(f'{name} ran {1e3 * run / 1e9:.0f} ms, waited {1e3 * wait / 1e9:.0f} ms, was off the CPU '
                     f'{1e3 * max(0, span - run - wait) / 1e9:.0f} ms of {1e3 * span / 1e9:.0f} ms'
                     + (f' (asleep in {asleep} of {len(found)} samples)' if asleep else ''))
    return '; '.join(parts)


def loop_stall(what, start_ns, end_ns, loop_delay_s, shortest_s=SHORTEST_EXPLAINING_STALL_S):
    """The Failure of a tracking failure or a crash in [start, end) given the largest loop delay, s, the
    plant reported over it; None when that delay is shorter than `shortest_s`: no stall of the loop
    explains it then."""
    if loop_delay_s < shortest_s:
        return None
    return Failure(what, start_ns, end_ns, loop_delay_s)


def stream_short(what, start_ns, end_ns, missing_s, processes=None):
    """The Failure of a stream short of messages over [start, end): `missing_s` the span of its missing
    messages, lost in one pause or in many over the window (kind 'pauses')."""
    return Failure(what, start_ns, end_ns, missing_s, processes, kind='pauses')


def slow_host(what, start_ns, end_ns, loop_delay_s, shortfall):
    """The Failure of a tracking failure over [start, end) whose longest loop stall, `loop_delay_s`, is too
    short to cause it (kind 'slow_host'): only the host's steal over the whole window explains it, and only
    when its share is at least `shortfall`, the share of the error beyond its bound (`excess_share`)."""
    return Failure(what, start_ns, end_ns, loop_delay_s, kind='slow_host', shortfall=max(shortfall, 1e-9))


def sustained(what, start_ns, end_ns, processes=None, share=SUSTAINED_SHARE):
    """The Failure of a start-up that did not happen over [start, end) (streams that never appeared, a start
    gate that never opened): explained only by waiting of `share` of the whole window."""
    window_s = (end_ns - start_ns) / 1e9
    return Failure(what, start_ns, end_ns, share * window_s / EXPLAINS_SHARE, processes, span_s=window_s)


def judge(failures, samples, steal_samples=(), share=EXPLAINS_SHARE, interval_s=SAMPLE_S):
    """(explained, text) for the failures of one attempt against the stack's run-queue `samples` and the
    host's `steal_samples`: explained only when every failure is, since one the host did not cause is a
    defect whatever else the host did; `text` names each failure with its verdict."""
    lines, explained = [], bool(failures)
    for f in failures:
        v = explain(f, samples, steal_samples, share, interval_s)
        explained = explained and v.explained
        lines.append(f'{f.what} [{"starved: " + "; ".join(v.evidence) if v.explained else "not starvation"}: '
                     f'{v.seen}]')
    return explained, '\n'.join(lines)


class StarvationWatch:
    """Samples the run-queue wait of the main thread (where the executor spins) of each of `processes()`
    ({name: pid} of the stack's processes, asked at every sample, so processes that start later are watched
    from then on) and the host's steal every `interval` seconds: in a thread of its own (`thread=True`,
    until `stop()`), or at each call of `sample()`. Every sample is kept (`samples`, `steal_samples`) for
    `explain`. The test's observers (`observers()`, {name: pid}: a probe, a recorder) are sampled into
    `observer_samples`, which describe them and never explain a failure of the stack."""

    def __init__(self, processes, interval=SAMPLE_S, threshold=0.15, steal_threshold_percent=10.0, thread=True,
                 observers=None):
        self.processes = processes
        self.observers = observers      # () -> {name: pid} of the test's observers, sampled apart
        self.observer_samples = []      # never evidence (module docstring)
        self.interval = interval
        self.threshold = threshold
        self.steal_threshold_percent = steal_threshold_percent
        self.worst = {}                 # name: largest share of an interval spent waiting for a CPU
        self.samples = []
        self.steal_samples = []
        self._cpus = os.cpu_count() or 1
        self._last = {}                 # name: (pid, wall ns, wait ns, ns on a CPU)
        self._steal0 = self._steal_last = (time.time_ns(), *cpu_steal())
        self._steal1 = None
        self._next = 0.0
        self._stop = threading.Event()
        self._thread = None
        if thread:
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()

    def _run(self):
        while not self._stop.wait(self.interval):
            self.sample()

    def sample_due(self):
        """sample() if `interval` has passed since the last (for a caller's own loop)."""
        if time.monotonic() >= self._next:
            self._next = time.monotonic() + self.interval
            self.sample()

    def sample(self):
        observers = dict(self.observers()) if self.observers is not None else {}
        for name, pid in [*dict(self.processes()).items(), *observers.items()]:
            observer = name in observers
            # The clock is read after the file: this thread may itself be held off between the two, and
            # the interval then comes out longer, never the wait larger than it was.
            stat = run_queue(pid)
            now = time.time_ns()
            if stat is None:
                continue
            last = self._last.get(name)
            if last is not None and last[0] == pid and now > last[1]:
                wait, run = stat[1] - last[2], stat[0] - last[3]
                if 0 <= wait <= now - last[1]:      # beyond the interval: a counter discontinuity
                    smp = Sample(name, last[1], now, wait, max(0, run), sleeping_in(pid))
                    if observer:
                        self.observer_samples.append(smp)
                    else:
                        self.samples.append(smp)
                        self.worst[name] = max(self.worst.get(name, 0.0), wait / (now - last[1]))
            self._last[name] = (pid, now, stat[1], stat[0])
        now = time.time_ns()
        steal, total = cpu_steal()
        then, steal0, total0 = self._steal_last
        if total > total0:
            # jiffies of all CPUs: the share stolen over the interval, as seconds of each CPU.
            self.steal_samples.append(StealSample(then, now, (steal - steal0) * (now - then) // (total - total0)))
        self._steal_last = (now, steal, total)

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._steal1 = cpu_steal()

    def observer_starved(self, start_ns, end_ns, share=OBSERVER_STARVED_SHARE):
        """Why the process this watch runs in was held off over [start, end), or None: its sampler ran
        fewer than `share` of the times its interval allows there (one steal sample a run)."""
        runs = sum(1 for x in self.steal_samples if start_ns <= x.end_ns < end_ns)
        expected = (end_ns - start_ns) / 1e9 / self.interval
        if expected < 1 or runs >= share * expected:
            return None
        return (f"the observer was held off: its sampler ran {runs} times in the {(end_ns - start_ns) / 1e9:.2f} s "
                f'window, where it runs every {self.interval:g} s ({expected:.0f}); the streams it counted say '
                'nothing of the stack')

    def steal_percent(self):
        (_, s0, t0), (s1, t1) = self._steal0, self._steal1 or cpu_steal()
        return 100.0 * (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0

    def explain(self, failure, share=EXPLAINS_SHARE):
        return explain(failure, list(self.samples), list(self.steal_samples), share, self.interval)

    def judge(self, failures, share=EXPLAINS_SHARE):
        return judge(failures, list(self.samples), list(self.steal_samples), share, self.interval)

    def evidence(self):
        """The intervals in which a process waited for a CPU more than `threshold` of it, and steal above
        `steal_threshold_percent` over the watch: a description of the flight's load, not tied to a
        failure (`explain` is)."""
        found = [f'{name} waited for a CPU {100 * share:.0f} % of a {self.interval:g} s interval'
                 for name, share in sorted(self.worst.items()) if share > self.threshold]
        steal = self.steal_percent()
        if steal > self.steal_threshold_percent:
            found.append(f'host CPU steal {steal:.1f} %')
        return found

    def describe(self):
        return ', '.join(f'{name} {100 * share:.0f} %' for name, share in sorted(self.worst.items())) or 'none'

    def most_waited(self, span_s, start_ns=None, end_ns=None):
        """{name: the most seconds the process waited for a CPU within any span of `span_s`} (calibration)."""
        by_name = collections.defaultdict(list)
        for s in self.samples:
            by_name[s.name].append((s.start_ns, s.end_ns, s.wait_ns))
        lo = -1 if start_ns is None else start_ns
        hi = 2 ** 63 if end_ns is None else end_ns
        return {name: _most_in_span(sorted(v), lo, hi, int(span_s * 1e9)) / 1e9 for name, v in by_name.items()}
