"""The one-process harness: the four nodes of the stack on one executor, running a scenario.

`run_stack` builds the plant simulator, the sensor-noise injection, the reference generator and the RISE
controller from a scenario (heli_bringup.stack_parameters), spins them on a single executor in their own
rclpy context and DDS domain, and returns the run as a Trajectory: the same form the offline simulation
gives, so that metrics, figures and comparisons are computed by one code path.
"""

import gc
import os
import shutil
import signal
import threading
import time

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.task import Future

from heli_control.reference_node import ReferenceGeneratorNode
from heli_control.rise_controller_node import RiseControllerNode
from heli_offline.trajectory import Trajectory
from heli_runtime.namespaces import check_namespace
from heli_runtime.node_main import make_executor, middleware_defaults
from heli_runtime.signing import create_run_key
from heli_sim.noise_node import SensorNoiseNode
from heli_sim.plant_node import PlantSimulatorNode

from heli_bringup.stack_parameters import READERS, stack_parameters
from heli_bringup.vehicles import remappings

EXECUTORS = ('single', 'events')


def _overrides(values):
    return [Parameter(name, value=value) for name, value in values.items()]


class Stack:
    """The four nodes in one context; `nodes` in start order. Use as a context manager.

    The controller signs its servo commands and the plant verifies them with a key made for this run
    (`command_key_file`: None, the default, makes one; '' runs unauthenticated, the plant's command_auth
off; a path uses that file).
    `peer_clock` (lockstep): 'stamps', the plant's peers on system time, taking time from the stamps
    they answer, or 'sim_time', their clocks following /clock (heli_bringup.stack_parameters).
    `stream_reliability`: every node's QoS reliability of the data streams (heli_runtime.topics).
    `namespace`: the four nodes under it, with the vehicle's own /clock (heli_bringup.vehicles), so that
    several stacks fly side by side on one domain; the extra nodes stay where their factories put them.
    An extra node with an `attach_stack` method is called with the stack once the four nodes exist, before
    anything is published: its way to the nodes' in-process observers (the live server's streams)."""

    def __init__(self, scenario, timing='lockstep', executor='events', domain_id=None, duration=None,
                 extra_nodes=(), command_key_file=None, peer_clock='stamps', stream_reliability='reliable',
                 namespace=''):
        namespace = check_namespace(namespace)
        self.scenario = scenario
        self.timing = timing
        self.interrupted = False         # SIGINT ended spin_until_done
        self._key_dir = None
        if command_key_file is None:
            self._key_dir, command_key_file = create_run_key()
        self.command_key_file = command_key_file
        middleware_defaults()
        self.context = Context()
        if domain_id is None:
            domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0'))
        rclpy.init(context=self.context, domain_id=domain_id)
        params = stack_parameters(scenario, timing, duration, peer_clock)
        for node in params.values():     # every writer signs, every reader verifies, with one key
            node['command_key_file'] = command_key_file
        if not command_key_file:     # the caller's explicit opt-out
            for node in READERS:
                params[node]['command_auth'] = 'off'
        for node in params.values():
            node['stream_reliability'] = stream_reliability
        kw = {'context': self.context}
        if namespace:
            clock_remaps = [arg for old, new in remappings(namespace) for arg in ('-r', f'{old}:={new}')]
            kw.update(namespace=namespace, cli_args=['--ros-args', *clock_remaps])
        # Extra nodes (the recorder) first: their subscriptions then see the stack's parameter
        # declarations on /parameter_events, which a later joiner misses (the topic is volatile).
        self.extra_nodes = []
        try:
            self.extra_nodes = [factory(self.context) for factory in extra_nodes]
            self.plant = PlantSimulatorNode(parameter_overrides=_overrides(params['plant_simulator']), **kw)
            self.noise = SensorNoiseNode(parameter_overrides=_overrides(params['sensor_noise']), **kw)
            self.reference = ReferenceGeneratorNode(
                parameter_overrides=_overrides(params['reference_generator']), **kw)
            self.controller = RiseControllerNode(parameter_overrides=_overrides(params['rise_controller']), **kw)
            self.nodes = [self.plant, self.noise, self.reference, self.controller]
            for node in self.extra_nodes:
                if hasattr(node, 'attach_stack'):
                    node.attach_stack(self)
        except Exception:
            for node in self.extra_nodes:
                node.destroy_node()
            rclpy.try_shutdown(context=self.context)
            self._remove_key()
            raise
        self.executor = make_executor(executor, self.context)
        for node in self.nodes + self.extra_nodes:
            self.executor.add_node(node)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        # Our own list: executor.shutdown() empties the executor's.
        self.executor.shutdown()
        for node in self.extra_nodes + self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._remove_key()

    def _remove_key(self):
        if self._key_dir is not None:
            shutil.rmtree(self._key_dir, ignore_errors=True)
            self._key_dir = None

    def wait_for_graph(self, timeout=10.0):
        """Spin until every stack publisher is matched with the subscriptions of its topic in this
        process, the extra nodes' included (DDS discovery inside the process): tick 0 published before
        that would go unanswered until the plant's retransmit period. False on timeout (the retransmit
        then starts the loop anyway)."""
        wanted = {}
        for node in self.nodes + self.extra_nodes:
            for sub in node.subscriptions:
                wanted[sub.topic_name] = wanted.get(sub.topic_name, 0) + 1
        publishers = [(pub, wanted[pub.topic_name]) for node in self.nodes for pub in node.publishers
                      if pub.topic_name in wanted and pub.topic_name != '/parameter_events']
        deadline = time.monotonic() + timeout
        while any(pub.get_subscription_count() < n for pub, n in publishers) and not self.interrupted:
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_until_done(self, wall_timeout):
        """Spin until the plant's run ends (True), `wall_timeout` passes or SIGINT (Ctrl-C) comes (False; then
        `interrupted` is set). SIGINT ends the spin, not the process: what was flown is kept, so the caller
        writes its outputs and closes its bag as after a run that ended early."""
        done = Future()
        self.plant.done_listeners.append(lambda: done.done() or done.set_result(True))
        self.interrupted = False

        def on_sigint(signum, frame):
            self.interrupted = True
            if not done.done():
                done.set_result(False)
        if threading.current_thread() is threading.main_thread():
            previous = signal.signal(signal.SIGINT, on_sigint)
        else:
            previous = None      # signals reach the main thread only: its caller handles them
        try:
            if self.timing == 'lockstep':
                self.wait_for_graph(min(10.0, wall_timeout))
            if not self.interrupted:
                self.plant.start()
                self.executor.spin_until_future_complete(done, timeout_sec=wall_timeout)
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
        return done.done() and done.result()


class SteadyRate:
    """Ticks per wall second, and per CPU second of this process (every thread, DDS's included), between
    tick `warmup` and the last tick: the loop's steady rate, without the start-up (discovery, first
    deliveries) that a whole-run figure would include. On a shared machine the wall rate follows the
    CPU share the process gets; the CPU rate is the cost of a tick, much steadier under load."""

    def __init__(self, warmup):
        self.warmup = warmup
        self.first = None
        self.last = None

    def __call__(self, tick):
        if tick == self.warmup and self.first is None:
            self.first = (tick, time.perf_counter(), time.process_time())
        self.last = (tick, time.perf_counter(), time.process_time())

    def ticks_per_s(self):
        return self._rate(1)

    def ticks_per_cpu_s(self):
        return self._rate(2)

    def _rate(self, column):
        if self.first is None or self.last[0] <= self.first[0]:
            return float('nan')
        return (self.last[0] - self.first[0]) / (self.last[column] - self.first[column])


class TrajectoryCollector:
    """Samples the loop at each control tick, in process: true state (from the plant node), the
    measurement and reference the controller used, and the command it computed."""

    def __init__(self, stack, capacity):
        self.plant = stack.plant
        self.rows = []
        stack.controller.loop.command_listeners.append(self._on_step)

    def _on_step(self, command, meas, ref):
        # The plant's state is a tuple (a new one per step); the measurement and reference arrays belong
        # to messages the executor delivered, never refilled, so they are kept as they are. The command
        # message is refilled at every step: its values are copied.
        stamp = command.header.stamp
        self.rows.append((stamp.sec + stamp.nanosec * 1e-9, self.plant.loop.plant.x, meas.eta, meas.eta_dot,
                          ref.eta_r, (command.delta_lon, command.delta_lat, command.delta_ped)))

    def trajectory(self, meta):
        if not self.rows:
            z = np.zeros((0, 3))
            return Trajectory(t=np.zeros(0), eta=z, eta_dot=z, eta_r=z, delta=z, meta=meta)
        t = np.array([r[0] for r in self.rows])
        x = np.array([r[1] for r in self.rows])
        return Trajectory(t=t, eta=x[:, :3], eta_dot=x[:, 3:], eta_r=np.array([r[4] for r in self.rows]),
                          delta=np.array([r[5] for r in self.rows]),
                          eta_measured=np.array([r[2] for r in self.rows]),
                          eta_dot_measured=np.array([r[3] for r in self.rows]),
                          divergence_time=self.plant.loop.crash_time, meta=meta)


def run_stack(scenario, timing='lockstep', executor='events', domain_id=None, wall_timeout=None,
              duration=None, extra_nodes=(), command_key_file=None, progress=None, progress_period=0.5,
              peer_clock='stamps', stream_reliability='reliable', namespace=''):
    """Run `scenario` through the ROS 2 stack in this process; returns a Trajectory.

    lockstep runs until the plant has simulated the scenario's duration (or crashed); realtime runs for
    the duration in wall-clock seconds. `wall_timeout` bounds the wall time either way. `progress`, if
    given, is called with the simulated seconds so far every `progress_period` s of wall time (a steady
    clock timer on the plant node: nothing is added to the per-tick path), and once more when the run ends,
    so a run shorter than one period still reports where it ended. `namespace`: see Stack.
    """
    sim_duration = scenario.duration if duration is None else duration
    if wall_timeout is None:
        wall_timeout = max(60.0, 3.0 * sim_duration) if timing == 'lockstep' else sim_duration + 10.0
    with Stack(scenario, timing, executor, domain_id, sim_duration, extra_nodes, command_key_file,
               peer_clock, stream_reliability, namespace) as stack:
        collector = TrajectoryCollector(stack, int(sim_duration * scenario.control_rate) + 1)
        if progress is not None:
            plant = stack.plant
            plant.create_timer(progress_period, lambda: progress(plant.loop.control_tick / scenario.control_rate),
                               clock=Clock(clock_type=ClockType.STEADY_TIME))
        steady = SteadyRate(min(200, int(sim_duration * scenario.control_rate) // 2))
        stack.plant.state_listeners.append(lambda msg: steady(msg.tick))
        # Everything made so far (the nodes, rclpy, numba, the bag writer) moves to the collector's permanent
        # generation for the flight: its full collections then scan only what the flight allocates (two of
        # them in a 20 s lockstep flight took about 90 ms each, 7 % of the run, scanning the whole heap).
        gc.freeze()
        started = time.perf_counter()
        try:
            completed = stack.spin_until_done(wall_timeout)
        finally:
            wall = time.perf_counter() - started
            gc.unfreeze()
        if progress is not None:
            progress(stack.plant.loop.control_tick / scenario.control_rate)
        meta = {'source': f'ros2-{timing}', 'executor': executor, 'wall_time_s': wall, 'completed': completed,
                'plant_ticks': stack.plant.loop.control_tick,
                'refused_inputs': dict(stack.controller.loop.refused_inputs),
                'refused_commands': stack.plant.loop.refused_commands,
                'refused_unauthenticated_commands': (dict(stack.plant.loop.verifier.refused)
                                                     if stack.plant.loop.verifier else None),
                # Time inside every signer and verifier of the four streams (what the nodes report on
                # /diagnostics), s.
                'command_auth_s': sum([stack.controller.signing_ns, stack.plant.loop.verifying_ns,
                                       stack.controller.auth.verifying_ns, stack.noise.guard.verifying_ns]
                                      + [signer.signing_ns for signer in (stack.plant.signer, stack.noise.loop.signer,
                                                                          stack.reference.signer) if signer]) * 1e-9,
                'steady_ticks_per_s': steady.ticks_per_s(), 'steady_ticks_per_cpu_s': steady.ticks_per_cpu_s(),
                'interrupted': stack.interrupted}
        traj = collector.trajectory(meta)
    if timing == 'realtime' and len(traj.t):
        traj.meta['clock_start_s'] = float(traj.t[0])
        traj.t = traj.t - traj.t[0]   # stamps are clock times; figures and windows want time since start
    # Ticks whose command the plant applied: every completed tick, plus the one it crashed in (as offline).
    applied = stack.plant.loop.control_tick + (1 if stack.plant.loop.crashed else 0)
    if timing == 'lockstep' and len(traj.t) > applied:
        # The controller also answers the final published state; the run ends before it is applied.
        traj = traj.window(end=traj.t[applied - 1]) if applied else traj
    simulated = len(traj.t) / scenario.control_rate
    traj.meta['real_time_factor'] = simulated / wall if wall > 0 else None
    return traj
