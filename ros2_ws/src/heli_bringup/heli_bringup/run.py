"""heli_run: the closed loop through the ROS 2 stack, all four nodes in this process.

Runs a scenario (default: the paper's 100 s, lockstep) and writes the same metrics.json, trajectory.npz
and figures as heli_offline, so the two can be compared file for file.
"""

import sys

from heli_bringup.harness import EXECUTORS, run_stack
from heli_bringup.run_outputs import (CliParser, add_scenario_arguments, default_out_dir, guarded, report,
                                      scenario_from_args, write_run_outputs)


@guarded
def main(argv=None):
    parser = CliParser(prog='heli_run', description=__doc__)
    add_scenario_arguments(parser)
    parser.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep',
                        help='lockstep (deterministic, as fast as the stack computes) or realtime (wall clock)')
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help="rclpy executor: 'events' (rclpy.experimental.EventsExecutor) or 'single'")
    parser.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID for this run (default: the environment)')
    args = parser.parse_args(argv)
    scenario = scenario_from_args(args)
    out_dir = args.out or default_out_dir(f'ros2-{args.timing}', scenario)
    traj = run_stack(scenario, timing=args.timing, executor=args.executor, domain_id=args.domain_id)
    if not traj.meta['completed']:
        print(f'warning: the run did not complete within its wall-time bound '
              f"({traj.meta['plant_ticks']} plant ticks)", file=sys.stderr)
    if len(traj.t) == 0:
        print('error: the stack produced no control tick (is another stack on this ROS_DOMAIN_ID?)',
              file=sys.stderr)
        return 1
    doc = write_run_outputs(traj, scenario, out_dir, units=args.units, figures=not args.no_figures)
    print(f"ROS 2 {args.timing} run ({args.executor} executor): {traj.meta['wall_time_s']:.2f} s wall, "
          f"{traj.meta['real_time_factor']:.2f}x real time")
    report(doc, out_dir, figures=not args.no_figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
