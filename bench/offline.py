"""Offline simulation speed: the paper's 100 s scenario (RK4 at 1 kHz, control at 500 Hz, no ROS).

    ./heli bench offline [--repeat N] [--control-rate R] [--engine numba|python|both] [--baseline REV]

Prints the wall time of each run and the real-time factor of the pure-Python reference loop
(`run_offline`, goal <= 10 s wall, >= 10x real time) and of the compiled core that `./heli offline` uses
by default (`run_fast`, after its warm-up, which is printed apart), and with both engines the speed-up,
a ratio of two measurements taken one after the other in this invocation (the host's load moves both).

--baseline REV times the compiled core of git revision REV (its sources exported to a temporary folder)
and of the working tree in alternating child processes, three rounds each, and prints the ratio of the
medians of their best runs (each child: this script with --child-best, the revision's packages first on
PYTHONPATH).
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _measure(label, run, scenario, repeat):
    walls = []
    for i in range(repeat):
        started = time.perf_counter()
        traj = run(scenario)
        walls.append(time.perf_counter() - started)
        print(f'{label} run {i + 1}: {walls[-1]:.3f} s wall for {len(traj.t) / scenario.control_rate:.0f} s '
              f'simulated ({scenario.duration / walls[-1]:.1f}x real time)')
    return min(walls)


BATCH_RUNS = 100


def child_best(repeat, control_rate):
    """Run in a child process (`--child-best REPEAT RATE`): the best wall time, s, of `repeat` runs of the
    compiled core of the code on PYTHONPATH (after its warm-up) on the paper scenario at `control_rate`."""
    from baseline import offline_modules
    scenario_module, fast = offline_modules()
    fast.warm_up()
    scenario = scenario_module.load_scenario('paper', {'control_rate': control_rate})
    walls = []
    for _ in range(repeat):
        started = time.perf_counter()
        fast.run_fast(scenario)
        walls.append(time.perf_counter() - started)
    # A study's batch: BATCH_RUNS runs of 20 s, each with its own noise and disturbance seeds, metrics only.
    batch = [scenario_module.load_scenario('paper', {'control_rate': control_rate, 'duration': 20.0,
                                                     'noise.seed': i, 'disturbance.seed': i})
             for i in range(BATCH_RUNS)]
    started = time.perf_counter()
    for run in batch:
        fast.run_metrics(run)
    return min(walls), time.perf_counter() - started


def _child_best(pythonpath, repeat, control_rate):
    from baseline import with_path
    argv = [sys.executable, str(Path(__file__).resolve()), '--child-best', str(repeat), repr(control_rate)]
    out = subprocess.run(argv, env=with_path(pythonpath), check=True, capture_output=True, text=True).stdout
    single, batch = out.strip().splitlines()[-1].split()
    return float(single), float(batch)


def compare_with(revision, repeat, control_rate):
    from baseline import SRC, export_sources, package_path
    with tempfile.TemporaryDirectory() as tmp:
        there = package_path(export_sources(revision, tmp))
        here = package_path(SRC)
        rounds = {'working tree': [], revision: []}
        for _ in range(3):
            rounds['working tree'].append(_child_best(here, repeat, control_rate))
            rounds[revision].append(_child_best(there, repeat, control_rate))
    for name, values in rounds.items():
        print(f'compiled core, {name}: one 100 s run, best of {repeat} per round: '
              + ', '.join(f'{v[0] * 1e3:.1f}' for v in values) + ' ms; a batch of '
              f'{BATCH_RUNS} runs of 20 s (metrics only): ' + ', '.join(f'{v[1]:.2f}' for v in values) + ' s')
    for i, what in enumerate(('one run', 'the batch')):
        ratio = (statistics.median(v[i] for v in rounds['working tree'])
                 / statistics.median(v[i] for v in rounds[revision]))
        print(f'ratio working tree / {revision} (medians), {what}: {ratio:.3f}')


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--control-rate', type=float, default=500.0)
    parser.add_argument('--engine', choices=('numba', 'python', 'both'), default='both')
    parser.add_argument('--baseline', help='git revision whose compiled core to time beside the working tree')
    parser.add_argument('--child-best', nargs=2, metavar=('REPEAT', 'RATE'), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_best:
        print(*child_best(int(args.child_best[0]), float(args.child_best[1])))
        return
    if args.baseline:
        compare_with(args.baseline, args.repeat, args.control_rate)
        return
    from heli_offline.scenario import load_scenario
    from heli_offline.simulation import run_offline
    scenario = load_scenario('paper', {'control_rate': args.control_rate})
    best = {}
    if args.engine in ('python', 'both'):
        best['python'] = _measure('python', run_offline, scenario, args.repeat)
        print(f'pure-Python loop, 100 s scenario at {args.control_rate:g} Hz control: best {best["python"]:.2f} s '
              f'wall, {scenario.duration / best["python"]:.1f}x real time (goal: <= 10 s, >= 10x) -> '
              f'{"met" if best["python"] <= 10.0 else "NOT met"}')
    if args.engine in ('numba', 'both'):
        from heli_offline.fast_simulation import run_fast, warm_up
        print(f'compiled core warm-up (compile or cache load): {warm_up():.2f} s')
        best['numba'] = _measure('numba', run_fast, scenario, args.repeat)
        print(f'compiled core, same scenario: best {best["numba"] * 1e3:.1f} ms wall, '
              f'{scenario.duration / best["numba"]:.0f}x real time')
    if len(best) == 2:
        print(f'speed-up of the compiled core over the pure-Python loop: {best["python"] / best["numba"]:.0f}x')


if __name__ == '__main__':
    main()
