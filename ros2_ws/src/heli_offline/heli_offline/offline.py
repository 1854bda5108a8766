"""heli_offline: run a scenario offline (no ROS) and write metrics.json and the paper's figures.

The compiled core (numba, `fast_simulation.run_fast`) runs it by default; `--engine python` runs the
pure-Python reference loop (`simulation.run_offline`). Both give the same trajectory (see
docs/fast_core.md for where they agree to the last bit and where the loop amplifies rounding)."""

import sys

from heli_offline.run_outputs import (
    CliParser,
    add_scenario_arguments,
    default_out_dir,
    guarded,
    report,
    scenario_from_args,
    write_run_outputs,
)
from heli_offline.simulation import run_offline

ENGINES = ('numba', 'python')


@guarded
def main(argv=None):
    parser = CliParser(prog='heli_offline', description=__doc__)
    add_scenario_arguments(parser)
    parser.add_argument('--engine', choices=ENGINES, default='numba',
                        help='numba: the compiled core (default); python: the pure-Python reference loop')
    args = parser.parse_args(argv)
    scenario = scenario_from_args(args)
    out_dir = args.out or default_out_dir('offline', scenario)
    if args.engine == 'python':
        traj = run_offline(scenario)
    else:
        from heli_offline.fast_simulation import run_fast, warm_up  # imports numba: only when used
        print(f'compiled core ready in {warm_up():.2f} s (compiled once, then loaded from its cache)')
        traj = run_fast(scenario)
    doc = write_run_outputs(traj, scenario, out_dir, units=args.units, figures=not args.no_figures)
    print(f"offline run ({traj.meta['engine']}): {traj.meta['wall_time_s']:.3f} s wall, "
          f"{traj.meta['real_time_factor']:.1f}x real time")
    report(doc, out_dir, figures=not args.no_figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
