"""Study-runner throughput: the same Monte Carlo study (the robustness draws) through heli_studies on the
serial engine and on a Dask LocalCluster of 1 and 2 worker processes, in one invocation.

    ./heli bench runner [--runs 200] [--duration 100] [--json FILE]

Prints runs per second and simulated seconds per wall second per engine, the speed-up of 2 workers over
1, whether every table equals the serial one row for row, and the peak RSS of this process and of the
workers. Cluster start-up (and the workers' numba cache load) is measured apart from the study.
"""

import argparse
import json
import resource
import time

import pandas as pd

from heli_studies.batch import execute
from heli_studies.engine import DaskEngine, SerialEngine
from heli_studies.runner import core_name
from heli_studies.spec import load_study, plan_runs


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--runs', type=int, default=200)
    parser.add_argument('--duration', type=float, default=100.0)
    parser.add_argument('--json', help='write the figures to this file')
    args = parser.parse_args()
    study = load_study('robustness', runs=args.runs, extra_set={'duration': args.duration})
    plans = plan_runs(study)
    figures = {'runs': args.runs, 'duration_s': args.duration, 'core': core_name(), 'engines': {}}
    # Warm the core in this process (numba cache load) before timing the serial engine.
    execute(study, plans[:1], SerialEngine())
    reference = None
    for label, workers in (('serial', None), ('dask 1 worker', 1), ('dask 2 workers', 2)):
        started = time.perf_counter()
        engine = SerialEngine() if workers is None else DaskEngine(workers=workers)
        if workers:
            engine.map(_warm, [study] * workers)       # one task per worker: imports and numba cache load
        startup = time.perf_counter() - started
        started = time.perf_counter()
        rows = execute(study, plans, engine)
        wall = time.perf_counter() - started
        worker_rss = 0
        if workers:
            worker_rss = max(engine.client.run(_peak_rss).values())
            engine.close()
        reference = rows if reference is None else reference
        figures['engines'][label] = {
            'startup_s': startup, 'wall_s': wall, 'runs_per_s': len(rows) / wall,
            'run_seconds_per_s': len(rows) * args.duration / wall,
            'same_table_as_serial': pd.DataFrame(rows).equals(pd.DataFrame(reference)),   # NaN equals NaN
            'worker_peak_rss_mib': worker_rss / 2 ** 20}
    main_rss = _peak_rss()
    figures['main_peak_rss_mib'] = main_rss / 2 ** 20
    e = figures['engines']
    figures['speedup_2_over_1_worker'] = e['dask 2 workers']['runs_per_s'] / e['dask 1 worker']['runs_per_s']
    print(f"study runner, {args.runs} runs of {args.duration:g} s (robustness draws), core {figures['core']}")
    print(f"{'engine':16s} {'start-up s':>10s} {'wall s':>8s} {'runs/s':>8s} {'run-s/s':>9s} {'same rows':>9s} "
          f"{'worker RSS MiB':>14s}")
    for label, f in e.items():
        print(f"{label:16s} {f['startup_s']:10.2f} {f['wall_s']:8.2f} {f['runs_per_s']:8.1f} "
              f"{f['run_seconds_per_s']:9.0f} {str(f['same_table_as_serial']):>9s} {f['worker_peak_rss_mib']:14.0f}")
    print(f"2 workers / 1 worker: {figures['speedup_2_over_1_worker']:.2f}x; "
          f"this process peak RSS {figures['main_peak_rss_mib']:.0f} MiB")
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump(figures, fh, indent=2)


def _peak_rss():
    """Peak resident set size of this process, bytes (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _warm(study):
    plans = plan_runs(study)[:1]
    return execute(study, plans, SerialEngine())


if __name__ == '__main__':
    main()
