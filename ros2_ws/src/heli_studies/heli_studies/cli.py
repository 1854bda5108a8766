"""heli_study: run a study (Monte Carlo, sweep, compare, tune, sensitivity) of the offline closed loop.

    ./heli study robustness --runs 100            a shipped study (heli_studies/studies/*.yaml), fewer runs
    ./heli study my_study.yaml --workers 2        on a LocalCluster of 2 worker processes (default: one per core)
    ./heli study my_study.yaml --scheduler tcp://127.0.0.1:8786    on an existing Dask cluster
    ./heli study my_study.yaml --engine serial    in this process (debugging)
    ./heli study my_study.yaml --resume           go on with an interrupted study in its --out folder
    ./heli study my_study.yaml --dashboard        with Dask's dashboard (its address is printed)

Writes runs.csv, summary.json, the figures and report.html into --out (default out/study-<name>), and
keeps every completed chunk of runs there as it comes in (completed_runs.jsonl). Ctrl-C stops the study,
keeps the runs done so far, prints the command that resumes it and exits with status 130.
Any run replays with `./heli offline <scenario> --set KEY=VALUE ...` (the summary's `replay` lines).
"""

import argparse
import os
import shlex
import signal
import sys
import threading

INTERRUPTED = 130    # the shell's status of a process stopped by SIGINT


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    # The Ctrl-C handling starts before the imports, so that it covers every moment of a study.
    previous = _interrupt_once()
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print('interrupted before the study started: no runs kept', file=sys.stderr, flush=True)
        return INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _main(argv):
    from heli_offline.key_paths import parse_set_argument
    from heli_runtime.config_schema import ConfigError

    from heli_studies.engine import ENGINES
    from heli_studies.spec import STUDIES_DIR
    from heli_studies.study import StudyInterrupted, run_study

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
    parser.add_argument('--resume', action='store_true',
                        help='go on with the interrupted study in --out: fly only the runs not kept there '
                             '(not for tune studies)')
    parser.add_argument('--dashboard', action='store_true',
                        help="start Dask's dashboard (LocalCluster: on 127.0.0.1:8787 or a free port) and print "
                             'its address')
    args = parser.parse_args(argv)
    try:
        extra = dict(parse_set_argument(t) for t in args.set_values)
        result = run_study(args.study, engine=args.engine, workers=args.workers, scheduler=args.scheduler,
                           out=args.out, runs=args.runs, extra_set=extra, progress=args.progress,
                           report=not args.no_report, resume=args.resume, dashboard=args.dashboard,
                           notify=lambda line: print(line, flush=True))
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except StudyInterrupted as exc:
        print(interrupted_line(exc, argv), file=sys.stderr, flush=True)
        return INTERRUPTED
    for line in summary_lines(result):
        print(line)
    return 0


def _interrupt_once():
    """SIGINT raises KeyboardInterrupt once (the study then keeps what it has and closes its engine); a
    second one, while it does so, ends the process at once with status 130. Returns the handler it
    replaced (None off the main thread, where handlers cannot be set)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def second(signum, frame):
        os._exit(INTERRUPTED)

    def first(signum, frame):
        signal.signal(signal.SIGINT, second)
        raise KeyboardInterrupt

    return signal.signal(signal.SIGINT, first)


def resume_command(argv):
    """The command that resumes the study `argv` started (the same arguments, with --resume)."""
    args = list(argv) + ([] if '--resume' in argv else ['--resume'])
    return shlex.join(['./heli', 'study', *args])


def interrupted_line(exc, argv):
    if not exc.resumable:
        return (f'interrupted: a {exc.kind} study keeps no runs and cannot be resumed; start it again with: '
                f"{shlex.join(['./heli', 'study', *argv])}")
    return f'interrupted: {exc.kept} of {exc.total} runs kept in {exc.out_dir}; resume with: {resume_command(argv)}'


def summary_lines(result):
    from heli_studies.kinds import kind_named

    s = result.summary
    rate = 'no run flown' if s['runs_per_s'] is None else f"{s['runs_per_s']:.1f} runs/s"
    kept = f', {result.kept} kept from before' if result.kept else ''
    lines = [f"study {s['study']} ({s['kind']}): {len(result.table)} runs in {s['wall_time_s']:.1f} s "
             f"({rate}{kept}) on {s['engine']}; core {s['core']}"]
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
