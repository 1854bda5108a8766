#!/usr/bin/env python3
"""Run-queue wait and loop delay of normal real-time flights: the figures that calibrate
heli_testing.host_starvation (EXPLAINS_SHARE, NORMAL_WAIT_S) and the tests' loop-delay bars.

Flies the paper's scenario in real time as four processes (heli_bringup.launcher, as `./heli launch`)
`--flights` times for `--duration` s each (from the first integrated tick), samples the run-queue wait of
every node's main thread every host_starvation.SAMPLE_S, listens to /diagnostics, and prints per flight:
the most any process waited for a CPU within a span of 0.15, 0.35 and 1 s; the plant's largest loop
delay (state periods) and the controller's stall counters; the host's steal; the load average.

    ./heli bench run_queue_wait --flights 3 --control-rate 250
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

SPANS_S = (0.15, 0.35, 1.0)


def fly(args, out):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.node import Node

    from heli_bringup.launcher import launch, with_command_key, write_parameter_file
    from heli_bringup.stack_parameters import stack_parameters
    from heli_offline.scenario import load_scenario
    from heli_testing.host_starvation import StarvationWatch

    params = stack_parameters(load_scenario('paper', {'control_rate': args.control_rate}), 'realtime', 0.0)
    out.mkdir(parents=True)
    context = Context()
    rclpy.init(context=context, domain_id=args.domain_id)
    node = Node('run_queue_measure', context=context)
    reports = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: reports.extend(
        (s.name, {kv.key: kv.value for kv in s.values}, s.message) for s in m.status), 50)
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id))
    group = launch(write_parameter_file(with_command_key(params, out), out), env=env, log_dir=out)
    watch = StarvationWatch(lambda: {name: proc.pid for name, proc, _ in group.children})
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and 'integration starts' not in (out / 'plant_simulator.log').read_text():
            executor.spin_once(timeout_sec=0.1)
        start = time.time_ns()
        end_at = time.monotonic() + args.duration
        while time.monotonic() < end_at:
            executor.spin_once(timeout_sec=0.05)
        end = time.time_ns()
    finally:
        watch.stop()
        group.stop(grace=5.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    plant = [v for name, v, _ in reports if name == 'plant_simulator']
    delays = [int(v['loop delay max (state periods)']) for v in plant
              if str(v.get('loop delay max (state periods)', 'none')).isdigit()]
    ctrl = [v for name, v, _ in reports if name == 'rise_controller']
    last = ctrl[-1] if ctrl else {}
    crashed = any(msg.startswith('crashed') for name, _, msg in reports if name == 'plant_simulator')
    spans = {span: watch.most_waited(span, start, end) for span in SPANS_S}
    return {'spans': spans, 'delay_max': max(delays, default=None), 'delays': delays,
            'overruns': plant[-1].get('overruns (backlog skipped)') if plant else None,
            'skipped': last.get('measurements skipped to catch up (total)'),
            'own_stalls': last.get('own stalls (watchdog checks deferred)'), 'crashed': crashed,
            'steal': watch.steal_percent(), 'load': os.getloadavg()[0]}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--flights', type=int, default=3)
    parser.add_argument('--duration', type=float, default=20.0, help='s of each flight after its start gate')
    parser.add_argument('--control-rate', type=float, default=500.0)
    parser.add_argument('--domain-id', type=int, default=77)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix='runqueue-'))
    worst = {span: 0.0 for span in SPANS_S}
    for i in range(args.flights):
        r = fly(args, root / f'flight{i}')
        for span in SPANS_S:
            worst[span] = max(worst[span], max(r['spans'][span].values(), default=0.0))
        waits = {span: ', '.join(f'{n} {1e3 * w:.0f} ms' for n, w in sorted(r['spans'][span].items()))
                 for span in SPANS_S}
        print(f'flight {i + 1} at {args.control_rate:g} Hz, {args.duration:g} s: most waited for a CPU '
              + '; '.join(f'within {span:g} s: {waits[span]}' for span in SPANS_S))
        print(f'  plant loop delay max {r["delay_max"]} periods (per 1 s report: {r["delays"]}); overruns '
              f'{r["overruns"]}; controller skipped {r["skipped"]}, own stalls {r["own_stalls"]}; crashed '
              f'{r["crashed"]}; steal {r["steal"]:.1f} %; load average {r["load"]:.1f}', flush=True)
    print('worst over the flights: ' + ', '.join(f'{1e3 * w:.0f} ms within {span:g} s' for span, w in worst.items()))


if __name__ == '__main__':
    main()
