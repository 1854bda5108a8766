"""Stops of the separate-process stack: how many nodes are still running some time after SIGINT, and where.

Starts the four node processes (heli_bringup.launcher, the paper's scenario, lockstep or real time, a key
per run), lets them fly a few seconds, sends each SIGINT, and looks again `--after` seconds later: a node
still running then gets its native stacks written by gdb (when installed) into the output folder before
the group is stopped as heli_launch stops it. Prints each run's exit statuses and the count of late stops.
A clean-up that hangs for good (heli_runtime.node_main, "Where a loop stops" in docs/realtime.md) is rare:
run many stops, beside other load if need be (`--hog` spins one more process on a CPU meanwhile).

    ./heli bench stop_hangs [--runs 30] [--timing lockstep|realtime] [--after 2.4] [--hog] [--out DIR]
"""

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli bench stop_hangs', description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=30)
    parser.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--after', type=float, default=2.4, help='s after SIGINT at which a node still running '
                        'is a late stop (default 2.4: before the nodes\' own 3 s stop timer)')
    parser.add_argument('--hog', action='store_true', help='spin one more process meanwhile')
    parser.add_argument('--out', default='stop_hangs', help='folder of the late stops\' stacks')
    args = parser.parse_args(argv)
    from heli_bringup.launcher import launch, with_command_key, write_parameter_file
    from heli_bringup.stack_parameters import stack_parameters
    from heli_offline.scenario import load_scenario

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    gdb = shutil.which('gdb')
    hog = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if args.hog else None
    late, statuses = 0, {}
    try:
        for run in range(args.runs):
            folder = Path(tempfile.mkdtemp(prefix='heli_stop_hangs_'))
            duration = 0.0 if args.timing == 'realtime' else None
            params = with_command_key(stack_parameters(load_scenario('paper'), args.timing, duration), folder)
            group = launch(write_parameter_file(params, folder), log_dir=folder)
            time.sleep(4.0 + (run % 5) * 0.37)       # stops at different points of the loop
            for _, proc, _ in group.children:
                proc.send_signal(signal.SIGINT)
            time.sleep(args.after)
            for name, proc, _ in group.children:
                if proc.poll() is None:
                    late += 1
                    where = out / f'run{run}_{name}.txt'
                    if gdb:
                        stacks = subprocess.run([gdb, '-p', str(proc.pid), '-batch', '-ex', 'thread apply all bt'],
                                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                                timeout=120).stdout
                        where.write_text(stacks)
                    print(f'run {run}: {name} still running {args.after:g} s after SIGINT'
                          + (f'; native stacks in {where}' if gdb else ' (no gdb: no stacks)'), flush=True)
            codes = group.stop(grace=5.0)
            for name, code in codes.items():
                statuses.setdefault(code, []).append(name)
            print(f'run {run}: exit statuses {codes}', flush=True)
            shutil.rmtree(folder, ignore_errors=True)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    print(f'{late} late stop(s) in {args.runs} runs of 4 nodes ({args.timing}'
          + (', beside a spinning process' if args.hog else '') + '); exit statuses: '
          + ', '.join(f'{code}: {len(names)}' for code, names in sorted(statuses.items())))
    return 0


if __name__ == '__main__':
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sys.exit(main())
