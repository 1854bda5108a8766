#!/usr/bin/env python3
"""The realtime stack's start-up: does the helicopter turn over in its first seconds? Figures printed.

    ./heli bench realtime_start [--runs 8] [--rate 100] [--executor single|events]
                                [--start-answers 50] [--seconds 3] [--domain-id N]
    ./heli bench realtime_start --offline [--rate 100] [--max-ticks 5]

Stack mode: the four nodes in one process (realtime, hover: a constant zero reference,
noise off, the controller's neutral command the model's trim: the set-up of test_failsafes'
diagnostics test) spun by one executor, `--runs` times, each for `--seconds`. Per run: crashed or not
(and when, in simulated time), when the plant's start gate opened (wall ms after the nodes were built),
the controller's steps and missed ticks, and the state-to-command latency (command stamp minus its
measurement stamp; p50 / p90) seen by an observer node. `--start-answers 0` gives the plant's former
start, at the first active command.

Offline mode (--offline): the same hover in the plain classes (no ROS): the law at `--rate` on the RK4
plant at 1 kHz with a transport delay of 0..--max-ticks whole control ticks, from servo centre and from
trim; prints the time of the turn-over or the largest |eta| over 3 s. It shows the loop's delay margin at
that rate: at 100 Hz a delay of one tick (10 ms) already turns the helicopter over, from trim too; at
500 Hz six ticks (12 ms) still hold the hover for 3 s (the paper's scenario diverges from five ticks,
`./heli bench delay_margin`).
"""

import argparse
import os
import sys
import time
from collections import deque

import numpy as np


def offline(rate, max_ticks, seconds=3.0):
    from heli_control.laws.rise.law import RiseController, RiseGains
    from heli_sim.disturbance import Disturbance
    from heli_sim.models.registry import load_model
    from heli_sim.plant import Plant
    model = load_model('default')
    limit = np.radians(80.0)

    def fly(delay, hold):
        plant = Plant(model, Disturbance.none(), physics_rate=1000.0)
        law = RiseController(RiseGains.published(), period=1.0 / rate)
        law.reset(hold)
        queue = deque([np.asarray(hold, float)] * delay)
        largest = 0.0
        for _ in range(int(seconds * rate)):
            queue.append(law.step(plant.t, plant.eta, plant.eta_dot, np.zeros(3), np.zeros(3)).delta)
            delta = queue.popleft()
            for _ in range(int(round(1000.0 / rate))):
                plant.step(delta)
            largest = max(largest, float(np.max(np.abs(plant.eta))))
            if largest > limit:
                return f'turns over at t = {plant.t:.3f} s'
        return f'holds, max |eta| {np.degrees(largest):.2f} deg'

    trim = model.trim_command()
    print(f'hover, {rate:g} Hz control, paper gains, delay in whole control ticks ({1e3 / rate:g} ms each):')
    for delay in range(max_ticks + 1):
        print(f'  delay {delay}: from centre {fly(delay, np.zeros(3))}; from trim {fly(delay, trim)}')


def one_run(domain_id, rate, executor_name, start_answers, seconds):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from heli_control.reference_node import ReferenceGeneratorNode
    from heli_control.rise_controller_node import RiseControllerNode
    from heli_msgs.msg import ServoCommand
    from heli_runtime import timeutil
    from heli_runtime.topics import SERVO_COMMAND
    from heli_sim.models.registry import load_model
    from heli_sim.noise_node import SensorNoiseNode
    from heli_sim.plant_node import PlantSimulatorNode

    def params(**values):
        return [Parameter(k, value=v) for k, v in values.items()]

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = (EventsExecutor if executor_name == 'events' else SingleThreadedExecutor)(context=context)
    observer = Node('start_observer', context=context)
    latency_ms = []

    def on_command(msg):
        if msg.mode == ServoCommand.MODE_ACTIVE:
            latency_ms.append((timeutil.from_msg(msg.header.stamp) - timeutil.from_msg(msg.measurement_stamp)) * 1e-6)
    observer.create_subscription(ServoCommand, SERVO_COMMAND, on_command,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    trim = load_model('default').trim_command().tolist()
    built = time.monotonic()
    nodes = [
        PlantSimulatorNode(context=context, parameter_overrides=params(   # the start alone, unsigned
            timing_mode='realtime', state_rate=rate, realtime_start_answers=start_answers, command_auth='off')),
        SensorNoiseNode(context=context, parameter_overrides=params(noise_mode='off', command_auth='off')),
        ReferenceGeneratorNode(context=context, parameter_overrides=params(
            timing_mode='realtime', shape='constant', rate=rate)),
        RiseControllerNode(context=context, parameter_overrides=params(
            timing_mode='realtime', rate=rate, neutral_mode='trim', neutral_command=trim, command_auth='off')),
    ]
    for node in (observer, *nodes):
        executor.add_node(node)
    plant, controller = nodes[0], nodes[3]
    opened = None
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not plant.loop.crashed:
        executor.spin_once(timeout_sec=0.005)
        if opened is None and plant.loop.driver.commanded:
            opened = time.monotonic() - built
    result = {'crashed': plant.loop.crashed, 'crash_t': plant.loop.crash_time, 'simulated_s': plant.loop.plant.t,
              'gate_open_ms': None if opened is None else 1e3 * opened, 'gate': plant.loop.driver.start_gate.describe(),
              'steps': controller.loop.ticks, 'missed': controller.loop.driver.schedule.missed_ticks,
              'latency_ms': (float(np.percentile(latency_ms, 50)), float(np.percentile(latency_ms, 90)))
              if latency_ms else None}
    executor.shutdown()
    for node in (observer, *nodes):
        node.destroy_node()
    rclpy.try_shutdown(context=context)
    return result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--runs', type=int, default=8)
    parser.add_argument('--rate', type=float, default=100.0, help='control and state rate, Hz')
    parser.add_argument('--executor', choices=('single', 'events'), default='events')
    parser.add_argument('--start-answers', type=int, default=50, help="the plant's realtime_start_answers")
    parser.add_argument('--seconds', type=float, default=3.0, help='wall seconds per run')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0))
    parser.add_argument('--offline', action='store_true', help='the delay margin without ROS instead')
    parser.add_argument('--max-ticks', type=int, default=5, help='--offline: largest delay, control ticks')
    args = parser.parse_args(argv)
    if args.offline:
        offline(args.rate, args.max_ticks)
        return 0
    print(f'{args.runs} runs: one process, {args.executor} executor, {args.rate:g} Hz, hover, '
          f'realtime_start_answers {args.start_answers}, {args.seconds:g} s each, load average '
          f'{os.getloadavg()[0]:.1f}')
    crashes = 0
    for i in range(args.runs):
        r = one_run(args.domain_id, args.rate, args.executor, args.start_answers, args.seconds)
        crashes += r['crashed']
        outcome = f"turned over at t = {r['crash_t']:.3f} s" if r['crashed'] else \
            f"flying, {r['simulated_s']:.2f} s simulated"
        gate = 'never' if r['gate_open_ms'] is None else f"{r['gate_open_ms']:.0f} ms"
        latency = 'none' if r['latency_ms'] is None else '%.1f / %.1f ms' % r['latency_ms']
        print(f"run {i + 1}: {outcome}; gate opened {gate} ({r['gate']}); {r['steps']} steps, "
              f"{r['missed']} missed ticks; latency p50 / p90 {latency}", flush=True)
    print(f'{crashes} of {args.runs} turned over')
    return 0


if __name__ == '__main__':
    sys.exit(main())
