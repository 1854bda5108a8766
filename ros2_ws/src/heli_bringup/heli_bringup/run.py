"""heli_run: the closed loop through the ROS 2 stack, all four nodes in this process.

Runs a scenario (default: the paper's 100 s, lockstep) and writes the same metrics.json, trajectory.npz
and figures as heli_offline, so the two can be compared file for file, and records the run as a rosbag2
bag in <out>/bag/ (heli_record in the same process; --no-bag skips it). A bag write that fails (a full
disk) stops the recording, not the run: one `error:` line on stderr names the bag, the reason and what the
bag kept (its complete chunks), the run's outputs are still written, and the exit status is 3.
On a terminal, a progress bar on stderr (tqdm) shows the simulated time against the duration, the speed
and the time left (--quiet: none; none in a pipe).
--live serves the run to Foxglove while it flies (heli_viz's heli_foxglove in the same process, at
ws://127.0.0.1:8765 by default; --live-wait holds the start until a client has subscribed).
Ctrl-C stops the flight, not the command: the part flown is written and the bag closed (exit status 130).
"""

import argparse
import sys
from pathlib import Path

from heli_bags.recorder import BagRecording
from heli_offline.progress import ProgressLine
from heli_offline.run_outputs import (
    CliParser,
    add_scenario_arguments,
    default_out_dir,
    guarded,
    report,
    scenario_from_args,
    write_run_outputs,
)

from heli_bringup.harness import EXECUTORS, run_stack

# Exit statuses. 1 is also Python's for an uncaught exception, 2 that of every heli command for a bad input.
EXIT_NO_CONTROL_TICK = 1
EXIT_BAD_INPUT = 2
EXIT_BAG_FAILED = 3
EXIT_INTERRUPTED = 130           # 128 + SIGINT, as a shell reports a command Ctrl-C stopped
EXIT_STATUS = f'''exit status:
  0  the run's outputs are written (a flight that diverged, or one cut at its wall-time bound, included:
     metrics.json and the warning say so) and so is its bag, if any
  {EXIT_NO_CONTROL_TICK}  the stack produced no control tick (another stack on the domain?): no outputs written
  {EXIT_BAD_INPUT}  a bad scenario, option or bag folder (one error line): nothing run
  {EXIT_BAG_FAILED}  the run's outputs are written but its bag failed (a write error, a full disk): one error
     line on stderr names the bag and the reason; the bag keeps the chunks completed before the failure
  {EXIT_INTERRUPTED}  Ctrl-C (SIGINT) stopped the flight: what was flown is written (outputs, a closed bag), and
     one line on stderr says where it stopped
'''


@guarded
def main(argv=None):
    parser = CliParser(prog='heli_run', description=__doc__, epilog=EXIT_STATUS,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_arguments(parser)
    parser.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep',
                        help='lockstep (deterministic, as fast as the stack computes) or realtime (wall clock)')
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help="rclpy executor: 'events' (rclpy.experimental.EventsExecutor) or 'single'")
    parser.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID for this run (default: the environment)')
    parser.add_argument('--no-bag', action='store_true', help='do not record the run into <out>/bag/')
    parser.add_argument('--bag-dir', help='record the run into this bag folder instead of <out>/bag/')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar (it is shown only when stderr is a terminal anyway)')
    live = parser.add_argument_group('live view (Foxglove WebSocket server, heli_viz heli_foxglove)')
    live.add_argument('--live', action='store_true', help='serve the run to Foxglove while it flies')
    live.add_argument('--live-host', help='address to bind (default 127.0.0.1: this machine only)')
    live.add_argument('--live-port', type=int, help='TCP port (default 8765; 0: any free port)')
    live.add_argument('--live-rate', type=float, help='rate the 500 Hz streams are thinned to, Hz (default 25)')
    live.add_argument('--live-max-wall-rate', type=float, metavar='HZ',
                      help="at most this many of --live-rate's periods per wall second (default 30; 0: no limit): "
                           'a lockstep run faster than real time sends fewer of its samples')
    live.add_argument('--live-wait', type=float, metavar='SECONDS',
                      help='wait up to this long for a Foxglove client to subscribe before the flight starts')
    args = parser.parse_args(argv)
    scenario = scenario_from_args(args)
    out_dir = args.out or default_out_dir(f'ros2-{args.timing}', scenario)
    bag_dir = Path(args.bag_dir) if args.bag_dir else Path(out_dir) / 'bag'
    recording = None if args.no_bag else BagRecording(bag_dir, scenario, args.timing)
    server = None
    if args.live:
        from heli_viz.live import LiveServer
        server = LiveServer(host=args.live_host, port=args.live_port, rate=args.live_rate,
                            wait_for_client=args.live_wait, max_wall_rate=args.live_max_wall_rate)
    line = ProgressLine(scenario.duration, quiet=args.quiet)
    try:
        # Ctrl-C in the flight ends it (run_stack keeps what was flown); before it (the set-up, the live
        # server's wait for a client) there is nothing to keep.
        traj = run_stack(scenario, timing=args.timing, executor=args.executor, domain_id=args.domain_id,
                         # The server first: a port in use stops the run before the recorder opens its bag.
                         extra_nodes=[*(server.extra_nodes() if server else ()),
                                      *(recording.extra_nodes() if recording else ())],
                         progress=line.update if line.enabled else None)
    except KeyboardInterrupt:
        if recording:
            recording.close()
        print('interrupted: Ctrl-C before the flight started; no outputs written', file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        line.finish()
    if recording:
        recording.close()
        # The summary is the `error:` line when the bag failed.
        print(recording.summary(), file=sys.stderr if recording.failure is not None else sys.stdout)
    if server:
        print(server.summary())
    interrupted = traj.meta['interrupted']
    if interrupted:
        print(f"interrupted: Ctrl-C stopped the flight at {traj.t[-1] if len(traj.t) else 0.0:.2f} s "
              f'of {scenario.duration:g} s; the outputs below are of the part flown', file=sys.stderr)
    elif not traj.meta['completed']:
        print(f'warning: the run did not complete within its wall-time bound '
              f"({traj.meta['plant_ticks']} plant ticks)", file=sys.stderr)
    if len(traj.t) == 0:
        print('error: the stack produced no control tick (is another stack on this ROS_DOMAIN_ID?)',
              file=sys.stderr)
        return EXIT_NO_CONTROL_TICK
    doc = write_run_outputs(traj, scenario, out_dir, units=args.units, figures=not args.no_figures)
    print(f"ROS 2 {args.timing} run ({args.executor} executor): {traj.meta['wall_time_s']:.2f} s wall, "
          f"{traj.meta['real_time_factor']:.2f}x real time")
    report(doc, out_dir, figures=not args.no_figures)
    if recording and recording.failure is not None:
        return EXIT_BAG_FAILED
    return EXIT_INTERRUPTED if interrupted else 0


if __name__ == '__main__':
    sys.exit(main())
