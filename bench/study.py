"""Speed of the compiled simulation core for studies (printed, not asserted).

    ./heli bench study [--runs 1000] [--workers 1,2] [--repeat 5] [--python-runs 1] [--json FILE]

1. JIT warm-up in a fresh process: the first compile (an empty cache folder) and the load from that cache
   by a second fresh process (both with NUMBA_CACHE_DIR on a temporary folder, so the project's own cache
   is neither used nor disturbed).
2. One 100 s paper run after warm-up, `run_fast` (the trajectory) and `run_metrics` (the metrics only):
   best wall time of --repeat runs, as a multiple of real time. Goal: >= 1000x.
3. The pure-Python reference loop (`run_offline`) on the same scenario in the same invocation, and the
   speed-up of the compiled core over it.
4. A batch of --runs runs of 100 s (noise seed and disturbance seed = the run's index, set per run in its
   scenario: nothing global) through `run_metrics` on a dask.distributed LocalCluster of 1 and of 2 worker
   processes (one thread each): run-seconds per wall second, the workers' warm-up excluded and printed
   apart. Goal: >= 2000 run-s/s with 2 workers. The metrics must be identical, run for run, on 1 and 2
   workers and equal to those of the same runs in this process.
5. Peak RSS: this process plus its worker processes, sampled every 0.1 s while the batch runs, and this
   process's own peak. Goal: <= 2 GB.

The machine is shared: every figure is the wall clock of this invocation and varies with the host's
load; the speed-up (3.) is a ratio of two runs measured one after the other here.
"""

import argparse
import dataclasses
import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time

SINGLE_GOAL = 1000.0       # x real time, one 100 s run
BATCH_GOAL = 2000.0        # run-seconds per wall second with 2 workers
RSS_GOAL = 2.0e9           # bytes


def _setup_paths():
    """The workspace's sources ahead of the installed packages (a run without scripts/env.sh finds them)."""
    from baseline import SRC, package_path
    for path in reversed(package_path(SRC).split(os.pathsep)):
        if path not in sys.path:
            sys.path.insert(0, path)


_setup_paths()

import psutil  # noqa: E402

from heli_offline.fast_simulation import run_fast, run_metrics, warm_up  # noqa: E402
from heli_offline.scenario import load_scenario  # noqa: E402
from heli_offline.simulation import run_offline  # noqa: E402
from heli_sim.disturbance import Disturbance  # noqa: E402
from heli_sim.noise import SensorNoise  # noqa: E402

_BASE = {}
BATCH_TASK_RUNS = 10   # runs per engine task


def run_of_batch(index, duration=100.0):
    """Run `index` of the batch: the paper scenario with noise and disturbance seeds = index; its metrics.

    The scenario file is read once per process; each run gets its own noise and disturbance objects
    (what `load_scenario('paper', {'noise.seed': index, 'disturbance.seed': index})` builds)."""
    base = _BASE.get(duration)
    if base is None:
        base = _BASE[duration] = load_scenario('paper', {'duration': duration})
    sigma = base.noise.sigma
    scenario = dataclasses.replace(base, noise=SensorNoise(sigma[:3], sigma[3:], seed=index),
                                   disturbance=Disturbance.from_seed(index, frequency=base.disturbance.frequency))
    return run_metrics(scenario)


def runs_of_batch(indices, duration=100.0):
    """The metrics of several runs of the batch (one engine task)."""
    return [run_of_batch(i, duration) for i in indices]


def fresh_process_warm_up():
    """(first compile, cached load) seconds, each measured by warm_up() in a new Python process: this script
    with --child-warm-up."""
    argv = [sys.executable, os.path.realpath(__file__), '--child-warm-up']
    with tempfile.TemporaryDirectory(prefix='heli-bench-numba-') as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=os.pathsep.join(sys.path))
        seconds = []
        for _ in range(2):
            done = subprocess.run(argv, capture_output=True, text=True, env=env, check=True, timeout=600)
            seconds.append(float(done.stdout.strip().splitlines()[-1]))
    return seconds[0], seconds[1]


def best_wall(fn, scenario, repeat):
    walls = []
    for _ in range(repeat):
        started = time.perf_counter()
        fn(scenario)
        walls.append(time.perf_counter() - started)
    return min(walls)


class RssSampler:
    """Peak of the summed RSS of this process and its descendants, sampled in a thread."""

    def __init__(self, period=0.1):
        self.period = period
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _total(self):
        me = psutil.Process()
        total = 0
        for proc in [me, *me.children(recursive=True)]:
            try:
                total += proc.memory_info().rss
            except psutil.Error:
                pass
        return total

    def _loop(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self._total())
            self._stop.wait(self.period)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self._total())


def batch(runs, workers, duration):
    """The batch on `workers` processes: a dict of its figures and the list of metrics."""
    from dask.distributed import Client, LocalCluster
    with RssSampler() as rss:
        started = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=':0',
                               silence_logs=logging.ERROR)
        client = Client(cluster)
        up = time.perf_counter() - started
        try:
            warm = client.run(warm_up)
            started = time.perf_counter()
            # Tasks of several runs each, as the study runner sends them (heli_studies.study.default_chunk).
            chunks = [range(i, min(i + BATCH_TASK_RUNS, runs)) for i in range(0, runs, BATCH_TASK_RUNS)]
            futures = client.map(runs_of_batch, chunks, duration=duration, pure=False)
            results = [m for chunk in client.gather(futures) for m in chunk]
            wall = time.perf_counter() - started
        finally:
            client.close()
            try:
                cluster.close(timeout=120)
            except (TimeoutError, OSError) as exc:   # a slow shutdown on a busy host changes no figure
                print(f'  (cluster shutdown: {type(exc).__name__})', file=sys.stderr)
    return {'workers': workers, 'runs': runs, 'wall_s': wall, 'run_s_per_wall_s': runs * duration / wall,
            'cluster_start_s': up, 'worker_warm_up_s': max(warm.values()), 'peak_rss_bytes': rss.peak}, results


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--runs', type=int, default=1000, help='runs in the batch (default 1000)')
    parser.add_argument('--duration', type=float, default=100.0, help='simulated seconds per run (default 100)')
    parser.add_argument('--workers', default='1,2', help='worker counts to measure, comma-separated (default 1,2)')
    parser.add_argument('--repeat', type=int, default=5, help='single-run repeats (best is kept)')
    parser.add_argument('--python-runs', type=int, default=1, help='pure-Python runs (best is kept)')
    parser.add_argument('--json', help='write the figures to this JSON file')
    parser.add_argument('--child-warm-up', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_warm_up:          # in the child process of fresh_process_warm_up
        print(warm_up())
        return
    if args.runs <= 0:
        parser.error(f'--runs: must be > 0, got {args.runs}')
    if args.duration <= 0:
        parser.error(f'--duration: must be > 0, got {args.duration:g}')
    try:
        worker_counts = [int(w) for w in args.workers.split(',')]
    except ValueError:
        parser.error(f'--workers: expected comma-separated integers, got {args.workers!r}')
    if any(w <= 0 for w in worker_counts):
        parser.error(f'--workers: every count must be > 0, got {args.workers!r}')

    figures = {'cpu_count': os.cpu_count(), 'load_average_start': list(os.getloadavg())}
    compile_s, load_s = fresh_process_warm_up()
    figures['warm_up'] = {'first_compile_s': compile_s, 'cached_load_s': load_s, 'this_process_s': warm_up()}
    print(f'JIT warm-up in a fresh process: first compile {compile_s:.2f} s, load from the cache {load_s:.2f} s')

    scenario = load_scenario('paper')
    sim = scenario.duration
    fast_wall = best_wall(run_fast, scenario, args.repeat)
    metrics_wall = best_wall(run_metrics, scenario, args.repeat)
    python_wall = best_wall(run_offline, scenario, args.python_runs)
    figures['single'] = {'simulated_s': sim, 'run_fast_wall_s': fast_wall, 'run_metrics_wall_s': metrics_wall,
                         'python_wall_s': python_wall, 'run_fast_x_real_time': sim / fast_wall,
                         'run_metrics_x_real_time': sim / metrics_wall, 'python_x_real_time': sim / python_wall,
                         'speed_up': python_wall / fast_wall}

    rows = []
    reference = None
    for workers in worker_counts:
        row, results = batch(args.runs, workers, args.duration)
        if reference is None:
            reference = results
        row['identical_to_first'] = results == reference
        rows.append(row)
    check = [run_metrics(load_scenario('paper', {'duration': args.duration, 'noise.seed': i, 'disturbance.seed': i}))
             for i in range(min(3, args.runs))]
    figures['batch'] = rows
    figures['batch_equals_in_process'] = check == reference[:len(check)]
    import resource
    figures['peak_rss_self_bytes'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    figures['load_average_end'] = list(os.getloadavg())

    s = figures['single']
    print(f"one {sim:g} s paper run: run_fast {fast_wall * 1e3:.1f} ms ({s['run_fast_x_real_time']:.0f}x real time), "
          f"run_metrics {metrics_wall * 1e3:.1f} ms ({s['run_metrics_x_real_time']:.0f}x); goal >= "
          f"{SINGLE_GOAL:.0f}x -> {'met' if s['run_fast_x_real_time'] >= SINGLE_GOAL else 'NOT met'}")
    print(f"pure-Python loop: {python_wall:.2f} s ({s['python_x_real_time']:.1f}x real time); "
          f"speed-up of the compiled core: {s['speed_up']:.0f}x")
    print(f'batch of {args.runs} runs of {args.duration:g} s through run_metrics on a LocalCluster:')
    print('  workers   wall s   run-s/wall-s   cluster start s   worker warm-up s   peak RSS, all processes   same')
    for r in rows:
        print(f"  {r['workers']:7d} {r['wall_s']:8.2f} {r['run_s_per_wall_s']:14.0f} {r['cluster_start_s']:17.1f}"
              f" {r['worker_warm_up_s']:18.2f} {r['peak_rss_bytes'] / 1e6:22.0f} MB   "
              f"{'yes' if r['identical_to_first'] else 'NO'}")
    two = [r for r in rows if r['workers'] == 2]
    if two:
        met = two[0]['run_s_per_wall_s'] >= BATCH_GOAL
        print(f"  goal >= {BATCH_GOAL:.0f} run-s/wall-s with 2 workers -> {'met' if met else 'NOT met'}")
    peak = max([r['peak_rss_bytes'] for r in rows] + [figures['peak_rss_self_bytes']])
    print(f"peak RSS: {peak / 1e6:.0f} MB (this process alone {figures['peak_rss_self_bytes'] / 1e6:.0f} MB); "
          f"goal <= {RSS_GOAL / 1e9:.0f} GB -> {'met' if peak <= RSS_GOAL else 'NOT met'}")
    same = 'yes' if figures['batch_equals_in_process'] else 'NO'
    print(f'batch metrics equal to those of load_scenario with the same seeds, run here: {same}')
    print(f"load average (1, 5, 15 min) at start {figures['load_average_start']}, at end {figures['load_average_end']} "
          f"on {os.cpu_count()} cores")
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump(figures, fh, indent=2)
            fh.write('\n')
        print(f'figures written to {args.json}')


if __name__ == '__main__':
    main()
