"""What every closed-loop command shares: scenario options on the command line, and the run's outputs
(metrics JSON, the paper's figures, the trajectory arrays). No ROS import."""

import argparse
import os
import subprocess
import sys
from pathlib import Path

from heli_control.laws.registry import DEFAULT_LAW
from heli_runtime.config_schema import ConfigError

from heli_offline.key_paths import load_gains_file, parse_set_argument
from heli_offline.metrics import compute_metrics, summary_lines, write_metrics
from heli_offline.scenario import VARIANTS, load_scenario


def add_scenario_arguments(parser):
    parser.add_argument('scenario', nargs='?', default='paper',
                        help="scenario name in heli_offline/config/scenarios or a YAML path (default: paper)")
    parser.add_argument('--out', help='output folder (default: out/<command>-<scenario>-<variant>-<rate>Hz)')
    parser.add_argument('--control-rate', type=float, help='controller rate, Hz')
    parser.add_argument('--physics-rate', type=float, help='plant RK4 rate, Hz')
    parser.add_argument('--duration', type=float, help='simulated seconds')
    parser.add_argument('--variant', choices=VARIANTS, help='rise, d_identity (D = I) or pid (beta = 0)')
    parser.add_argument('--model', help="model name (a constant set in heli_sim/models/*/) or a model YAML path")
    parser.add_argument('--noise-seed', type=int)
    parser.add_argument('--disturbance-seed', type=int)
    parser.add_argument('--snr-db', type=float, help='sensor noise signal-to-noise ratio, dB')
    parser.add_argument('--no-noise', action='store_true', help='measure the true state')
    parser.add_argument('--units', choices=('deg', 'rad'), default='deg', help='figure units')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    parser.add_argument('--gains', metavar='FILE',
                        help='gains file (controller: k, beta, alpha, d), e.g. the tuned_gains.yaml of a tuning study')
    parser.add_argument('--set', dest='set_values', action='append', default=[], metavar='KEY=VALUE',
                        help='set one scenario key path, value read as YAML (repeatable; applied last): '
                             '--set model.c8=3.1 --set controller.k[2]=5 --set noise.snr_db=45')


def overrides_from_args(args):
    mapping = {'control_rate': args.control_rate, 'physics_rate': args.physics_rate,
               'duration': args.duration, 'controller.variant': args.variant, 'model': args.model,
               'noise.seed': args.noise_seed, 'disturbance.seed': args.disturbance_seed,
               'noise.snr_db': args.snr_db}
    overrides = {k: v for k, v in mapping.items() if v is not None}
    if args.no_noise:
        overrides['noise.enabled'] = False
    if getattr(args, 'gains', None):
        overrides.update(load_gains_file(args.gains))
    for text in getattr(args, 'set_values', None) or ():
        key, value = parse_set_argument(text)
        overrides[key] = value
    return overrides


def scenario_from_args(args):
    return load_scenario(args.scenario, overrides_from_args(args))


def controller_label(scenario):
    """What flies, for folder names and titles: the variant of the RISE law (rise, d_identity, pid), or the
    name of another law."""
    return scenario.variant if scenario.law.name == DEFAULT_LAW else scenario.law.name


def default_out_dir(command, scenario):
    return Path('out') / f'{command}-{scenario.name}-{controller_label(scenario)}-{scenario.control_rate:g}Hz'


def write_run_outputs(traj, scenario, out_dir, units='deg', figures=True, extra=None):
    """metrics.json, trajectory.npz and (optionally) the three figures; returns the metrics doc."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(traj, scenario.metrics_window)
    run = {'source': traj.meta.get('source'), 'git_revision': git_revision()}
    run.update({k: v for k, v in traj.meta.items() if k != 'source'})
    doc = write_metrics(out_dir / 'metrics.json', metrics, scenario.describe(),
                        extra={'run': run, **(extra or {})})
    traj.save_npz(out_dir / 'trajectory.npz')
    if figures:
        # matplotlib takes about a second to import: a run without figures does not pay it.
        from heli_offline.plots import write_figures
        write_figures(traj, out_dir, units=units,
                      title=f'{scenario.name}, {controller_label(scenario)}, {scenario.control_rate:g} Hz')
    return doc


def git_revision():
    """The project's git revision (with '-dirty' for local changes), or 'unknown' outside a checkout."""
    here = Path(os.path.realpath(__file__)).parent
    try:
        rev = subprocess.run(['git', 'rev-parse', '--short=12', 'HEAD'], cwd=here, capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'], cwd=here,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return rev + ('-dirty' if dirty else '')
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def report(doc, out_dir, figures=True, stream=None):
    stream = sys.stdout if stream is None else stream
    for line in summary_lines(doc['metrics']):
        print(line, file=stream)
    what = 'metrics.json, trajectory.npz' + (', fig1-3 PNG' if figures else '')
    print(f'outputs in {out_dir}/ ({what})', file=stream)


def fail(message, code=2):
    """One line on stderr, no traceback: what a user needs to fix the input."""
    print(f'error: {message}', file=sys.stderr)
    sys.exit(code)


class CliParser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        fail(message)


def guarded(main):
    """Turn configuration errors into one-line messages with exit status 2."""
    def wrapper(argv=None):
        try:
            return main(argv)
        except (ConfigError, ValueError) as exc:
            fail(str(exc))
    wrapper.__doc__ = main.__doc__
    return wrapper
