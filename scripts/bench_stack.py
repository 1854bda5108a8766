#!/usr/bin/env python3
"""Benchmark of the ROS 2 stack: the figures of the issue's section 5 (printed, not asserted).

    ./heli bench stack [--lockstep-duration 10] [--realtime-seconds 10] [--executors single,events]
                       [--profile] [--domain-id N]

1. Lockstep speed: the paper scenario (10 simulated s by default) through the four nodes in one process,
   simulated seconds per wall second, with rclpy's SingleThreadedExecutor ('single') and
   rclpy.experimental.EventsExecutor ('events'). Goal: >= 10x real time.
2. Real time, one process (about 10 s per executor): the controller's period error (from the stamps of its
   ticks, taken when its timer fires) beside a bare rclpy timer at the same rate in the same executor and
   run. Goal: the stack adds under 20 % to the bare timer's p99.
3. Latency from the measured state to the servo command, timed in process (perf_counter when the noise
   node publishes the measurement, when the controller receives it, when the controller publishes the
   command computed from it). Goal: p99 < 1 ms in one process. In real time the controller is driven by
   its own timer, so "publish to command" also holds the wait for the controller's next tick (uniform
   over one period when the two timers drift); the transport part alone is reported beside it, and the
   event-driven lockstep loop gives the latency without that wait.

--profile adds a cProfile of one lockstep run (where the time goes).
"""

import argparse
import cProfile
import io
import os
import pstats
import sys
import time

import numpy as np


def _setup_paths():
    here = os.path.dirname(os.path.realpath(__file__))
    src = os.path.join(here, '..', 'ros2_ws', 'src')
    for pkg in ('heli_sim', 'heli_control', 'heli_bringup'):
        path = os.path.normpath(os.path.join(src, pkg))
        if path not in sys.path:
            sys.path.insert(0, path)


_setup_paths()

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.task import Future  # noqa: E402

from heli_common import timeutil  # noqa: E402
from heli_common.topics import MEASURED_STATE, STREAM_QOS  # noqa: E402
from heli_msgs.msg import AttitudeState  # noqa: E402

from heli_bringup.harness import Stack, run_stack  # noqa: E402
from heli_bringup.scenario import load_scenario  # noqa: E402

LOCKSTEP_GOAL = 10.0
PERIOD_GOAL = 0.20          # the stack adds under 20 % to the bare timer's p99
LATENCY_GOAL_US = 1000.0


def pct(values, q):
    return float(np.percentile(values, q)) if len(values) else float('nan')


def stats_us(values_ns):
    a = np.asarray(values_ns, dtype=float) / 1e3
    return {'n': len(a), 'p50': pct(a, 50), 'p99': pct(a, 99), 'max': float(a.max()) if len(a) else float('nan')}


# ----- 1. lockstep speed -----

def bench_lockstep(duration, executors, domain_id):
    scenario = load_scenario('paper', {'duration': duration})
    rows = {}
    for kind in executors:
        traj = run_stack(scenario, timing='lockstep', executor=kind, domain_id=domain_id)
        if not traj.meta['completed']:
            print(f'warning: lockstep run with {kind} did not complete', file=sys.stderr)
        rows[kind] = (traj.meta['real_time_factor'], traj.meta['wall_time_s'], len(traj.t))
    return rows


def profile_lockstep(duration, executor, domain_id, top=25):
    scenario = load_scenario('paper', {'duration': duration})
    profiler = cProfile.Profile()
    profiler.enable()
    traj = run_stack(scenario, timing='lockstep', executor=executor, domain_id=domain_id)
    profiler.disable()
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out).sort_stats('tottime')
    stats.print_stats(top)
    return traj.meta['real_time_factor'], out.getvalue()


# ----- 2 and 3. real time in one process -----

class Probe:
    """In-process timestamps around the stack's nodes: a bare timer, the controller's ticks, the
    measurement's publication and receipt, the command's publication."""

    def __init__(self, rate):
        self.rate = rate
        self.bare_ns = []
        self.tick_ns = []                 # controller tick stamps (its clock when the timer fired)
        self.meas_pub = {}                # (tick, stamp ns) -> perf_counter_ns at publication
        self.meas_recv = {}               # same key -> perf_counter_ns at receipt in another node
        self.cmd_pub = {}                 # same key -> perf_counter_ns of the first command computed from it

    def bare_node(self, context):
        node = Node('bench_bare_timer', context=context)
        node.create_timer(1.0 / self.rate, lambda: self.bare_ns.append(time.time_ns()))
        node.create_subscription(AttitudeState, MEASURED_STATE, self._on_measurement, STREAM_QOS)
        return node

    def _on_measurement(self, msg):
        key = (msg.tick, timeutil.from_msg(msg.header.stamp))
        self.meas_recv.setdefault(key, time.perf_counter_ns())

    def attach(self, stack):
        noise_publish = stack.noise.pub.publish

        def timed_noise_publish(msg):
            self.meas_pub.setdefault((msg.tick, timeutil.from_msg(msg.header.stamp)), time.perf_counter_ns())
            noise_publish(msg)
        stack.noise.pub.publish = timed_noise_publish

        command_publish = stack.controller.command_pub.publish

        def timed_command_publish(msg):
            command_publish(msg)
            key = (msg.measurement_tick, timeutil.from_msg(msg.measurement_stamp))
            self.cmd_pub.setdefault(key, time.perf_counter_ns())
        stack.controller.command_pub.publish = timed_command_publish
        stack.controller.step_listeners.append(
            lambda command, state, meas, ref: self.tick_ns.append(timeutil.from_msg(state.header.stamp)))

    def period_errors(self, stamps_ns, skip_s):
        t = np.asarray(stamps_ns, dtype=np.int64)
        t = t[t >= t[0] + int(skip_s * 1e9)] if len(t) else t
        return np.abs(np.diff(t) - timeutil.period_ns(self.rate))

    def latencies(self, start, end):
        return [end[k] - start[k] for k in start if k in end]


def bench_realtime(seconds, executor, domain_id, skip_s=1.0):
    scenario = load_scenario('paper')
    probe = Probe(scenario.control_rate)
    with Stack(scenario, 'realtime', executor, domain_id, 0.0, extra_nodes=(probe.bare_node,)) as stack:
        probe.attach(stack)
        never = Future()
        stack.executor.spin_until_future_complete(never, timeout_sec=seconds)
        plant_ticks = stack.plant.control_tick
    # The latency dicts: drop the warm-up by publication order (keys are plant ticks).
    first_tick = int(skip_s * scenario.control_rate)
    meas_pub = {k: v for k, v in probe.meas_pub.items() if k[0] >= first_tick}
    return {
        'controller': stats_us(probe.period_errors(probe.tick_ns, skip_s)),
        'bare': stats_us(probe.period_errors(probe.bare_ns, skip_s)),
        'controller_ticks': len(probe.tick_ns), 'bare_ticks': len(probe.bare_ns),
        'plant_state_rate': plant_ticks / seconds,
        'transport': stats_us(probe.latencies(meas_pub, probe.meas_recv)),
        'to_command': stats_us(probe.latencies(meas_pub, probe.cmd_pub)),
    }


def bench_lockstep_latency(duration, executor, domain_id):
    scenario = load_scenario('paper', {'duration': duration})
    probe = Probe(scenario.control_rate)
    with Stack(scenario, 'lockstep', executor, domain_id, duration) as stack:
        probe.attach(stack)
        stack.spin_until_done(max(60.0, 5 * duration))
    return stats_us(probe.latencies(probe.meas_pub, probe.cmd_pub))


# ----- report -----

def main(argv=None):
    parser = argparse.ArgumentParser(prog='bench_stack', description=__doc__.split('\n\n')[0])
    parser.add_argument('--lockstep-duration', type=float, default=10.0, help='simulated s per lockstep run')
    parser.add_argument('--realtime-seconds', type=float, default=10.0, help='wall s per real-time run')
    parser.add_argument('--executors', default='single,events', help='comma-separated: single, events')
    parser.add_argument('--profile', action='store_true', help='cProfile one lockstep run (events executor)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: 201 + pid %% 30, away from the test sessions)')
    args = parser.parse_args(argv)
    executors = [e.strip() for e in args.executors.split(',') if e.strip()]
    domain_id = args.domain_id if args.domain_id is not None else 201 + os.getpid() % 30
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    import logging
    logging.getLogger().setLevel(logging.WARNING)
    rclpy.logging.set_logger_level('', rclpy.logging.LoggingSeverity.WARN)

    load = os.getloadavg()
    print(f'bench_stack: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, '
          f'ROS_DOMAIN_ID {domain_id}, rclpy {_rclpy_version()}')

    lock = bench_lockstep(args.lockstep_duration, executors, domain_id)
    rt = {kind: bench_realtime(args.realtime_seconds, kind, domain_id) for kind in executors}
    lock_latency = {kind: bench_lockstep_latency(2.0, kind, domain_id) for kind in executors}

    w = 78
    print('=' * w)
    print(f'1. Lockstep speed, paper scenario, {args.lockstep_duration:g} simulated s (goal >= {LOCKSTEP_GOAL:g}x)')
    print(f"   {'executor':<10}{'sim-s / wall-s':>16}{'wall s':>10}{'ticks':>9}   goal met")
    for kind, (factor, wall, ticks) in lock.items():
        print(f"   {kind:<10}{factor:>15.2f}x{wall:>10.2f}{ticks:>9}   {'yes' if factor >= LOCKSTEP_GOAL else 'NO'}")
    print('-' * w)
    print(f'2. Real time, one process, {args.realtime_seconds:g} s: |period error| of 500 Hz ticks, us '
          f'(goal: stack p99 < bare p99 x {1 + PERIOD_GOAL:.1f})')
    print(f"   {'executor':<10}{'timer':<12}{'ticks':>7}{'p50':>9}{'p99':>9}{'max':>9}   stack/bare p99   goal met")
    for kind, r in rt.items():
        c, b = r['controller'], r['bare']
        ratio = c['p99'] / b['p99'] if b['p99'] > 0 else float('nan')
        print(f"   {kind:<10}{'bare timer':<12}{r['bare_ticks']:>7}{b['p50']:>9.0f}{b['p99']:>9.0f}{b['max']:>9.0f}")
        print(f"   {'':<10}{'controller':<12}{r['controller_ticks']:>7}{c['p50']:>9.0f}{c['p99']:>9.0f}"
              f"{c['max']:>9.0f}   {ratio:>10.2f}      {'yes' if ratio < 1 + PERIOD_GOAL else 'NO'}")
        print(f"   {'':<10}plant state published at {r['plant_state_rate']:.1f} Hz (declared 500)")
    print('-' * w)
    print(f'3. Measured state -> servo command latency, in process, us (goal p99 < {LATENCY_GOAL_US:g} us)')
    print(f"   {'executor':<10}{'path':<54}{'p50':>8}{'p99':>8}   goal met")
    for kind in executors:
        r = rt[kind]
        rows = [('realtime: noise publish -> receipt', r['transport'], False),
                ("realtime: noise publish -> command (step on arrival)", r['to_command'], True),
                ('lockstep: noise publish -> command', lock_latency[kind], True)]
        for i, (label, s, judged) in enumerate(rows):
            met = ('yes' if s['p99'] < LATENCY_GOAL_US else 'NO') if judged else ''
            print(f"   {kind if i == 0 else '':<10}{label:<54}{s['p50']:>8.0f}{s['p99']:>8.0f}   {met}")
    print('=' * w)

    if args.profile:
        factor, text = profile_lockstep(args.lockstep_duration, 'events', domain_id)
        print(f'cProfile of one lockstep run, events executor ({factor:.2f}x real time under the profiler):')
        print(text)
    return 0


def _rclpy_version():
    try:
        from importlib.metadata import version
        return version('ros-jazzy-rclpy')
    except Exception:
        return 'unknown'


if __name__ == '__main__':
    sys.exit(main())
