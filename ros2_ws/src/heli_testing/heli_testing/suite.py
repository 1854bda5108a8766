"""`./heli test`: the whole suite in three pytest sessions, two of them side by side, or pytest as asked.

With no argument the suite runs as CI runs it:
1. in the background, every test not marked `wallclock`, spread over the CPUs by pytest-xdist, on
   SCHED_IDLE: a task of any other class that wakes takes its CPU at once. These tests judge simulated
   time, exact values or text, so they only get slower when the others want a CPU;
2. meanwhile, in the foreground, the `wallclock` tests not marked `alone` (real-time flights, failsafe
   timeouts, signals, the fifo guard: judged against the wall clock), one at a time on normal scheduling,
   their nodes on SCHED_FIFO where the OS permits (conftest.py);
3. once both have ended, the `alone` tests, one at a time on a machine left to them: the real-time
   flights that measured worse beside the background (docs/testing.md).

The foreground sessions print as they go; the background's output goes to FIRST_PASS_LOG and is printed
whole when it ends, so the outputs never mix. The exit status is the first failing session's (0 when all
pass). With arguments pytest runs once, in one process unless they say `-n`, with exactly those arguments
(`./heli test -k lockstep`, `./heli test path/to/test_x.py`).
"""

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from heli_testing import verdicts

NO_TESTS_COLLECTED = 5   # pytest's exit status when a selection is empty
ROOT = Path(__file__).resolve().parents[4]
TESTS = 'ros2_ws/src/*/test/test_*.py'
FIRST_PASS_LOG = ROOT / 'out' / 'test-not-wallclock.log'
# The first pass's niceness: the largest Linux allows, so that a wallclock test's processes (nice 0 or
# SCHED_FIFO) take a CPU from it the moment they wake.
BACKGROUND_NICE = 19
# An interrupted suite gives the background pass this long to stop its tests before it kills what is left.
STOP_GRACE_S = 10.0
# A test that asks for one of these fixtures is judged against the wall clock: it carries the `wallclock`
# mark without saying so (conftest.py marks it at collection).
WALLCLOCK_FIXTURES = frozenset({'realtime_flight', 'make_stack'})


def worker_count(cpus=None):
    """pytest-xdist workers for the first pass: one per CPU, at least one."""
    return max(1, cpus if cpus is not None else (os.cpu_count() or 1))


def wallclock_files(root=ROOT):
    """The test files that may hold a `wallclock` test, relative to `root`: those whose text names the mark
    or one of WALLCLOCK_FIXTURES (a test can only get the mark through one of them). The second pass
    collects these files only, instead of every test of the suite."""
    words = ('wallclock', 'mark.alone', *sorted(WALLCLOCK_FIXTURES))   # an `alone` test is a wallclock one
    return sorted(str(path.relative_to(root)) for path in Path(root).glob(TESTS)
                  if any(word in path.read_text(encoding='utf-8') for word in words))


def passes(workers, wallclock_only=()):
    """The three pytest argument lists of the whole suite, each with its title: the background pass, the
    foreground one beside it, the one after both. The last two collect `wallclock_only` only (every test
    when empty)."""
    return [
        # worksteal: a worker that runs out takes queued tests from the other (their lengths vary 1000x).
        (f'not wallclock, {workers} workers, SCHED_IDLE', ['-m', 'not wallclock', '-n', str(workers), '--dist',
                                                          'worksteal']),
        ('wallclock, one at a time', ['-m', 'wallclock and not alone', *wallclock_only]),
        ('alone, one at a time, after the others', ['-m', 'alone', *wallclock_only]),
    ]


def combined_status(statuses):
    """The suite's exit status from its passes': the first that is neither 0 nor 'no test collected'
    (a pass may select nothing), else 0."""
    return next((status for status in statuses if status not in (0, NO_TESTS_COLLECTED)), 0)


def lowest_priority():
    """preexec_fn of the first pass: the child and everything it starts on SCHED_IDLE (a task of any other
    class that wakes takes its CPU at once), at nice BACKGROUND_NICE for a child that goes back to
    SCHED_OTHER."""
    os.nice(BACKGROUND_NICE)
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


def stop_session(process, grace_s=STOP_GRACE_S):
    """SIGINT to `process`'s session (pytest then stops its tests and their processes), SIGKILL to what is
    left of it after `grace_s`."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGINT)
    try:
        process.wait(grace_s)
    except subprocess.TimeoutExpired:
        pass
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def run_all(first, second, last, log_path=None, popen=None, out=None, env=None):
    """Run three pytest argument lists (each with its title): the first in the background at the lowest
    priority, its output into `log_path` (FIRST_PASS_LOG) and then printed whole to `out` (stdout), while
    the second runs in the foreground; the last once both have ended, these two with the environment `env`
    (None: this process's). `popen` starts each (subprocess.Popen). Returns their exit statuses; a line at
    the end gives each one's wall time."""
    log_path, popen, out = log_path or FIRST_PASS_LOG, popen or subprocess.Popen, out or sys.stdout
    (first_title, first_argv), (second_title, second_argv) = first, second
    log_path.parent.mkdir(parents=True, exist_ok=True)
    print(f'\n===== ./heli test: {second_title}, while {first_title} runs in the background '
          f'(its output: {log_path}) =====', file=out, flush=True)
    start = time.monotonic()
    first_end = []   # the background pass's exit status and end time, set by its waiter thread
    with open(log_path, 'wb') as log:
        # A session of its own, so that an interrupted suite can stop the pass with every process it started.
        background = popen(first_argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                           preexec_fn=lowest_priority, start_new_session=True)
        waiter = threading.Thread(target=lambda: first_end.extend((background.wait(), time.monotonic())),
                                  daemon=True)
        waiter.start()
        try:
            second_status = popen(second_argv, env=env).wait()
            second_s = time.monotonic() - start
            waiter.join()
        finally:
            if background.poll() is None:   # interrupted: the background pass does not outlive the suite
                stop_session(background)
    first_status, first_s = first_end[0], first_end[1] - start
    print(f'\n===== ./heli test: {first_title} =====', file=out, flush=True)
    out.write(log_path.read_bytes().decode('utf-8', 'replace'))
    last_title, last_argv = last
    print(f'\n===== ./heli test: {last_title} =====', file=out, flush=True)
    last_start = time.monotonic()
    last_status = popen(last_argv, env=env).wait()
    last_s, all_s = time.monotonic() - last_start, time.monotonic() - start
    print(f'\n===== ./heli test: {first_title}: exit status {first_status}, {first_s:.0f} s; '
          f'{second_title}: exit status {second_status}, {second_s:.0f} s; '
          f'{last_title}: exit status {last_status}, {last_s:.0f} s; in all {all_s:.0f} s =====', file=out, flush=True)
    return first_status, second_status, last_status


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    pytest = [sys.executable, '-m', 'pytest']
    if argv:
        return subprocess.call(pytest + argv)
    first, second, last = ((title, pytest + arguments) for title, arguments in passes(worker_count(),
                                                                                       wallclock_files()))
    # The real-time tests not judged in the foreground count with those of the last session (verdicts).
    with tempfile.TemporaryDirectory(prefix='heli-test-') as scratch:
        env = dict(os.environ, **{verdicts.NOT_JUDGED_FILE_ENV: os.path.join(scratch, 'not_judged.txt')})
        return combined_status(run_all(first, second, last, env=env))


if __name__ == '__main__':
    sys.exit(main())
