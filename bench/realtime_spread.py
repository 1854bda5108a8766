#!/usr/bin/env python3
"""Spread of the real-time tests' figures over repeated flights, beside the bounds the tests check them against.

    ./heli bench realtime_spread [--runs 10] [--only fault stack netns lossy replay pair] [--lock PATH] [--pause S]
                                 [--factor 3] [--background none|first-pass|alternate] [--json PATH] [--from-json PATH]

Each run is one pytest session of the real-time tests that hold a bound of a non-deterministic figure
(FLIGHTS below: the fault-injection flights, the separate-process stack, the flights across network
namespaces on a clean and on a lossy link, the bag replay at rate 2). The flights are the tests themselves,
so the figure is the one each bound is checked against, measured by the test's own code (heli_testing's
probe, fault stack, starvation judge and retry policy); this file loads itself into each session as a pytest
plugin (`-p realtime_spread`) that keeps every test's captured output and outcome, and marks each decision
of the retry policy (heli_testing.verdicts.apply) in it. The figures are read from the lines the tests print
(FIGURES).

Every figure keeps the verdict of the attempt that measured it: judged (the test passed, or failed on its
own checks), or flown again / not judged with the retry policy's evidence (a starved host, an observer that
lost samples, an unserved restart). The statistics are over the judged attempts; the others are counted
and their largest value shown beside them, never dropped. A test that measured no figure (a crash, a
start-up that did not happen) is counted with its outcome.

Per figure and axis: n, min, max, mean, spread (max - min), the current bound (read from the test file's
constant), bound / max, and a proposed bound: `--factor` (default 3, at most 3, at least 1.5) times the
largest judged value, rounded down to two significant digits, never below 1.5x the largest. With `--lock
PATH` every run holds that flock, released for `--pause` s between runs (so that heavy runs of others
interleave with the runs rather than overlap them). The load average and the host's CPU steal over each
run are printed with it.

`--background first-pass` flies every run while the suite's first pass (every test not marked wallclock)
runs beside it on SCHED_IDLE, over and over for the run's length: the cost of running the suite's two
passes at once. `--background alternate` flies every second run beside it and the others alone, and
summarizes the two kinds apart, in one invocation (docs/testing.md, "Running the two passes at once").
"""

import argparse
import ast
import collections
import contextlib
import fcntl
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from module_constants import module_constant

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / 'ros2_ws' / 'src'
FAULT = 'ros2_ws/src/heli_bringup/test/test_fault_injection.py'
STACK = 'ros2_ws/src/heli_bringup/test/test_stack_realtime.py'
NETNS = 'ros2_ws/src/heli_bringup/test/test_netns_stack.py'
REPLAY = 'ros2_ws/src/heli_bags/test/test_bag_lockstep.py'
VEHICLES = 'ros2_ws/src/heli_bringup/test/test_vehicles.py'
FLIGHTS = {   # name: the tests of one run
    'fault': [f'{FAULT}::test_noise_node_killed_failsafe_then_recovery',
              f'{FAULT}::test_controller_killed_plant_holds_its_command_and_crashes',
              f'{FAULT}::test_controller_deactivated_killed_and_restarted_resumes'],
    'stack': [f'{STACK}::test_realtime_stack_rates_tracking_and_clean_stop'],
    'netns': [f'{NETNS}::test_streams_cross_the_namespaces_and_the_loop_tracks'],
    'lossy': [f'{NETNS}::test_lossy_link_reliable_on_heli_profile_tracks'],
    'replay': [f'{REPLAY}::test_replay_rate_start_selection_and_clock'],
    'pair': [f'{VEHICLES}::test_two_realtime_vehicles_track_side_by_side_and_record'],
}
MARK = '@@realtime_spread'      # the plugin's line before each decision of the retry policy
RECORDS_ENV = 'HELI_REALTIME_SPREAD_RECORDS'
AXES = ('roll', 'pitch', 'yaw')
TRIPLE = r'(?P<v>[-\d.naif]+/[-\d.naif]+/[-\d.naif]+)'
NUMBER = r'[-+\d.eEnaif]+'


class Figure:
    """One bounded figure: `patterns` match the line a test prints (group v: 'a/b/c', or groups roll, pitch,
    yaw, or a dict), `failure_patterns` the text of a decision of the retry policy (a check that raised
    before its figure was printed). `bound` names the test file's constant (a tuple per axis or a number
    for every axis); `axes` the components."""

    def __init__(self, name, what, path, bound, patterns, failure_patterns=(), axes=AXES, scale=1.0, beyond=False,
                 propose=True, compute=None):
        self.name, self.what, self.path, self.bound = name, what, path, bound
        self.compute = compute          # match -> values, where the figure is computed from the printed ones
        self.propose = propose          # a proposed bound makes sense (not for a yes/no figure)
        self.beyond = beyond            # the test asserts the figure beyond its bound (a loop that must not track)
        self.patterns = [re.compile(p) for p in patterns]
        self.failure_patterns = [re.compile(p) for p in failure_patterns]
        self.axes = axes
        self.scale = scale

    def values(self, match):
        return self.compute(match) if self.compute else _values(match, self.axes)

    def current_bound(self):
        """The constant's value in the test file (per axis), or None."""
        value = None if self.bound is None else module_constant(ROOT / self.path, self.bound)
        if value is None:
            return None
        values = tuple(value) if isinstance(value, (tuple, list)) else (value,) * len(self.axes)
        return tuple(v * self.scale for v in values)


def _values(match, axes):
    groups = match.groupdict()
    if 'v' in groups and groups['v'] is not None:
        text = groups['v']
        if text in ('True', 'False', 'no servo command'):
            return (0.0 if text == 'False' else 1.0,)
        if text.startswith('{'):
            parsed = ast.literal_eval(text.replace('inf', '1e999').replace('nan', '1e999'))
            return tuple(float(parsed[a]) for a in axes)
        return tuple(float(x) for x in text.split('/'))
    return tuple(float(groups[a]) for a in axes)


FIGURES = [
    Figure('pre_fault', 'max |eta| over the last second of the warm-up before a fault, deg', FAULT,
           'PRE_FAULT_BOUND_DEG',
           [r'\|eta\| max deg: before ' + TRIPLE + ',', r'\|eta\| max before ' + TRIPLE + ' deg'],
           [r'not tracking before the fault: ' + TRIPLE + ' deg']),
    Figure('recovery', 'max |eta| 4-5 s after the recovery from the noise-node kill, deg', FAULT,
           'RECOVERY_BOUND_DEG', [r's after recovery ' + TRIPLE + '; within']),
    Figure('resume', 'max |eta| 5-6 s after the restarted controller resumed, deg', FAULT, 'RESUME_BOUND_DEG',
           [r's after the resume ' + TRIPLE + ' deg']),
    Figure('crash_after_kill', 'controller killed: crash after the kill (the test checks it against the model), s',
           FAULT, None, [r'controller kill: crash (?P<v>' + NUMBER + r') s after the kill'], axes=('s',),
           propose=False),
    Figure('rt_e1', 'separate-process stack at 500 Hz: max |e1| from 5 s on, deg', STACK, 'RT_E1_BOUND_DEG',
           [r'max \|e1\| from the true state, deg: roll (?P<roll>' + NUMBER + r'), pitch (?P<pitch>' + NUMBER
            + r'), yaw (?P<yaw>' + NUMBER + ')']),
    Figure('pair_e1', 'two real-time vehicles side by side at 250 Hz: max |e1| of each over its window, deg',
           VEHICLES, 'PAIR_E1_BOUND_DEG',
           [r'^veh_[ab]: max \|e1\| roll/pitch/yaw \[(?P<roll>' + NUMBER + r'), (?P<pitch>' + NUMBER + r'), (?P<yaw>'
            + NUMBER + r')\] deg']),
    Figure('netns_track', 'across network namespaces: RMS |e1| over the second half, deg', NETNS, 'TRACK_BOUND_DEG',
           [r'^t\d+a\d: .*RMS \|e1\| second half (?P<v>\{[^}]*\})']),
    Figure('netns_lossy_reliable', 'across namespaces, 2 % of the datagrams dropped, reliable on heli\'s Fast DDS '
           'profile: RMS |e1| over the second half, deg', NETNS, 'LOSSY_TRACK_BOUND_DEG',
           [r'^t\d+p\d: reliable.*RMS \|e1\| second half (?P<v>\{[^}]*\})']),
    Figure('replay_span_error', 'bag replay at rate 2: |span of the publications - recorded span / 2|, ms', REPLAY,
           'REPLAY_SPAN_ERROR_BOUND_S', [r'(?P<e>[\d.]+) s expected, published over (?P<p>[\d.]+) s'], axes=('ms',),
           scale=1e3, compute=lambda m: (1e3 * abs(float(m['p']) - float(m['e'])),)),
    Figure('replay_lateness', 'bag replay at rate 2: the player at most this late (the span check allows it), ms',
           REPLAY, None, [r'player at most (?P<v>' + NUMBER + ') ms late'], axes=('ms',), propose=False),
]
RETRY_LINE = re.compile(r'^attempt (\d+) failed and was starved')     # test_netns_stack's own retry print


# ----- the plugin (loaded into each pytest session with -p realtime_spread) -----

def pytest_configure(config):
    if not os.environ.get(RECORDS_ENV):
        return
    from heli_testing import verdicts
    original = verdicts.apply

    def apply(decision, cause=None, tails='', registry=None):
        print(f'{MARK} {decision.outcome}|{decision.kind}|{" ".join(decision.text.split())}', flush=True)
        return original(decision, cause, tails, registry)
    verdicts.apply = apply


def pytest_runtest_logreport(report):
    path = os.environ.get(RECORDS_ENV)
    if not path or not (report.when == 'call' or report.outcome != 'passed'):
        return
    with open(path, 'a', encoding='utf-8') as fh:
        fh.write(json.dumps({'test': report.nodeid, 'outcome': report.outcome, 'when': report.when,
                             'duration': report.duration, 'stdout': report.capstdout,
                             'longrepr': report.longreprtext[-4000:] if report.outcome != 'passed' else ''}) + '\n')


# ----- reading a test's output -----

def attempts_of(record):
    """[(attempt's verdict, its lines)] of one test's record: one entry per attempt, in order. An attempt
    ended by a decision of the retry policy has that decision's outcome and kind ('retry starved', 'not
    judged starved', 'fail starved'); the last attempt without one has the test's outcome."""
    out, lines = [], []
    for line in record['stdout'].splitlines():
        if line.startswith(MARK):
            outcome, kind, text = line[len(MARK) + 1:].split('|', 2)
            out.append((f'{outcome} {kind}', lines, text))
            lines = []
            continue
        retry = RETRY_LINE.match(line)
        if retry:
            out.append(('retry starved', lines, line))
            lines = []
            continue
        lines.append(line)
    if lines or not out or out[-1][0].startswith('retry'):
        final = record['outcome']
        if final == 'skipped' and 'not judged' in record['longrepr']:
            final = 'not judged'
        out.append((final, lines, record['longrepr']))
    return out


def label(verdict):
    """The verdict as printed: the retry policy's 'fail starved' is a failure its judge found no starvation for."""
    return 'failed, no starvation explains it' if verdict == 'fail starved' else verdict


def judged(verdict):
    """The attempt was judged by the test's own checks: it passed, or failed without the evidence of a retry
    kind (the retry policy's 'fail' after a starvation claim it could not back is judged too)."""
    return verdict in ('passed', 'failed') or verdict.startswith('fail ')


def figures_of(record):
    """[(figure name, values, verdict, run)] found in one test's record."""
    found = []
    for verdict, lines, decision in attempts_of(record):
        for figure in FIGURES:
            if figure.path not in record['test']:
                continue
            for line in lines:
                for pattern in figure.patterns:
                    match = pattern.search(line)
                    if match:
                        found.append((figure.name, figure.values(match), verdict))
            for pattern in figure.failure_patterns:
                match = pattern.search(decision or '')
                if match:
                    found.append((figure.name, figure.values(match), verdict))
    return found


# ----- the runs -----

def steal_mark():
    with open('/proc/stat') as fh:
        cpu = fh.readline().split()[1:]
    values = [int(v) for v in cpu]
    return values[7], sum(values)


def _idle_scheduling():
    """preexec_fn of the background pass: SCHED_IDLE for it and everything it starts (a task of any other
    class that wakes takes its CPU at once), at nice 19 for a child that goes back to normal scheduling."""
    os.nice(19)
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


class BackgroundPass:
    """The suite's first pass (heli_testing.suite: the not-wallclock tests on pytest-xdist) run over and over
    on SCHED_IDLE, in a session of its own, while it is entered: would the real-time tests bear the suite's
    two passes run at once?"""

    def __init__(self, out, index):
        from heli_testing import suite
        self.log_path = out / f'run{index}-background.log'
        _, arguments = suite.passes(suite.worker_count())[0]
        self.argv = [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', *arguments]
        self.stop, self.process = threading.Event(), None

    def _loop(self):
        with open(self.log_path, 'wb') as log:
            while not self.stop.is_set():
                self.process = subprocess.Popen(self.argv, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL, preexec_fn=_idle_scheduling,
                                                start_new_session=True)
                self.process.wait()

    def __enter__(self):
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        while self.process is None and self.thread.is_alive():
            time.sleep(0.01)
        # SIGINT to the whole session (pytest stops its tests and their processes), SIGKILL to what is left.
        for sig, wait_s in ((signal.SIGINT, 10.0), (signal.SIGKILL, None)):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(wait_s)
        self.thread.join()


def run_once(tests, index, lock, out, background=False):
    """One pytest session of `tests`: its records (one per test), with the run's load and steal. With
    `background`, the suite's first pass runs beside it (BackgroundPass)."""
    records_file = out / f'run{index}.jsonl'
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / 'bench'), os.environ.get('PYTHONPATH', '')]))
    env[RECORDS_ENV] = str(records_file)
    command = [sys.executable, '-m', 'pytest', '-q', '-p', 'realtime_spread', '-p', 'no:cacheprovider', *tests]
    lock_fh = open(lock, 'a') if lock else None
    waited = time.monotonic()
    if lock_fh:
        fcntl.flock(lock_fh, fcntl.LOCK_EX)
    waited = time.monotonic() - waited
    try:
        with BackgroundPass(out, index) if background else contextlib.nullcontext():
            load_before, steal0, started = os.getloadavg()[0], steal_mark(), time.monotonic()
            done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
            took, steal1, load_after = time.monotonic() - started, steal_mark(), os.getloadavg()[0]
    finally:
        if lock_fh:
            fcntl.flock(lock_fh, fcntl.LOCK_UN)
            lock_fh.close()
    (out / f'run{index}.log').write_text(done.stdout + done.stderr)
    records = [json.loads(line) for line in records_file.read_text().splitlines()] if records_file.exists() else []
    steal = 100.0 * (steal1[0] - steal0[0]) / max(steal1[1] - steal0[1], 1)
    return {'run': index, 'background': background, 'exit': done.returncode, 'seconds': took, 'lock_wait_s': waited,
            'load': [load_before, load_after], 'steal_percent': steal, 'records': records}


# ----- the summary -----

def proposed_bound(largest, factor):
    """factor x `largest` rounded down to two significant digits, within [1.5, 3] x largest."""
    if not largest > 0 or math.isinf(largest):
        return None
    factor = min(max(factor, 1.5), 3.0)
    raw = factor * largest
    step = 10 ** (math.floor(math.log10(raw)) - 1)
    value = math.floor(raw / step) * step
    return float(f'{max(value, 1.5 * largest):.3g}')


def fmt(x):
    if x is None:
        return '-'
    if isinstance(x, float) and (math.isinf(x) or math.isnan(x)):
        return str(x)
    return f'{x:.4g}'


def summarize(runs, factor):
    per = collections.defaultdict(list)      # figure -> [(values, verdict, run)]
    outcomes = collections.defaultdict(collections.Counter)
    for run in runs:
        for record in run['records']:
            outcomes[record['test'].rsplit('::', 1)[-1]][record['outcome']] += 1
            for name, values, verdict in figures_of(record):
                per[name].append((values, verdict, run['run']))
    lines = []
    loads = [x for run in runs for x in run['load']]
    steals = [run['steal_percent'] for run in runs]
    if runs:
        lines.append(f'{len(runs)} runs; load average {min(loads):.1f}-{max(loads):.1f} (1 min, at the start and end '
                     f'of each run); host CPU steal {min(steals):.1f}-{max(steals):.1f} % per run; '
                     f'{sum(r["seconds"] for r in runs) / len(runs):.0f} s a run')
    for test, counts in sorted(outcomes.items()):
        lines.append(f'  {test}: ' + ', '.join(f'{n} {o}' for o, n in sorted(counts.items())))
    lines.append('')
    lines.append(f'{"figure":26} {"axis":5} {"n":>3} {"min":>8} {"max":>8} {"mean":>8} {"spread":>8} {"bound":>8} '
                 f'{"bound/max":>9} {"proposed":>8}  not judged by the test (verdict: n, max)')
    for figure in FIGURES:
        entries = per.get(figure.name, [])
        if not entries:
            lines.append(f'{figure.name:26} (no figure measured)')
            continue
        bound = figure.current_bound()
        other = collections.defaultdict(list)
        for values, verdict, _ in entries:
            if not judged(verdict):
                other[verdict].append(values)
        for i, axis in enumerate(figure.axes):
            xs = [values[i] for values, verdict, _ in entries if judged(verdict)]
            extra = '; '.join(f'{label(v)}: {len(vs)}, {fmt(max(x[i] for x in vs))}'
                              for v, vs in sorted(other.items()))
            if not xs:
                lines.append(f'{figure.name:26} {axis:5} {0:>3}  (only not-judged attempts)  {extra}')
                continue
            hi = max(xs)
            b = bound[i] if bound else None
            if figure.beyond:   # the smallest is what matters: it must stay beyond the bound
                lines.append(f'{figure.name:26} {axis:5} {len(xs):>3} {fmt(min(xs)):>8} {fmt(hi):>8} {"-":>8} {"-":>8} '
                             f'{fmt(b):>8}  smallest / bound {fmt(min(xs) / b) if b else "-"}  {extra}')
                continue
            lines.append(f'{figure.name:26} {axis:5} {len(xs):>3} {fmt(min(xs)):>8} {fmt(hi):>8} '
                         f'{fmt(sum(xs) / len(xs)):>8} {fmt(hi - min(xs)):>8} {fmt(b):>8} '
                         f'{fmt(b / hi) if b and hi > 0 and not math.isinf(hi) else "-":>9} '
                         f'{fmt(proposed_bound(hi, factor) if figure.propose else None):>8}  {extra}')
        failing = [(run, verdict, values) for values, verdict, run in entries if judged(verdict) and bound
                   and any((v <= b) if figure.beyond else (v > b) for v, b in zip(values, bound))]
        for run, verdict, values in failing:
            where = 'within' if figure.beyond else 'beyond'
            lines.append(f'  run {run}: {"/".join(fmt(v) for v in values)} {where} the bound ({label(verdict)})')
    lines.append('')
    lines.append('figures per run (verdict):')
    for figure in FIGURES:
        entries = per.get(figure.name, [])
        if entries:
            lines.append(f'  {figure.name}: ' + '; '.join(f'{run}: {"/".join(fmt(v) for v in values)}'
                                                        + ('' if verdict == 'passed' else f' ({label(verdict)})')
                                                        for values, verdict, run in entries))
    return '\n'.join(lines)


def summarize_by_background(runs, factor):
    """One summary of the runs flown alone and one of those flown beside the suite's first pass, each where
    there are any."""
    kinds = [(title, [run for run in runs if bool(run.get('background')) == beside])
             for title, beside in (('alone', False), ("beside the suite's first pass (SCHED_IDLE)", True))]
    kinds = [(title, chosen) for title, chosen in kinds if chosen]
    if len(kinds) == 1:
        return summarize(kinds[0][1], factor)
    return '\n\n'.join(f'===== runs {title} =====\n' + summarize(chosen, factor) for title, chosen in kinds)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--runs', type=int, default=10)
    parser.add_argument('--only', nargs='+', choices=sorted(FLIGHTS), help='only these flights (default: all)')
    parser.add_argument('--lock', help='a file to flock for each run')
    parser.add_argument('--pause', type=float, default=20.0,
                        help='s between runs, the lock released (so that others waiting for it get it)')
    parser.add_argument('--factor', type=float, default=3.0, help='proposed bound = factor x largest (1.5-3)')
    parser.add_argument('--json', help='write every run (records, load, steal) to this file')
    parser.add_argument('--background', choices=('none', 'first-pass', 'alternate'), default='none',
                        help="first-pass: the suite's first pass runs beside every run, on SCHED_IDLE; alternate: "
                             'beside every second run (the first alone), each kind summarized apart')
    parser.add_argument('--from-json', help='summarize the runs of a file --json wrote; fly nothing')
    args = parser.parse_args()
    if args.from_json:
        print(summarize_by_background(json.loads(Path(args.from_json).read_text()), args.factor))
        return
    names = args.only or sorted(FLIGHTS)
    tests = [t for name in names for t in FLIGHTS[name]]
    out = Path(tempfile.mkdtemp(prefix='realtime-spread-'))
    print(f'realtime_spread: {args.runs} runs of {len(tests)} tests ({", ".join(names)}), {os.cpu_count()} CPUs, '
          f'load average {os.getloadavg()[0]:.1f}; logs in {out}', flush=True)
    runs = []
    for index in range(1, args.runs + 1):
        background = args.background == 'first-pass' or (args.background == 'alternate' and index % 2 == 0)
        run = run_once(tests, index, args.lock, out, background)
        runs.append(run)
        outcomes = collections.Counter(r['outcome'] for r in run['records'])
        print(f'run {index}{" beside the first pass" if background else ""}: {run["seconds"]:.0f} s '
              f'(after {run["lock_wait_s"]:.0f} s for the lock), '
              f'exit {run["exit"]}, '
              f'load average {run["load"][0]:.1f} -> {run["load"][1]:.1f}, steal {run["steal_percent"]:.1f} %; '
              + ', '.join(f'{n} {o}' for o, n in sorted(outcomes.items())), flush=True)
        if args.json:
            Path(args.json).write_text(json.dumps(runs))
        if index < args.runs:
            time.sleep(args.pause)
    print()
    print(summarize_by_background(runs, args.factor))


if __name__ == '__main__':
    main()
