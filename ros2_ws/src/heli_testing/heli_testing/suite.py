"""`./heli test`: the whole suite in two passes, or pytest as asked.

With no argument the suite runs as CI runs it:
1. every test not marked `wallclock`, spread over the CPUs by pytest-xdist (these tests judge simulated
   time, exact values or text, so a busy neighbour only slows them);
2. the `wallclock` tests (real-time flights, failsafe timeouts, signals, the fifo guard: judged against
   the wall clock), one at a time on a machine left to them.

Before each pass, `fastdds shm clean` (Fast DDS's own tool) removes the shared-memory files of processes
that died without closing them (every SIGKILL a test sends leaves some), so that they do not pile up in
/dev/shm from run to run (`clean_shared_memory`). The exit status is the first failing pass's (0 when both
pass). With arguments pytest runs once, in one process unless they say `-n`, with exactly those arguments
(`./heli test -k lockstep`, `./heli test path/to/test_x.py`).
"""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

NO_TESTS_COLLECTED = 5   # pytest's exit status when a selection is empty
ROOT = Path(__file__).resolve().parents[4]
TESTS = 'ros2_ws/src/*/test/test_*.py'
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
    words = ('wallclock', *sorted(WALLCLOCK_FIXTURES))
    return sorted(str(path.relative_to(root)) for path in Path(root).glob(TESTS)
                  if any(word in path.read_text(encoding='utf-8') for word in words))


def passes(workers, second_pass_files=()):
    """The two pytest argument lists of the whole suite, in order, each with its title; the second pass
    collects `second_pass_files` only (every test when empty)."""
    return [
        # worksteal: a worker that runs out takes queued tests from the other (their lengths vary 1000x).
        (f'not wallclock, {workers} workers', ['-m', 'not wallclock', '-n', str(workers), '--dist', 'worksteal']),
        ('wallclock, one at a time', ['-m', 'wallclock', *second_pass_files]),
    ]


def combined_status(statuses):
    """The suite's exit status from its passes': the first that is neither 0 nor 'no test collected'
    (a pass may select nothing), else 0."""
    return next((status for status in statuses if status not in (0, NO_TESTS_COLLECTED)), 0)


def clean_shared_memory(run=subprocess.run):
    """`fastdds shm clean`: the Fast DDS shared-memory files of dead processes removed (a file whose lock
    no live process holds); its figures in one line, or why it did not run."""
    tool = shutil.which('fastdds')
    if tool is None:
        return 'Fast DDS shared memory: not cleaned (no fastdds tool on PATH)'
    done = run([tool, 'shm', 'clean'], capture_output=True, text=True, timeout=60)
    if done.returncode != 0:
        return f'Fast DDS shared memory: fastdds shm clean exited {done.returncode}: {done.stderr.strip()}'
    figures = [line.strip() for line in done.stdout.splitlines() if line.strip() and line.strip() != 'shm.clean:']
    return 'Fast DDS shared memory of dead processes (fastdds shm clean): ' + ', '.join(figures)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    pytest = [sys.executable, '-m', 'pytest']
    if argv:
        return subprocess.call(pytest + argv)
    statuses, lines = [], []
    for title, arguments in passes(worker_count(), wallclock_files()):
        print(f'\n===== ./heli test: {title} =====', flush=True)
        print(clean_shared_memory(), flush=True)
        start = time.monotonic()
        status = subprocess.call(pytest + arguments)
        statuses.append(status)
        lines.append(f'{title}: exit status {status}, {time.monotonic() - start:.0f} s')
    print('\n===== ./heli test: ' + '; '.join(lines) + ' =====', flush=True)
    return combined_status(statuses)


if __name__ == '__main__':
    sys.exit(main())
