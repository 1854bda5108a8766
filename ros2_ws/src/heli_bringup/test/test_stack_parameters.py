"""Run-time parameters, the reset service, parameter descriptors, use_sim_time and bad input, in one
process.

Most tests drive a lockstep RiseControllerNode from a test node that plays the plant, the noise and the
reference: it publishes the measurement and the reference of tick k and waits for the controller's state
of tick k, so "the next tick" is exact. Every test has a DDS domain of its own (`ros_domain_id`).
"""

import math
import re
import time

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from std_srvs.srv import Trigger

from heli_control.laws.rise.law import RiseController
from heli_control.reference_node import ReferenceGeneratorNode
from heli_control.rise_controller_node import RiseControllerNode
from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_offline.scenario import load_scenario
from heli_runtime import timeutil
from heli_runtime.param_schema import rclpy_builtin
from heli_runtime.topics import (
    CLOCK,
    CLOCK_QOS,
    CONTROLLER_STATE,
    MEASURED_STATE,
    REFERENCE,
    SERVO_COMMAND,
    STREAM_QOS,
    TRUE_STATE,
)
from heli_sim.noise_node import SensorNoiseNode
from heli_sim.plant_node import PlantSimulatorNode

from heli_bringup.harness import Stack
from heli_bringup.stack_parameters import stack_parameters

PERIOD_NS = 2_000_000          # 500 Hz
DEFAULT_K = [2.8, 1.3, 4.75]
DEFAULT_BETA = [3.6, 1.5, 4.2]
DEFAULT_ALPHA = [1.0, 1.0, 1.0]
DEFAULT_D = [1.0, -1.0, -1.0]
# Parameters rclpy itself declares on every node (not the project's).


def _overrides(values):
    return [Parameter(name, value=value) for name, value in values.items()]


def _spin_until(executor, predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def _spin_for(executor, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


class ControllerRig:
    """A lockstep RiseControllerNode and a driver node in one context and domain."""

    def __init__(self, domain_id):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        params = {**stack_parameters(load_scenario('paper'), 'lockstep')['rise_controller'], 'command_auth': 'off'}
        self.controller = RiseControllerNode(parameter_overrides=_overrides(params), context=self.context)
        self.driver = Node('test_driver', context=self.context)
        self.meas_pub = self.driver.create_publisher(AttitudeState, MEASURED_STATE, STREAM_QOS)
        self.ref_pub = self.driver.create_publisher(AttitudeReference, REFERENCE, STREAM_QOS)
        self.commands, self.states = [], []
        self.driver.create_subscription(ServoCommand, SERVO_COMMAND, self.commands.append, 1000)
        self.driver.create_subscription(RiseControllerState, CONTROLLER_STATE, self.states.append, 1000)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.controller)
        self.executor.add_node(self.driver)
        matched = _spin_until(self.executor, lambda: (
            self.meas_pub.get_subscription_count() >= 1 and self.ref_pub.get_subscription_count() >= 1
            and self.controller.command_pub.get_subscription_count() >= 1
            and self.controller.state_pub.get_subscription_count() >= 1), timeout=10.0)
        assert matched, 'the driver and the controller did not discover each other'

    def close(self):
        self.executor.shutdown()
        self.controller.destroy_node()
        self.driver.destroy_node()
        rclpy.try_shutdown(context=self.context)

    @staticmethod
    def reference(k, eta_r=(0.01, -0.02, 0.03), eta_r_dot=(0.0, 0.0, 0.0), stamp_ns=None):
        msg = AttitudeReference()
        msg.header.stamp = timeutil.to_msg(k * PERIOD_NS if stamp_ns is None else stamp_ns)
        msg.eta_r, msg.eta_r_dot, msg.eta_r_ddot = list(eta_r), list(eta_r_dot), [0.0, 0.0, 0.0]
        return msg

    @staticmethod
    def measurement(k, eta=(0.0, 0.0, 0.0), eta_dot=(0.0, 0.0, 0.0), stamp_ns=None):
        msg = AttitudeState()
        msg.header.stamp = timeutil.to_msg(k * PERIOD_NS if stamp_ns is None else stamp_ns)
        msg.header.frame_id = 'world'
        msg.eta, msg.eta_dot, msg.tick = list(eta), list(eta_dot), k
        return msg

    def tick(self, k, **kw):
        """Publish the reference and the measurement of tick k; return the controller's state of it."""
        stamp = timeutil.to_msg(k * PERIOD_NS)
        self.ref_pub.publish(self.reference(k, **{n: v for n, v in kw.items() if n.startswith('eta_r')}))
        self.meas_pub.publish(self.measurement(k, **{n: v for n, v in kw.items() if not n.startswith('eta_r')}))
        got = _spin_until(self.executor, lambda: any(s.header.stamp == stamp for s in self.states)
                          and any(c.measurement_tick == k and c.header.stamp == stamp for c in self.commands))
        assert got, f'no controller state/command for tick {k}'
        return [s for s in self.states if s.header.stamp == stamp][-1]

    def run(self, ticks, **kw):
        return [self.tick(k, **kw) for k in ticks]


@pytest.fixture
def rig(ros_domain_id):
    r = ControllerRig(ros_domain_id)
    yield r
    r.close()


def _gains(state):
    return {'k': list(state.k), 'beta': list(state.beta), 'alpha': list(state.alpha), 'd': list(state.d)}


def _constant_input_delta(k_old, k_new, change, eta, eta_r, ticks, period=PERIOD_NS * 1e-9):
    """delta_k of the RISE law (docs/model.md) for a constant measurement `eta` (rates zero) and a constant
    reference `eta_r` (rates zero), K going from `k_old` to `k_new` at tick `change`, written out in closed
    form rather than taken from the controller: e1 = e2 = eta_r - eta at every tick, so e2 - e2(t0) = 0,
    the forward-Euler integrals are I_k = k T e2 and Pi_k = k T beta sgn(e2), and before the change
    delta_k = D K_old alpha I_k + D Pi_k. The change is bumpless: at tick c = `change` Pi takes the value
    for which the new K gives the old command, Pi_c + (K_old - K_new) alpha I_c, and integrates on from
    there, so delta_k = D K_new alpha I_k + D (Pi_k + (K_old - K_new) alpha I_c) from tick c on."""
    e2 = np.array(eta_r) - np.array(eta)
    d, alpha, beta = np.array(DEFAULT_D), np.array(DEFAULT_ALPHA), np.array(DEFAULT_BETA)
    k_old, k_new = np.array(k_old), np.array(k_new)
    out = []
    for k in ticks:
        integral, pi = k * period * e2, k * period * beta * np.sign(e2)
        if k < change:
            out.append(d * (k_old * alpha * integral) + d * pi)
        else:
            shift = (k_old - k_new) * alpha * (change * period * e2)
            out.append(d * (k_new * alpha * integral) + d * (pi + shift))
    return out


# ----- gain changes at run time -----

def test_gain_change_takes_effect_at_the_next_tick(rig):
    eta, eta_r = (0.001, 0.002, -0.001), (0.01, -0.02, 0.03)
    before = rig.run(range(5), eta=eta)
    assert all(_gains(s) == {'k': DEFAULT_K, 'beta': DEFAULT_BETA, 'alpha': DEFAULT_ALPHA, 'd': DEFAULT_D}
               for s in before)
    new_k = [5.0, 2.0, 6.5]
    result, = rig.controller.set_parameters([Parameter('k', value=new_k)])
    assert result.successful, result.reason
    assert list(rig.controller.get_parameter('k').value) == new_k
    assert list(before[-1].k) == DEFAULT_K           # the tick before: the old K
    after = rig.run(range(5, 8), eta=eta)
    for s in after:                                   # from the next tick on: the new K, nothing else changed
        assert _gains(s) == {'k': new_k, 'beta': DEFAULT_BETA, 'alpha': DEFAULT_ALPHA, 'd': DEFAULT_D}
    # The commands the controller published (and the deltas it reports) are the law's, with the old K up
    # to tick 4 and the new K from tick 5 on, on integrators that went on across the change, the change
    # moving no servo at tick 5.
    expected = _constant_input_delta(DEFAULT_K, new_k, 5, eta, eta_r, range(8))
    commands = {c.measurement_tick: (c.delta_lon, c.delta_lat, c.delta_ped) for c in rig.commands}
    for s, want in zip(before + after, expected):
        np.testing.assert_allclose(commands[s.tick], want, rtol=1e-12, atol=1e-15, err_msg=f'command of tick {s.tick}')
        np.testing.assert_allclose(s.delta, want, rtol=1e-12, atol=1e-15, err_msg=f'rise_state.delta of tick {s.tick}')
    assert abs(commands[7][2]) > 1e-4, 'the check needs a command away from zero'
    old_law_at_5 = _constant_input_delta(DEFAULT_K, DEFAULT_K, 99, eta, eta_r, [5])[0]
    np.testing.assert_allclose(commands[5], old_law_at_5, rtol=1e-12, atol=1e-15)   # bumpless
    # A gain change is not a reset: the tick count and the integrators go on.
    assert [s.tick for s in before + after] == list(range(8))
    assert after[0].t0 == before[0].t0
    assert list(after[0].e2_initial) == list(before[0].e2_initial)


def test_gain_change_in_the_running_lockstep_loop(ros_domain_id):
    """Inside the full lockstep stack: K set at tick 100 is in the state of tick 101 and every one after."""
    scenario = load_scenario('paper', {'duration': 0.4})
    new_k = [3.0, 1.5, 5.0]
    states, results = [], []

    def on_step(command, state, meas, ref):
        states.append((state.tick, list(state.k), (command.delta_lon, command.delta_lat, command.delta_ped),
                       tuple(meas.eta), tuple(meas.eta_dot), tuple(ref.eta_r), tuple(ref.eta_r_dot)))
        if state.tick == 100:
            results.extend(stack.controller.set_parameters([Parameter('k', value=new_k)]))

    with Stack(scenario, 'lockstep', 'events', ros_domain_id, scenario.duration) as stack:
        stack.controller.step_listeners.append(on_step)
        assert stack.spin_until_done(60.0)
    assert len(results) == 1 and results[0].successful, results
    assert [s[0] for s in states[:200]] == list(range(200))
    assert all(s[1] == DEFAULT_K for s in states if s[0] <= 100)
    assert all(s[1] == new_k for s in states if s[0] >= 101)
    # The commands of the loop, recomputed by a RiseController of its own fed the same measurements and
    # references and given the new K before tick 101: equal to rounding, so the change kept the integrators.
    law = RiseController(scenario.gains, scenario.control_period)
    for tick, _, command, eta, eta_dot, eta_r, eta_r_dot in states:
        if tick == 101:
            law.set_gains(scenario.gains.replace(k=new_k))
        want = law.step(tick * scenario.control_period, eta, eta_dot, eta_r, eta_r_dot).delta
        np.testing.assert_allclose(command, want, rtol=0, atol=1e-12, err_msg=f'tick {tick}')
    assert max(abs(s[2][0] - states[100][2][0]) for s in states[101:110]) > 1e-6, 'delta_lon did not move'


def test_gain_change_through_the_parameter_service(rig):
    """An external client (another node) sets K through ~/set_parameters."""
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(rig.driver, 'rise_controller')
    assert _spin_until(rig.executor, client.services_are_ready, timeout=10.0), 'parameter services not found'
    rig.run(range(3))
    new_k = [4.0, 2.5, 3.0]
    future = client.set_parameters([Parameter('k', value=new_k)])
    assert _spin_until(rig.executor, future.done)
    response = future.result()
    assert response.results[0].successful, response.results[0].reason
    s3, s4 = rig.run(range(3, 5))
    assert list(s3.k) == new_k and list(s4.k) == new_k
    assert list(rig.states[2].k) == DEFAULT_K
    # An invalid value through the service: refused with the reason, nothing changes.
    future = client.set_parameters([Parameter('alpha', value=[0.4, 1.0, 1.0])])
    assert _spin_until(rig.executor, future.done)
    result = future.result().results[0]
    assert not result.successful
    assert 'alpha' in result.reason and '0.4' in result.reason, result.reason
    s5 = rig.tick(5)
    assert list(s5.alpha) == DEFAULT_ALPHA and list(s5.k) == new_k
    # The client also reads back the values.
    future = client.get_parameters(['k', 'alpha'])
    assert _spin_until(rig.executor, future.done)
    values = future.result().values
    assert list(values[0].double_array_value) == new_k and list(values[1].double_array_value) == DEFAULT_ALPHA


INVALID = [
    # (parameter, value, the whole reason: the parameter, the rule, the value refused; README's form
    # "alpha[1]: must be >= 0.5, got 0.4")
    ('alpha', [0.4, 1.0, 1.0], r'alpha\[0\]: must be >= 0\.5, got 0\.4'),
    ('k', [-1.0, 1.3, 4.75], r'k\[0\]: must be > 0, got -1\.0'),
    ('d', [0.5, -1.0, -1.0], r'd\[0\]: expected one of -1\.0, 1\.0, got 0\.5'),
    ('k', [1.0, 2.0], r'k: expected a list of 3 numbers, got \[1\.0, 2\.0\]'),
    ('beta', [3.6, float('nan'), 4.2], r'beta\[1\]: expected a finite number, got nan'),
    ('k', [float('inf'), 1.3, 4.75], r'k\[0\]: expected a finite number, got inf'),
]


@pytest.mark.parametrize('name,value,reason', INVALID,
                         ids=['alpha_0.4', 'k_negative', 'd_0.5', 'k_length_2', 'beta_nan', 'k_inf'])
def test_invalid_gain_is_refused_and_changes_nothing(rig, name, value, reason):
    rig.run(range(3))
    result, = rig.controller.set_parameters([Parameter(name, value=value)])
    assert not result.successful
    assert re.fullmatch(reason, result.reason), f'reason {result.reason!r}, expected {reason!r}'
    params = {n: list(rig.controller.get_parameter(n).value) for n in ('k', 'beta', 'alpha', 'd')}
    assert params == {'k': DEFAULT_K, 'beta': DEFAULT_BETA, 'alpha': DEFAULT_ALPHA, 'd': DEFAULT_D}
    s3 = rig.tick(3)
    assert _gains(s3) == params
    assert s3.tick == 3


def test_atomic_change_of_k_and_beta_takes_effect_together(rig):
    rig.run(range(2))
    new = {'k': [2.0, 2.0, 2.0], 'beta': [1.0, 1.0, 1.0]}
    result = rig.controller.set_parameters_atomically([Parameter(n, value=v) for n, v in new.items()])
    assert result.successful, result.reason
    s2 = rig.tick(2)
    assert list(s2.k) == new['k'] and list(s2.beta) == new['beta']
    assert list(rig.states[1].k) == DEFAULT_K and list(rig.states[1].beta) == DEFAULT_BETA
    # Non-atomic set of two parameters between two ticks: both in the same (next) tick as well.
    newer = {'k': [3.0, 3.0, 3.0], 'beta': [0.5, 0.5, 0.5]}
    results = rig.controller.set_parameters([Parameter(n, value=v) for n, v in newer.items()])
    assert all(r.successful for r in results)
    s3 = rig.tick(3)
    assert list(s3.k) == newer['k'] and list(s3.beta) == newer['beta']


def test_atomic_change_with_one_invalid_value_changes_nothing(rig):
    rig.run(range(2))
    result = rig.controller.set_parameters_atomically([Parameter('k', value=[9.0, 9.0, 9.0]),
                                                       Parameter('alpha', value=[1.0, 0.1, 1.0])])
    assert not result.successful
    assert 'alpha[1]' in result.reason and '0.1' in result.reason, result.reason
    assert list(rig.controller.get_parameter('k').value) == DEFAULT_K
    s2 = rig.tick(2)
    assert list(s2.k) == DEFAULT_K and list(s2.alpha) == DEFAULT_ALPHA


def test_read_only_parameter_cannot_change(rig):
    result, = rig.controller.set_parameters([Parameter('rate', value=100.0)])
    assert not result.successful
    # README's wording: the parameter, the rule, the value refused.
    assert result.reason == 'rate: fixed at start-up (restart the node to change it); refused 100.0', result.reason
    assert rig.controller.get_parameter('rate').value == 500.0


def test_out_of_range_parameter_at_run_time_names_it_the_range_and_the_value(rig):
    result, = rig.controller.set_parameters([Parameter('input_timeout', value=-1.0)])
    assert not result.successful
    reason = result.reason
    assert 'input_timeout' in reason and '-1.0' in reason and '0.001' in reason and '60.0' in reason, reason
    assert rig.controller.get_parameter('input_timeout').value == 0.25


@pytest.mark.parametrize('package,executable,argument,line', [
    ('heli_control', 'rise_controller', 'alpha:=[1.0,0.4,1.0]', r'.*alpha\[1\]: must be >= 0\.5, got 0\.4'),
    ('heli_sim', 'plant_simulator', 'state_rate:=300.0',
     r'.*physics_rate \(1000\) must be an integer multiple of state_rate \(300\)'),
], ids=['controller_alpha', 'plant_rates'])
def test_start_up_refusal_is_one_line_naming_the_parameter_rule_and_value(ros_domain_id, package, executable,
                                                                          argument, line):
    import subprocess

    from ament_index_python.packages import get_package_prefix
    exe = f'{get_package_prefix(package)}/lib/{package}/{executable}'
    done = subprocess.run([exe, '--ros-args', '-p', argument], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, (done.returncode, done.stderr)
    errors = [t for t in done.stderr.splitlines() if not t.startswith('[INFO]')]
    assert len(errors) == 1 and re.fullmatch(line, errors[0]), done.stderr
    assert 'Traceback' not in done.stderr


# ----- reset service -----

def test_reset_service_restarts_t0(rig):
    before = rig.run(range(6), eta=(0.002, -0.001, 0.003), eta_dot=(0.01, 0.0, -0.01))
    assert before[-1].tick == 5 and before[-1].t0 == timeutil.to_msg(0)
    assert any(v != 0.0 for v in before[-1].integral_e2)
    client = rig.driver.create_client(Trigger, 'rise_controller/reset')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert _spin_until(rig.executor, future.done)
    assert future.result().success, future.result().message
    after = rig.run(range(6, 9), eta=(0.002, -0.001, 0.003), eta_dot=(0.01, 0.0, -0.01))
    first = after[0]
    assert first.tick == 0
    assert first.t0 == first.header.stamp == timeutil.to_msg(6 * PERIOD_NS)
    assert list(first.e2_initial) == list(first.e2)
    # Bumpless: e2 - e2(t0) = 0 and I = 0, and Pi(t0) = D * the command in force, so the first command
    # after the reset equals the last one before it.
    assert list(first.integral_e2) == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(first.pi, np.array(first.d) * np.array(before[-1].delta), rtol=0, atol=1e-15)
    np.testing.assert_allclose(first.delta, before[-1].delta, rtol=0, atol=1e-15)
    assert any(v != 0.0 for v in before[-1].delta)
    assert [s.tick for s in after] == [0, 1, 2]
    assert all(s.t0 == first.t0 for s in after)


# ----- descriptors -----

NODE_CLASSES = (PlantSimulatorNode, SensorNoiseNode, ReferenceGeneratorNode, RiseControllerNode)
# A reader's opt-out of stream authentication: the drivers of these tests publish unsigned samples.
OPT_OUT = Parameter('command_auth', value='off')
NUMERIC = {ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE}
NUMERIC_ARRAYS = {ParameterType.PARAMETER_INTEGER_ARRAY, ParameterType.PARAMETER_DOUBLE_ARRAY}


@pytest.fixture
def context(ros_domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('node_class', NODE_CLASSES, ids=lambda c: c.__name__)
def test_every_parameter_is_described_with_its_range(context, node_class):
    # The readers refuse to start with authentication on and no key (their default): opted out here.
    opt_out = [Parameter('command_auth', value='off')] if node_class is not ReferenceGeneratorNode else []
    node = node_class(context=context, parameter_overrides=opt_out)
    try:
        names = sorted(n for n in node._parameters if not rclpy_builtin(n))
        assert names
        problems = []
        for d in node.describe_parameters(names):
            if not d.description.strip():
                problems.append(f'{d.name}: no description')
            if d.type in NUMERIC and not (d.floating_point_range or d.integer_range):
                problems.append(f'{d.name}: numeric without a range')
            if d.type in NUMERIC_ARRAYS and not any(rule in d.additional_constraints
                                                    for rule in ('each in [', 'each in (', 'each one of')):
                problems.append(f'{d.name}: numeric array without a stated range '
                                f'(additional_constraints {d.additional_constraints!r})')
        assert not problems, f'{node.get_name()}: ' + '; '.join(problems)
    finally:
        node.destroy_node()


def test_controller_gains_are_declared_three_values_each_and_changeable(context):
    node = RiseControllerNode(context=context, parameter_overrides=[OPT_OUT])
    try:
        for d in node.describe_parameters(['k', 'beta', 'alpha', 'd']):
            assert d.type == ParameterType.PARAMETER_DOUBLE_ARRAY
            assert not d.read_only, f'{d.name} must be settable at run time'
            assert '3 values' in d.additional_constraints
        d_desc, = node.describe_parameters(['d'])
        assert '+1 or -1' in d_desc.description
        alpha_desc, = node.describe_parameters(['alpha'])
        assert 'each in [0.5,' in alpha_desc.additional_constraints
        assert list(node.get_parameter('d').value) == DEFAULT_D
    finally:
        node.destroy_node()


# ----- use_sim_time -----

def test_every_node_honours_use_sim_time(ros_domain_id):
    """The four nodes in realtime mode with use_sim_time: their timers tick on /clock (published here,
    from 1000 s) and every stamp they publish is a /clock time, not the wall clock."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    params = stack_parameters(load_scenario('paper'), 'realtime', 0.0)
    classes = {'plant_simulator': PlantSimulatorNode, 'sensor_noise': SensorNoiseNode,
               'reference_generator': ReferenceGeneratorNode, 'rise_controller': RiseControllerNode}
    for name in ('plant_simulator', 'sensor_noise', 'rise_controller'):
        params[name]['command_auth'] = 'off'
    nodes = [cls(parameter_overrides=_overrides({**params[name], 'use_sim_time': True}), context=ctx)
             for name, cls in classes.items()]
    driver = Node('test_clock', context=ctx)
    clock_pub = driver.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
    got = {topic: [] for topic in (TRUE_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, CONTROLLER_STATE)}
    types = {TRUE_STATE: AttitudeState, MEASURED_STATE: AttitudeState, REFERENCE: AttitudeReference,
             SERVO_COMMAND: ServoCommand, CONTROLLER_STATE: RiseControllerState}
    for topic, msgs in got.items():
        driver.create_subscription(types[topic], topic, msgs.append, 1000)
    executor = SingleThreadedExecutor(context=ctx)
    for n in nodes + [driver]:
        executor.add_node(n)
    start_ns, step_ns, steps = 1000 * timeutil.NS_PER_S, 1_000_000, 400
    try:
        assert _spin_until(executor, lambda: clock_pub.get_subscription_count() >= 4, timeout=10.0)
        for i in range(steps + 1):
            clock_pub.publish(ClockMsg(clock=timeutil.to_msg(start_ns + i * step_ns)))
            for _ in range(6):
                executor.spin_once(timeout_sec=0.0005)
        _spin_for(executor, 0.3)
        end_ns = start_ns + steps * step_ns
        for n in nodes:
            assert n.get_clock().ros_time_is_active, f'{n.get_name()}: use_sim_time not in effect'
            assert start_ns <= n.get_clock().now().nanoseconds <= end_ns
        for topic, msgs in got.items():
            assert len(msgs) >= 20, f'{topic}: {len(msgs)} messages over {steps} simulated ms'
            stamps = [timeutil.from_msg(m.header.stamp) for m in msgs]
            assert all(start_ns <= s <= end_ns for s in stamps), \
                f'{topic}: stamps outside the /clock interval: {stamps[0]} .. {stamps[-1]}'
        # The reference's t counts from its first tick: the sine starts at zero.
        assert max(abs(v) for v in got[REFERENCE][0].eta_r) < 1e-12
    finally:
        executor.shutdown()
        for n in nodes + [driver]:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


# ----- bad input -----

def test_bad_measurements_are_dropped_and_counted(rig):
    rig.run(range(4))
    n_states, n_commands = len(rig.states), len(rig.commands)
    assert not any(rig.controller.loop.refused_inputs.values()), rig.controller.loop.refused_inputs

    # A non-finite field, at a new tick with its reference.
    rig.ref_pub.publish(rig.reference(4))
    rig.meas_pub.publish(rig.measurement(4, eta=(0.0, float('nan'), 0.0)))
    assert _spin_until(rig.executor, lambda: rig.controller.loop.refused_inputs['non_finite'] == 1)
    rig.meas_pub.publish(rig.measurement(4, eta_dot=(float('inf'), 0.0, 0.0)))
    assert _spin_until(rig.executor, lambda: rig.controller.loop.refused_inputs['non_finite'] == 2)
    # A stamp from the past (tick 1's time, after tick 3 was accepted).
    rig.meas_pub.publish(rig.measurement(9, stamp_ns=1 * PERIOD_NS))
    assert _spin_until(rig.executor, lambda: rig.controller.loop.refused_inputs['out_of_order'] == 1)
    _spin_for(rig.executor, 0.2)

    assert len(rig.states) == n_states, 'the controller computed a tick from a refused measurement'
    assert not any(c.measurement_tick in (4, 9) for c in rig.commands[n_commands:]), \
        'a command was published for a refused measurement'
    assert rig.controller.loop.ticks == 4
    # The loop goes on with the next good measurement.
    s4 = rig.tick(4)
    assert s4.tick == 4 and all(math.isfinite(v) for v in s4.delta)
    refused = rig.controller.loop.refused_inputs
    assert (refused['non_finite'], refused['out_of_order']) == (2, 1), refused
    assert sum(refused.values()) == 3, refused


def test_bad_references_are_dropped_and_counted(rig):
    rig.run(range(3))
    n_states = len(rig.states)
    rig.ref_pub.publish(rig.reference(3, eta_r=(float('nan'), 0.0, 0.0)))
    rig.meas_pub.publish(rig.measurement(3))
    assert _spin_until(rig.executor, lambda: rig.controller.loop.refused_inputs['non_finite'] == 1)
    rig.ref_pub.publish(rig.reference(3, stamp_ns=0))   # older than the newest accepted reference
    assert _spin_until(rig.executor, lambda: rig.controller.loop.refused_inputs['out_of_order'] == 1)
    _spin_for(rig.executor, 0.2)
    assert len(rig.states) == n_states
    assert not any(c.measurement_tick == 3 for c in rig.commands)
    s3 = rig.tick(3)                                    # a good reference for tick 3 completes it
    assert s3.tick == 3


def test_plant_refuses_a_non_finite_command(context):
    params = {**stack_parameters(load_scenario('paper'), 'lockstep')['plant_simulator'], 'command_auth': 'off'}
    plant = PlantSimulatorNode(parameter_overrides=_overrides(params), context=context)
    driver = Node('test_commander', context=context)
    pub = driver.create_publisher(ServoCommand, SERVO_COMMAND, STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(plant)
    executor.add_node(driver)
    try:
        assert _spin_until(executor, lambda: pub.get_subscription_count() >= 1, timeout=10.0)
        bad = ServoCommand(delta_lon=float('nan'), measurement_tick=0)
        pub.publish(bad)
        assert _spin_until(executor, lambda: plant.loop.refused_commands == 1)
        assert plant.loop.control_tick == 0 and plant.loop.plant.tick == 0
        good = ServoCommand(delta_lon=0.1, measurement_tick=0)
        pub.publish(good)
        assert _spin_until(executor, lambda: plant.loop.control_tick == 1)
        pub.publish(good)                      # an answer for a tick already advanced: stale, ignored
        assert _spin_until(executor, lambda: plant.loop.stale_commands >= 1)
        assert plant.loop.control_tick == 1
    finally:
        executor.shutdown()
        plant.destroy_node()
        driver.destroy_node()


def test_noise_node_drops_a_non_finite_true_state(context):
    noise = SensorNoiseNode(context=context, parameter_overrides=[OPT_OUT])
    driver = Node('test_truth', context=context)
    pub = driver.create_publisher(AttitudeState, TRUE_STATE, STREAM_QOS)
    out = []
    driver.create_subscription(AttitudeState, MEASURED_STATE, out.append, 100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(noise)
    executor.add_node(driver)
    try:
        assert _spin_until(executor, lambda: pub.get_subscription_count() >= 1
                           and noise.pub.get_subscription_count() >= 1, timeout=10.0)
        pub.publish(ControllerRig.measurement(0))
        assert _spin_until(executor, lambda: len(out) == 1)
        pub.publish(ControllerRig.measurement(1, eta=(float('nan'), 0.0, 0.0)))
        _spin_for(executor, 0.3)
        assert len(out) == 1, 'a non-finite true state was forwarded as a measurement'
        assert noise.loop.refused_inputs == 1
    finally:
        executor.shutdown()
        noise.destroy_node()
        driver.destroy_node()


def test_the_controller_node_gets_the_scenario_law_and_only_its_gains():
    scenario = load_scenario('paper', {'controller.law': 'super_twisting', 'controller.k2[1]': 2.0})
    controller = stack_parameters(scenario, 'lockstep')['rise_controller']
    assert controller['law'] == 'super_twisting'
    assert {name for name in ('k', 'beta', 'alpha', 'k1', 'k2', 'k3', 'k4') if name in controller} == {
        'k1', 'k2', 'k3', 'k4'}
    assert controller['k2'] == [scenario.gains.describe()['k2'][0], 2.0, scenario.gains.describe()['k2'][2]]
    assert controller['d'] == [1.0, -1.0, -1.0]


def test_rclpy_qos_override_parameters_set_each_stream_end(context):
    """rclpy's standard `qos_overrides./<topic>.<end>.<policy>` parameters reach the data streams: a
    best-effort servo_command publisher on the controller and a depth-7 true_state subscription on the noise
    node, each over the profile `stream_reliability` chose (the other ends keep it)."""
    from rclpy.qos import ReliabilityPolicy
    controller = RiseControllerNode(context=context, parameter_overrides=[
        Parameter('qos_overrides./servo_command.publisher.reliability', value='best_effort'), OPT_OUT])
    noise = SensorNoiseNode(context=context, parameter_overrides=[
        Parameter('qos_overrides./true_state.subscription.depth', value=7), OPT_OUT])
    try:
        command = controller.get_publishers_info_by_topic('/servo_command')
        assert [i.qos_profile.reliability for i in command] == [ReliabilityPolicy.BEST_EFFORT]
        state = controller.get_publishers_info_by_topic('/rise_state')
        assert [i.qos_profile.reliability for i in state] == [ReliabilityPolicy.RELIABLE]
        # The graph does not carry a reader's depth: the subscription's own profile does.
        subscription = [sub for sub in noise.subscriptions if sub.topic_name == '/true_state']
        assert [(sub.qos_profile.depth, sub.qos_profile.reliability) for sub in subscription] == [
            (7, ReliabilityPolicy.RELIABLE)]
        published = [pub for pub in noise.publishers if pub.topic_name == '/measured_state']
        assert [pub.qos_profile.depth for pub in published] == [100]
        described = controller.describe_parameter('qos_overrides./servo_command.publisher.reliability')
        assert described.read_only
    finally:
        controller.destroy_node()
        noise.destroy_node()
