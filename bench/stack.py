#!/usr/bin/env python3
"""Benchmark of the ROS 2 stack (figures printed, not asserted).

    ./heli bench stack [--lockstep-duration 10] [--repeat 3] [--graphs stamps,sim_time,lean] [--recorder both]
                       [--realtime-seconds 10] [--executors single,events] [--sections lockstep,realtime]
                       [--profile] [--domain-id N]

1. Lockstep speed against the floor of its graph: the paper scenario (10 simulated s by default) through
   the four nodes in one process on the EventsExecutor, alternated run by run with
   heli_testing.lockstep_floor, the same graph in bare rclpy with no computation, `--repeat` times each;
   medians. Per lockstep graph (`--graphs`: 'stamps', the peers taking time from message stamps, the
   stack's default; 'sim_time', their clocks following /clock as well; 'lean', /clock every tenth tick
   and the references sent ten ticks ahead, heli_bringup.stack_parameters) and with and without the
   in-process bag recorder of `./heli run` (the floor: the recorder's subscriptions only). A tick is one
   control period (1/500 s simulated): the plant's state, the measurement, the reference, the servo
   command. Figures: steady ticks per wall second (from tick 200 to the end, so without discovery and
   start-up) and the real-time factor it gives (ticks/s / 500); ticks per CPU second of the process, the
   per-tick cost, which the other jobs of a shared machine disturb far less than the wall rate; the
   stack/floor ratios.
   Goals: stack >= 80 % of its graph's floor; >= 5x real time without the recorder, >= 3x with it.
2. Real time, one process (about 10 s per executor): the controller's period error (from the stamps of its
   ticks, taken when its timer fires) beside a bare rclpy timer at the same rate in the same executor and
   run. Goal: the stack adds under 20 % to the bare timer's p99.
3. Latency from the measured state to the servo command, timed in process (perf_counter when the noise
   node publishes the measurement, when the controller receives it, when the controller publishes the
   command computed from it). Goal: p99 < 1 ms in one process. In real time the controller is driven by
   its own timer, so "publish to command" also holds the wait for the controller's next tick (uniform
   over one period when the two timers drift); the transport part alone is reported beside it, and the
   event-driven lockstep loop gives the latency without that wait.

--profile adds a cProfile of one lockstep run of the first graph of --graphs (where the time goes);
`--sections own_work` the CPU time per tick of that graph's floor, the stack, and the stack with the
plant's RK4 step made a no-op and command signing off (least of --repeat alternated runs).
"""

import argparse
import cProfile
import io
import os
import pstats
import shutil
import sys
import tempfile
import time

import numpy as np


def _setup_paths():
    """The workspace's sources ahead of the installed packages (a run without scripts/env.sh finds them)."""
    from baseline import SRC, package_path
    for path in reversed(package_path(SRC).split(os.pathsep)):
        if path not in sys.path:
            sys.path.insert(0, path)


_setup_paths()

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.task import Future  # noqa: E402

from heli_bags.recorder import BagRecording  # noqa: E402
from heli_bringup.harness import Stack, run_stack  # noqa: E402
from heli_msgs.msg import AttitudeState  # noqa: E402
from heli_offline.scenario import load_scenario  # noqa: E402
from heli_runtime import timeutil  # noqa: E402
from heli_runtime.topics import MEASURED_STATE, STREAM_QOS  # noqa: E402
from heli_runtime.wire import decode_command, decode_state  # noqa: E402
from heli_testing.lockstep_floor import GRAPHS, run_floor  # noqa: E402

FLOOR_GOAL = 0.80           # the stack reaches 80 % of the floor of its graph
RTF_GOAL = 5.0              # lockstep, no recorder: 5x real time
RTF_GOAL_RECORDER = 3.0     # lockstep with the in-process bag recorder (./heli run)
PERIOD_GOAL = 0.20          # the stack adds under 20 % to the bare timer's p99
LATENCY_GOAL_US = 1000.0


def pct(values, q):
    return float(np.percentile(values, q)) if len(values) else float('nan')


def stats_us(values_ns):
    a = np.asarray(values_ns, dtype=float) / 1e3
    return {'n': len(a), 'p50': pct(a, 50), 'p99': pct(a, 99), 'max': float(a.max()) if len(a) else float('nan')}


# ----- 1. lockstep speed against the floor of its graph -----

def _stack_once(scenario, graph, recorder, executor, domain_id):
    recording = None
    if recorder:
        recording = BagRecording(os.path.join(tempfile.mkdtemp(prefix='bench_stack_'), 'bag'), scenario,
                                 'lockstep')
    try:
        traj = run_stack(scenario, timing='lockstep', executor=executor, domain_id=domain_id, peer_clock=graph,
                         extra_nodes=recording.extra_nodes() if recording else ())
    finally:
        if recording:
            recording.close()
            shutil.rmtree(recording.path.parent, ignore_errors=True)
    if not traj.meta['completed']:
        print(f'warning: lockstep run ({graph}, recorder {recorder}) did not complete', file=sys.stderr)
    return traj.meta['steady_ticks_per_s'], traj.meta['steady_ticks_per_cpu_s']


def _floor_once(ticks, graph, recorder, executor, domain_id, transport='serialized'):
    r = run_floor(ticks, graph=graph, recorder=recorder, executor=executor, domain_id=domain_id, transport=transport)
    if not r['completed']:
        print(f'warning: floor run ({graph}, recorder {recorder}) did not complete', file=sys.stderr)
    return r['ticks_per_s'], r['ticks_per_cpu_s']


def bench_lockstep(duration, graphs, recorders, repeat, executor, domain_id):
    """{(graph, recorder): {'stack': [(wall rate, cpu rate)...], 'floor': [...], 'typed floor': [...]}}:
    the stack, its floor (the serialized transport, the stack's) and the typed floor (rclpy's message
    objects) alternated, every configuration once per round, `repeat` rounds."""
    scenario = load_scenario('paper', {'duration': duration})
    ticks = scenario.control_ticks
    rows = {(g, r): {'stack': [], 'floor': [], 'typed floor': []} for g in graphs for r in recorders}
    for round_ in range(repeat):
        for (graph, recorder), row in rows.items():
            row['stack'].append(_stack_once(scenario, graph, recorder, executor, domain_id))
            row['floor'].append(_floor_once(ticks, graph, recorder, executor, domain_id))
            row['typed floor'].append(_floor_once(ticks, graph, recorder, executor, domain_id, 'typed'))
            print(f'   round {round_ + 1}/{repeat} {graph:<9} recorder {"yes" if recorder else "no ":<4}'
                  f"stack {row['stack'][-1][0]:7.0f} ticks/s  floor {row['floor'][-1][0]:7.0f} ticks/s  "
                  f"typed floor {row['typed floor'][-1][0]:7.0f} ticks/s", file=sys.stderr, flush=True)
    return rows


def _median(pairs, column):
    return float(np.median([p[column] for p in pairs]))


def print_lockstep(rows, duration, rate, repeat, w):
    print(f'1. Lockstep speed, paper scenario, {duration:g} simulated s, events executor, medians of {repeat} '
          'alternated runs')
    print(f'   a tick: one control period, 1/{rate:g} s simulated; x real = ticks/s / {rate:g}')
    print(f'   goals: stack >= {FLOOR_GOAL:.0%} of its floor; >= {RTF_GOAL:g}x real time, '
          f'>= {RTF_GOAL_RECORDER:g}x with the recorder')
    print(f"   {'graph':<10}{'recorder':<10}{'':<7}{'ticks/s':>9}{'x real':>8}{'ticks/CPU-s':>13}{'best':>7}"
          f"{'stack/floor (wall, CPU, best CPU)':>35}   goals met")
    for (graph, recorder), row in rows.items():
        stack = (_median(row['stack'], 0), _median(row['stack'], 1), max(p[1] for p in row['stack']))
        floor = (_median(row['floor'], 0), _median(row['floor'], 1), max(p[1] for p in row['floor']))
        wall_ratio, cpu_ratio, best_ratio = stack[0] / floor[0], stack[1] / floor[1], stack[2] / floor[2]
        goal = RTF_GOAL_RECORDER if recorder else RTF_GOAL
        typed_ratio = stack[0] / _median(row['typed floor'], 0)
        met = (f"floor {'yes' if wall_ratio >= FLOOR_GOAL else 'NO'} "
               f"(typed {'yes' if typed_ratio >= FLOOR_GOAL else 'NO'}), "
               f"speed {'yes' if stack[0] / rate >= goal else 'NO'}")
        rec = 'yes' if recorder else 'no'
        print(f"   {graph:<10}{rec:<10}{'stack':<7}{stack[0]:>9.0f}{stack[0] / rate:>7.2f}x{stack[1]:>13.0f}"
              f"{stack[2]:>7.0f}{wall_ratio:>15.2f}{cpu_ratio:>7.2f}{best_ratio:>7.2f}     {met}")
        print(f"   {'':<10}{'':<10}{'floor':<7}{floor[0]:>9.0f}{floor[0] / rate:>7.2f}x{floor[1]:>13.0f}"
              f"{floor[2]:>7.0f}")
        typed = (_median(row['typed floor'], 0), _median(row['typed floor'], 1), max(p[1] for p in row['typed floor']))
        print(f"   {'':<10}{'':<10}{'typed':<7}{typed[0]:>9.0f}{typed[0] / rate:>7.2f}x{typed[1]:>13.0f}"
              f"{typed[2]:>7.0f}{stack[0] / typed[0]:>15.2f}{stack[1] / typed[1]:>7.2f}{stack[2] / typed[2]:>7.2f}"
              "     (stack/typed floor)")
    print('   (floor: the same graph in bare rclpy with the stack\'s serialized transport, no computation;')
    print('    typed: the same with rclpy\'s message objects, as plain rclpy nodes pass them)')
    print('   (best: the highest ticks/CPU-s of the rounds, the run least disturbed by other jobs)')
    print('   (ticks/CPU-s / ' + f'{rate:g}: the real-time factor the loop would have with a core of its own)')
    print('-' * w)


def profile_lockstep(duration, executor, domain_id, graph='stamps', top=25):
    scenario = load_scenario('paper', {'duration': duration})
    profiler = cProfile.Profile()
    profiler.enable()
    traj = run_stack(scenario, timing='lockstep', executor=executor, domain_id=domain_id, peer_clock=graph)
    profiler.disable()
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out).sort_stats('tottime')
    stats.print_stats(top)
    return traj.meta['real_time_factor'], out.getvalue()


# ----- per-node callback cost -----

def bench_callbacks(domain_id, calls=3000, rounds=5):
    """CPU microseconds per call of each node's lockstep callback, called directly in a loop (no
    executor; publications included, their subscriptions in the same context never taken): the
    minimum over `rounds` rounds of `calls` calls, the least disturbed by other jobs; and the same with
    the publications stubbed out, alternated round by round. {label: (us, us without publications)}.
    Every stream is signed and verified with a run key, as in the stack (the inputs are signed before the
    timing)."""
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock as ClockMsg

    from heli_bringup.stack_parameters import stack_parameters
    from heli_control.reference_node import ReferenceGeneratorNode
    from heli_control.rise_controller_node import RiseControllerNode
    from heli_msgs.msg import AttitudeReference, ServoCommand
    from heli_runtime.signing import (
        LINK_IDS,
        REFERENCE_TYPE,
        STATE_TYPE,
        CommandSigner,
        Signer,
        create_run_key,
        load_key,
    )
    from heli_sim.noise_node import SensorNoiseNode
    from heli_sim.plant_node import PlantSimulatorNode

    scenario = load_scenario('paper')
    params = stack_parameters(scenario, 'lockstep', 0.0)
    key_dir, key_file = create_run_key()
    for node in params.values():
        node['command_key_file'] = key_file
    signer = CommandSigner(load_key(key_file), link_id=7)
    state_signer = Signer(STATE_TYPE, load_key(key_file), LINK_IDS['measured_state'])
    reference_signer = Signer(REFERENCE_TYPE, load_key(key_file), LINK_IDS['reference'])
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)

    def make(cls, name):
        return cls(parameter_overrides=[Parameter(k, value=v) for k, v in params[name].items()], context=context)
    try:
        plant = make(PlantSimulatorNode, 'plant_simulator')
        noise = make(SensorNoiseNode, 'sensor_noise')
        reference = make(ReferenceGeneratorNode, 'reference_generator')
        controller = make(RiseControllerNode, 'rise_controller')
        period = timeutil.period_ns(scenario.control_rate)
        best = {}
        publishers = [pub for node in (plant, noise, reference, controller) for pub in node.publishers]
        real_publish = {pub: pub.publish for pub in publishers}

        def timed(label, fn, inputs):
            # Alternate rounds with the publications stubbed out: what the node computes besides them.
            stubbed = round_ % 2 == 1
            for pub in publishers:
                pub.publish = (lambda msg: None) if stubbed else real_publish[pub]
            started = time.process_time()
            for item in inputs:
                fn(item)
            key = (label, stubbed)
            best[key] = min(best.get(key, float('inf')), (time.process_time() - started) / len(inputs) * 1e6)

        for round_ in range(2 * rounds):
            ticks = range(round_ * calls, (round_ + 1) * calls)     # fresh stamps: no input is a repeat
            states, clocks, refs = [], [], []
            for k in ticks:
                state = AttitudeState(tick=k)
                state.header.stamp = timeutil.to_msg(k * period)
                state.eta = [0.01, 0.02, 0.03]
                states.append(state)
                clocks.append(ClockMsg(clock=timeutil.to_msg(k * period)))
                ref = AttitudeReference()
                ref.header.stamp = timeutil.to_msg(k * period)
                ref.eta_r, ref.eta_r_dot, ref.eta_r_ddot, _ = scenario.reference.evaluate(k / scenario.control_rate)
                refs.append(ref)
            # The nodes take the loop's streams serialized (heli_runtime.wire): the callbacks get bytes.
            states = [state_signer.encode(m) for m in states]
            refs = [reference_signer.encode(m) for m in refs]
            timed('sensor_noise: true state -> measurement', noise.on_true_state_data, states)
            timed('reference_generator: /clock -> reference', reference._on_clock, clocks)
            timed('rise_controller: reference + measurement -> command, state',
                  lambda pair: (controller.on_reference_data(pair[0]), controller.on_measurement_data(pair[1])),
                  list(zip(refs, states)))
            commands = []
            for i in range(calls):
                command = ServoCommand(delta_lon=-0.31, delta_lat=-0.08, delta_ped=-2.4,
                                       measurement_tick=plant.loop.control_tick + i)
                commands.append(signer.encode(command))

            def step(command):
                plant.on_command_data(command)
                if plant.loop.control_tick % 100 == 0:
                    plant.loop.plant.reset()      # a held command would crash the airframe within a second
            plant.loop.end_tick = None
            timed('plant_simulator: command -> 2 RK4 steps, /clock + state', step, commands)
        assert plant.loop.verifier.accepted == 2 * rounds * calls, plant.loop.verifier.refused
        labels = [label for label, stubbed in best if not stubbed]
        return {label: (best[(label, False)], best[(label, True)]) for label in labels}
    finally:
        rclpy.try_shutdown(context=context)
        shutil.rmtree(key_dir, ignore_errors=True)


def bench_own_work(duration, graph, repeat, executor, domain_id):
    """CPU microseconds per tick, the least of `repeat` alternated runs, of: the floor of `graph`, the
    stack, and the stack with the plant's physics steps made a no-op and command signing off (the rest of
    its own work). {label: us}."""
    from heli_sim.compiled_plant import CompiledPlant
    from heli_sim.plant import Plant

    scenario = load_scenario('paper', {'duration': duration})
    real = {cls: cls.advance for cls in (Plant, CompiledPlant)}

    def no_physics(plant, delta, steps, attitude_limit):
        plant.tick += steps
        return True

    runs = {'floor': [], 'stack': [], 'stack, no RK4 step and no signing': []}
    try:
        for _ in range(repeat):
            for label, values in runs.items():
                if label == 'floor':
                    rate = _floor_once(scenario.control_ticks, graph, False, executor, domain_id)[1]
                else:
                    bare = label != 'stack'
                    for cls, advance in real.items():
                        cls.advance = no_physics if bare else advance
                    traj = run_stack(scenario, timing='lockstep', executor=executor, domain_id=domain_id,
                                     peer_clock=graph, command_key_file='' if bare else None)
                    rate = traj.meta['steady_ticks_per_cpu_s']
                values.append(1e6 / rate)
    finally:
        for cls, advance in real.items():
            cls.advance = advance
    return {label: min(values) for label, values in runs.items()}


def print_own_work(result, graph, duration, repeat, w):
    print(f"Own work of the stack, graph {graph}, {duration:g} simulated s: CPU us per tick, least of {repeat} "
          'alternated runs')
    for label, us in result.items():
        print(f'   {us:8.0f}  {label}')
    print(f"   {result['stack'] - result['floor']:8.0f}  the stack's own work (stack - floor), of which "
          f"{result['stack'] - result['stack, no RK4 step and no signing']:.0f} the RK4 steps and the signing")
    print('-' * w)


def print_callbacks(best, w):
    print('Per-node lockstep callback, called directly (no executor), CPU us per call, minimum of 5 rounds;')
    print('   beside it the same without its publications (rounds with publish() stubbed): its own work')
    for label, (us, own) in best.items():
        print(f'   {us:8.1f} {own:8.1f}  {label}')
    print(f"   {sum(v[0] for v in best.values()):8.1f} {sum(v[1] for v in best.values()):8.1f}  total per tick")
    print('-' * w)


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

        def timed_noise_publish(data):
            msg = decode_state(data)     # the nodes publish the loop's streams serialized
            self.meas_pub.setdefault((msg.tick, timeutil.from_msg(msg.header.stamp)), time.perf_counter_ns())
            noise_publish(data)
        stack.noise.pub.publish = timed_noise_publish

        command_publish = stack.controller.command_pub.publish

        def timed_command_publish(data):
            command_publish(data)
            msg = decode_command(data)
            key = (msg.measurement_tick, timeutil.from_msg(msg.measurement_stamp))
            self.cmd_pub.setdefault(key, time.perf_counter_ns())
        stack.controller.command_pub.publish = timed_command_publish
        stack.controller.loop.command_listeners.append(
            lambda command, meas, ref: self.tick_ns.append(timeutil.from_msg(command.header.stamp)))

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
        plant_ticks = stack.plant.loop.control_tick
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
    parser = argparse.ArgumentParser(prog='heli bench stack', description=__doc__.split('\n\n')[0])
    parser.add_argument('--lockstep-duration', type=float, default=10.0, help='simulated s per lockstep run')
    parser.add_argument('--repeat', type=int, default=3, help='alternated rounds of stack and floor runs')
    parser.add_argument('--graphs', default=','.join(GRAPHS), help=f"lockstep graphs: {', '.join(GRAPHS)}")
    parser.add_argument('--recorder', choices=('both', 'no', 'yes'), default='both',
                        help='lockstep runs without, with, or both without and with the bag recorder')
    parser.add_argument('--realtime-seconds', type=float, default=10.0, help='wall s per real-time run')
    parser.add_argument('--executors', default='single,events',
                        help='comma-separated executors of the real-time and latency sections: single, events')
    parser.add_argument('--sections', default='lockstep,callbacks,realtime',
                        help='comma-separated: lockstep (section 1), callbacks (per-node callback cost), '
                        'own_work (the stack against its floor with and without the RK4 steps and the '
                        'signing, graph: the first of --graphs; not in the default), realtime (sections 2 and 3)')
    parser.add_argument('--profile', action='store_true', help='cProfile one lockstep run (events executor)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: 201 + pid %% 30, away from the test sessions)')
    args = parser.parse_args(argv)
    executors = _choices('executors', args.executors, ('single', 'events'))
    graphs = _choices('graphs', args.graphs, tuple(GRAPHS))
    sections = _choices('sections', args.sections, ('lockstep', 'callbacks', 'own_work', 'realtime'))
    recorders = {'both': (False, True), 'no': (False,), 'yes': (True,)}[args.recorder]
    if args.repeat < 1:
        parser.error(f'--repeat: expected at least 1, got {args.repeat}')
    domain_id = args.domain_id if args.domain_id is not None else 201 + os.getpid() % 30
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    import logging
    logging.getLogger().setLevel(logging.WARNING)
    rclpy.logging.set_logger_level('', rclpy.logging.LoggingSeverity.WARN)

    load = os.getloadavg()
    print(f'bench_stack: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, '
          f'ROS_DOMAIN_ID {domain_id}, rclpy {_rclpy_version()}')

    if 'lockstep' in sections:
        lock = bench_lockstep(args.lockstep_duration, graphs, recorders, args.repeat, 'events', domain_id)
    if 'callbacks' in sections:
        callbacks = bench_callbacks(domain_id)
    if 'own_work' in sections:
        own = bench_own_work(args.lockstep_duration, graphs[0], args.repeat, 'events', domain_id)
    if 'realtime' in sections:
        rt = {kind: bench_realtime(args.realtime_seconds, kind, domain_id) for kind in executors}
        lock_latency = {kind: bench_lockstep_latency(2.0, kind, domain_id) for kind in executors}

    w = 98
    print('=' * w)
    if 'lockstep' in sections:
        print_lockstep(lock, args.lockstep_duration, load_scenario('paper').control_rate, args.repeat, w)
    if 'callbacks' in sections:
        print_callbacks(callbacks, w)
    if 'own_work' in sections:
        print_own_work(own, graphs[0], args.lockstep_duration, args.repeat, w)
    if 'realtime' in sections:
        print_realtime(rt, lock_latency, executors, args.realtime_seconds, w)
    print('=' * w)

    if args.profile:
        factor, text = profile_lockstep(args.lockstep_duration, 'events', domain_id, graphs[0])
        print(f'cProfile of one lockstep run, graph {graphs[0]}, events executor ({factor:.2f}x real time under '
              'the profiler):')
        print(text)
    return 0


def _choices(option, text, allowed):
    values = [v.strip() for v in text.split(',') if v.strip()]
    bad = [v for v in values if v not in allowed]
    if bad or not values:
        sys.exit(f"bench_stack: --{option}: expected a comma-separated list of {', '.join(allowed)}, got {text!r}")
    return values


def print_realtime(rt, lock_latency, executors, seconds, w):
    print(f'2. Real time, one process, {seconds:g} s: |period error| of 500 Hz ticks, us '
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


def _rclpy_version():
    try:
        from importlib.metadata import version
        return version('ros-jazzy-rclpy')
    except Exception:
        return 'unknown'


if __name__ == '__main__':
    sys.exit(main())
