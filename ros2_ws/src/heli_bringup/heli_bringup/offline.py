"""heli_offline: run a scenario offline (no ROS) and write metrics.json and the paper's figures."""

import sys

from heli_bringup.run_outputs import (CliParser, add_scenario_arguments, default_out_dir, guarded,
                                      report, scenario_from_args, write_run_outputs)
from heli_bringup.simulation import run_offline


@guarded
def main(argv=None):
    parser = CliParser(prog='heli_offline', description=__doc__)
    add_scenario_arguments(parser)
    args = parser.parse_args(argv)
    scenario = scenario_from_args(args)
    out_dir = args.out or default_out_dir('offline', scenario)
    traj = run_offline(scenario)
    doc = write_run_outputs(traj, scenario, out_dir, units=args.units, figures=not args.no_figures)
    print(f"offline run: {traj.meta['wall_time_s']:.2f} s wall, "
          f"{traj.meta['real_time_factor']:.1f}x real time")
    report(doc, out_dir, figures=not args.no_figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
