"""The lockstep graph: who subscribes /clock, the bare-rclpy floor of the graph, the node-clock helper.

In lockstep the plant's peers take time from the stamps of the messages they answer (use_sim_time false,
stack_parameters' peer_clock 'stamps'), so /clock reaches only the reference generator; with peer_clock
'sim_time' their clocks follow /clock as well; with 'lean' the plant publishes /clock every tenth tick and
the reference generator answers each with ten references. Each way the loop computes the same thing.
"""

import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from heli_control.reference_node import ReferenceGeneratorNode
from heli_offline.scenario import load_scenario
from heli_runtime.timeutil import NodeClock, from_msg, set_stamp
from heli_runtime.wire import decode_reference
from heli_testing.lockstep_floor import run_floor

from heli_bringup.harness import Stack, run_stack
from heli_bringup.stack_parameters import LEAN_CLOCK_TICKS, stack_parameters


@pytest.mark.parametrize('peer_clock, clock_subscriptions', [('stamps', 1), ('sim_time', 4), ('lean', 1)])
def test_clock_fan_out_of_the_stack(peer_clock, clock_subscriptions, ros_domain_id):
    scenario = load_scenario('paper', {'duration': 0.1})
    with Stack(scenario, 'lockstep', 'events', ros_domain_id, 0.1, peer_clock=peer_clock) as stack:
        assert stack.wait_for_graph(10.0)
        assert stack.plant.clock_pub.get_subscription_count() == clock_subscriptions
        sim_time = peer_clock == 'sim_time'
        for node in (stack.noise, stack.reference, stack.controller):
            assert node.get_parameter('use_sim_time').value is sim_time, node.get_name()
            assert node.get_clock().ros_time_is_active is sim_time, node.get_name()


def _lean_run(scenario, domain_id):
    """A 'lean' run; (trajectory, /clock stamps published, reference stamps published), in ticks."""
    period = scenario.control_period
    clocks, references = [], []
    with Stack(scenario, 'lockstep', 'events', domain_id, scenario.duration, peer_clock='lean') as stack:
        for pub, stamps, stamp_of in ((stack.plant.clock_pub, clocks, lambda m: m.clock),
                                      (stack.reference.pub, references, lambda m: decode_reference(m).header.stamp)):
            def counting(msg, _publish=pub.publish, _stamps=stamps, _stamp_of=stamp_of):
                _stamps.append(round(from_msg(_stamp_of(msg)) * 1e-9 / period))
                _publish(msg)
            pub.publish = counting
        assert stack.spin_until_done(60.0)
        assert stack.plant.loop.control_tick == 200
    return clocks, references


def test_peer_clock_does_not_change_the_loop(ros_domain_id):
    scenario = load_scenario('paper', {'duration': 0.4})
    stamps = run_stack(scenario, domain_id=ros_domain_id, peer_clock='stamps')
    sim_time = run_stack(scenario, domain_id=ros_domain_id, peer_clock='sim_time')
    lean = run_stack(scenario, domain_id=ros_domain_id, peer_clock='lean')
    assert stamps.meta['completed'] and sim_time.meta['completed'] and lean.meta['completed']
    assert len(stamps.t) == 200
    for name in ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured'):
        assert np.array_equal(getattr(stamps, name), getattr(sim_time, name)), name
        assert np.array_equal(getattr(stamps, name), getattr(lean, name)), name
    assert stamps.meta['steady_ticks_per_s'] > 0 and stamps.meta['steady_ticks_per_cpu_s'] > 0


def test_lean_graph_publishes_clock_every_tenth_tick(ros_domain_id):
    """/clock with ticks 0, 10, ..., 200 (the final one included); each reference once, ten at a time,
    ahead of its tick (a retransmit at start-up may repeat a tick of either)."""
    clocks, references = _lean_run(load_scenario('paper', {'duration': 0.4}), ros_domain_id)
    assert sorted(set(clocks)) == list(range(0, 201, LEAN_CLOCK_TICKS))
    assert len(clocks) - len(set(clocks)) <= 2, clocks
    # the run ends at tick 200, maybe before the generator has answered the /clock of that tick
    assert set(range(200)) <= set(references) <= set(range(210)), references
    assert len(references) - len(set(references)) <= 2 * LEAN_CLOCK_TICKS, references[:30]


def test_reference_lookahead_answers_each_clock_with_the_ticks_ahead(ros_domain_id):
    """lockstep_lookahead_ticks 3: a /clock at tick k publishes the ticks k..k+2 not yet published; a
    repeated /clock (the plant's retransmit) publishes its window again; a 250 Hz reference publishes
    the ticks of its grid in the window of each /clock."""
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        def run(rate, clock_ticks_of_2ms):
            node = ReferenceGeneratorNode(context=context, parameter_overrides=[
                Parameter('timing_mode', value='lockstep'), Parameter('rate', value=rate),
                Parameter('lockstep_lookahead_ticks', value=3)])
            out = []
            node.pub.publish = lambda data: out.append(from_msg(decode_reference(data).header.stamp) // 2_000_000)
            for k in clock_ticks_of_2ms:
                msg = Clock()
                set_stamp(msg.clock, k * 2_000_000)
                node._on_clock(msg)
            node.destroy_node()
            return out
        assert run(500.0, [0, 3, 4, 4, 6, 9]) == [0, 1, 2, 3, 4, 5, 6, 4, 5, 6, 7, 8, 9, 10, 11]
        assert run(250.0, [0, 1, 5, 7]) == [0, 2, 4, 6, 8, 10]
    finally:
        rclpy.try_shutdown(context=context)


def test_peer_clock_is_checked():
    with pytest.raises(ValueError, match="peer_clock: expected one of stamps, sim_time, lean, got 'wall'"):
        stack_parameters(load_scenario('paper'), 'lockstep', peer_clock='wall')


@pytest.mark.parametrize('graph, clock_subscriptions, recorded', [
    ('stamps', 1, 6 * 151), ('sim_time', 4, 6 * 151),
    ('lean', 1, 4 * 151 + 16 + 16 * 10)])
def test_floor_runs_the_graph(graph, clock_subscriptions, recorded, ros_domain_id):
    """The floor completes its ticks with the stack's fan-out; its recorder receives every message of
    every tick (six: /clock, true_state, measured_state, reference, servo_command, rise_state; 'lean':
    /clock at ticks 0, 10, ..., 150, each answered with ten references)."""
    result = run_floor(150, graph=graph, recorder=True, domain_id=ros_domain_id, warmup=50)
    assert result['completed'] and result['matched'] and result['ticks'] == 150
    assert result['clock_subscriptions'] == clock_subscriptions + 1
    assert result['recorded'] == recorded
    assert result['ticks_per_s'] > 0 and result['ticks_per_cpu_s'] > 0


def test_floor_refuses_an_unknown_graph():
    with pytest.raises(ValueError, match="graph: expected one of sim_time, stamps, lean, got 'fast'"):
        run_floor(10, graph='fast')


def test_node_clock_follows_use_sim_time(ros_domain_id):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        system = Node('clock_system', context=context)
        clock = NodeClock(system)
        before = time.time_ns()
        now = clock.now_ns()
        assert before <= now <= time.time_ns()
        assert abs(now - system.get_clock().now().nanoseconds) < 50_000_000
        sim = Node('clock_sim', context=context, parameter_overrides=[Parameter('use_sim_time', value=True)])
        sim_clock = NodeClock(sim)
        assert sim_clock.now_ns() == sim.get_clock().now().nanoseconds == 0   # no /clock received yet
        system.set_parameters([Parameter('use_sim_time', value=True)])
        assert clock.now_ns() == 0
        system.set_parameters([Parameter('use_sim_time', value=False)])
        assert clock.now_ns() >= now
    finally:
        rclpy.try_shutdown(context=context)


def test_set_stamp_in_place():
    stamp = Time()
    assert set_stamp(stamp, 12 * 10 ** 9 + 345) is stamp
    assert (stamp.sec, stamp.nanosec) == (12, 345)
