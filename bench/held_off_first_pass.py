#!/usr/bin/env python3
"""Which tests of the suite's first pass depend on the wall clock: the pass run at nice 19, as `./heli test`
runs it, while busy processes at nice 0 hold it off in bursts.

    ./heli bench held_off_first_pass [--on 2.0] [--off 2.0] [--hogs 2] [-- PYTEST_ARGS]

`./heli test` runs the first pass (every test not marked `wallclock`) in the background at nice 19 beside
the wallclock tests, whose start-ups at nice 0 take every CPU for a second or two at a time. A first-pass
test that needs a CPU within some wall time (a real-time run that must deliver so many messages, a player
that must keep its rate, a timeout of a few seconds) then fails though its code is right: it belongs to the
wallclock tests. This check makes such holds longer and more frequent than the suite does: `--hogs`
processes at nice 0 spin for `--on` s, then sleep `--off` s, over and over, while the pass runs at nice 19
on every CPU. It prints the failing tests and the pass's time; a test that fails here and passes alone is
judged against the wall clock and takes the `wallclock` mark. It never fails itself.
"""

import argparse
import multiprocessing
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _burst(on_s, off_s, stop):
    while not stop.is_set():
        until = time.monotonic() + on_s
        while time.monotonic() < until:
            pass
        stop.wait(off_s)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--on', type=float, default=2.0, help='s each burst of the hogs spins (default 2)')
    parser.add_argument('--off', type=float, default=2.0, help='s between bursts (default 2)')
    parser.add_argument('--hogs', type=int, default=os.cpu_count() or 1, help='spinning processes (default: 1 a CPU)')
    parser.add_argument('pytest_args', nargs='*', help="pytest's arguments (default: the suite's first pass)")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT / 'ros2_ws' / 'src' / 'heli_testing'))
    from heli_testing import suite
    arguments = args.pytest_args or suite.passes(suite.worker_count())[0][1]
    stop = multiprocessing.Event()
    hogs = [multiprocessing.Process(target=_burst, args=(args.on, args.off, stop), daemon=True)
            for _ in range(args.hogs)]
    print(f'held_off_first_pass: {args.hogs} hog(s) at nice 0, {args.on:g} s on / {args.off:g} s off; the pass at '
          f'nice {suite.BACKGROUND_NICE}: pytest {" ".join(arguments)}', flush=True)
    for hog in hogs:
        hog.start()
    started = time.monotonic()
    try:
        done = subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', *arguments], cwd=ROOT,
                              preexec_fn=suite.lowest_priority, capture_output=True, text=True)
    finally:
        stop.set()
        for hog in hogs:
            hog.join()
    took = time.monotonic() - started
    failed = sorted(set(re.findall(r'^(?:FAILED|ERROR) (\S+)', done.stdout, re.MULTILINE)))
    summary = [line for line in done.stdout.splitlines() if re.match(r'=+ .*(passed|failed|error)', line)]
    print(f'{took:.0f} s; exit status {done.returncode}; {summary[-1].strip("= ") if summary else "no summary"}')
    print(f'{len(failed)} failing test(s) held off' + (':' if failed else ''))
    for name in failed:
        print(f'  {name}')
    log = ROOT / 'out' / 'held_off_first_pass.log'
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text(done.stdout + done.stderr)
    print(f'the whole output: {log}')


if __name__ == '__main__':
    main()
