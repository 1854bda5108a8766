"""heli_study: run a study (Monte Carlo, sweep, compare, tune, sensitivity) of the offline closed loop.

    ./heli study robustness --runs 100            a shipped study (heli_studies/studies/*.yaml), fewer runs
    ./heli study my_study.yaml --workers 2        on a LocalCluster of 2 worker processes (default: one per core)
    ./heli study my_study.yaml --scheduler tcp://127.0.0.1:8786    on an existing Dask cluster
    ./heli study my_study.yaml --engine serial    in this process (debugging)

Writes runs.csv, summary.json, the figures and report.html into --out (default out/study-<name>).
Any run replays with `./heli offline <scenario> --set KEY=VALUE ...` (the summary's `replay` lines).
"""

import argparse
import sys

from heli_offline.key_paths import parse_set_argument
from heli_runtime.config_schema import ConfigError

from heli_studies.engine import ENGINES
from heli_studies.kinds import kind_named
from heli_studies.spec import STUDIES_DIR
from heli_studies.study import run_study


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli_study', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    known = ', '.join(sorted(p.stem for p in STUDIES_DIR.glob('*.yaml')))
    parser.add_argument('study', help=f'a study YAML file, or the name of a shipped study ({known})')
    parser.add_argument('--engine', choices=ENGINES, default='dask', help='dask (default) or serial')
    parser.add_argument('--workers', type=int, help='LocalCluster worker processes (default: one per core)')
    parser.add_argument('--scheduler', metavar='ADDRESS', help='address of an existing Dask scheduler')
    parser.add_argument('--runs', type=int, help="replace the study's run count (sensitivity: its samples)")
    parser.add_argument('--set', dest='set_values', action='append', default=[], metavar='KEY=VALUE',
                        help='one more fixed override for every run (repeatable), e.g. --set duration=20')
    parser.add_argument('--out', help='output folder (default: out/study-<name>)')
    parser.add_argument('--no-report', action='store_true', help='table and summary only: no figures, no HTML')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bar (default: on a terminal)')
    args = parser.parse_args(argv)
    try:
        extra = dict(parse_set_argument(t) for t in args.set_values)
        result = run_study(args.study, engine=args.engine, workers=args.workers, scheduler=args.scheduler,
                           out=args.out, runs=args.runs, extra_set=extra, progress=args.progress,
                           report=not args.no_report)
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    for line in summary_lines(result):
        print(line)
    return 0


def summary_lines(result):
    s = result.summary
    lines = [f"study {s['study']} ({s['kind']}): {len(result.table)} runs in {s['wall_time_s']:.1f} s "
             f"({s['runs_per_s']:.1f} runs/s) on {s['engine']}; core {s['core']}"]
    kind = kind_named(s['kind'])
    for name, g in kind.console_groups(s).items():
        if not g:
            continue
        rms = ', '.join(f"{a} {_f(v['rms_e1_deg']['p50'])}/{_f(v['rms_e1_deg']['p95'])}" for a, v in g['axes'].items())
        lines.append(f"  {name}: success {g['successes']}/{g['runs']}, diverged {g['diverged']}; "
                     f'RMS |e1| p50/p95 deg: {rms}')
    lines += kind.console_lines(s)
    worst = s.get('worst_runs', [])
    if worst:
        lines.append(f"  worst run {worst[0]['index']}: {worst[0]['replay']}")
    lines.append(f'outputs in {result.out_dir}/ (runs.csv, summary.json, report.html)')
    return lines


def _f(x):
    return 'n/a' if x is None else f'{x:.4g}'


if __name__ == '__main__':
    sys.exit(main())
