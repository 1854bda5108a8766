"""The ROS 2 stack in lockstep, in one process: the paper's figures, equality with the offline simulation,
determinism.

Lockstep (the plant owns /clock and advances a tick only when the command computed from that tick's
measurement has arrived) performs the offline simulation's operations in the same order, so a lockstep
run must agree with `run_offline` of the same scenario to 1e-9 rad, and two lockstep runs must be
identical whatever the executor.

The 100 s paper run (about 20-35 s of wall time with the events executor) is made once per module, in the
DDS domain of the first test that asks for it (every test here takes its own domain from the
`ros_domain_id` fixture).
"""

import math

import numpy as np
import pytest

from heli_offline.fast_simulation import run_fast
from heli_offline.metrics import compute_metrics
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline
from heli_testing import reference_figures
from heli_testing.trajectories import assert_equals_offline

from heli_bringup.harness import Stack, TrajectoryCollector, run_stack

TOL_RAD = 1e-9            # lockstep vs offline, attitude and rates (the figure)
TOL_DELTA = 1e-9          # lockstep vs offline, servo command (servo units)

_cache = {}


def _paper_runs(domain_id):
    if 'paper' not in _cache:
        scenario = load_scenario('paper')
        # The compiled core gives run_offline's trajectory bit for bit (test_fast_simulation.py) in a
        # hundredth of its time.
        offline = run_fast(scenario)
        stack = run_stack(scenario, timing='lockstep', executor='events', domain_id=domain_id,
                          wall_timeout=240.0)
        _cache['paper'] = (scenario, stack, offline)
    return _cache['paper']


@pytest.fixture
def paper(ros_domain_id):
    """(scenario, lockstep trajectory, offline trajectory) of the 100 s paper scenario, made once."""
    return _paper_runs(ros_domain_id)


def assert_identical(a, b):
    assert len(a.t) == len(b.t)
    for name in ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), f'{name} differs between the two runs'
    assert a.divergence_time == b.divergence_time


# ----- the paper's scenario, 100 s -----

def test_paper_run_completes_every_tick(paper):
    scenario, stack, _ = paper
    assert stack.meta['completed']
    assert stack.meta['plant_ticks'] == scenario.control_ticks == 50000
    assert len(stack.t) == scenario.control_ticks
    assert stack.divergence_time is None
    refused = stack.meta['refused_inputs']
    assert refused and not any(refused.values()), refused
    assert stack.meta['refused_commands'] == 0
    # Ticks are consecutive control periods from t = 0.
    np.testing.assert_allclose(np.diff(stack.t), scenario.control_period, rtol=0, atol=1e-12)
    assert stack.t[0] == 0.0


def test_paper_run_gives_the_pinned_figures(paper):
    """The figures of the table's first row (config/reference_figures.yaml, docs/figures.md), relative 1e-6."""
    scenario, stack, _ = paper
    metrics = compute_metrics(stack, scenario.metrics_window)
    assert metrics['window_s'] == 20.0
    rms = {axis: metrics['axes'][axis]['rms_e1_deg'] for axis in ('roll', 'pitch', 'yaw')}
    print(f'lockstep paper run: RMS |e1| over the last 20 s, deg: {rms}; '
          f"{stack.meta['real_time_factor']:.2f}x real time ({stack.meta['wall_time_s']:.1f} s wall)")
    problems = reference_figures.differences(reference_figures.figures_of(metrics),
                                             reference_figures.row('rise_500hz')['metrics'])
    assert not problems, '; '.join(problems)


def test_paper_run_equals_offline(paper):
    _, stack, offline = paper
    assert_equals_offline(stack, offline)
    assert offline.divergence_time is None


# ----- determinism -----

@pytest.fixture
def short_paper():
    return load_scenario('paper', {'duration': 1.0})


def test_two_lockstep_runs_are_identical(short_paper, ros_domain_id):
    first = run_stack(short_paper, executor='events', domain_id=ros_domain_id)
    second = run_stack(short_paper, executor='events', domain_id=ros_domain_id)
    assert first.meta['completed'] and second.meta['completed']
    assert len(first.t) == 500
    assert_identical(first, second)


def test_single_executor_equals_events_executor(short_paper, ros_domain_id):
    events = run_stack(short_paper, executor='events', domain_id=ros_domain_id)
    single = run_stack(short_paper, executor='single', domain_id=ros_domain_id)
    assert events.meta['completed'] and single.meta['completed']
    assert_identical(events, single)
    assert_equals_offline(single, run_offline(short_paper))


# ----- other configurations equal offline -----

@pytest.mark.parametrize('overrides', [
    pytest.param({'reference': {'shape': 'smooth_step', 'final_deg': [5.0, -5.0, 10.0], 'start': 0.5,
                                'duration': 2.0}}, id='smooth_step'),
    pytest.param({'noise.seed': 12345, 'disturbance.seed': 99}, id='other_seeds'),
    # The plant node's delay line (command_delay_ticks) against the offline one (transport_delay_ticks).
    pytest.param({'transport_delay_ticks': 4, 'duration': 1.0}, id='transport_delay'),
    # The controller node flies the law its `law` parameter names.
    pytest.param({'controller.law': 'super_twisting'}, id='super_twisting'),
])
def test_configuration_equals_offline(overrides, ros_domain_id):
    scenario = load_scenario('paper', {'duration': 3.0, **overrides})
    offline = run_offline(scenario)
    stack = run_stack(scenario, executor='events', domain_id=ros_domain_id)
    assert_equals_offline(stack, offline)
    if scenario.transport_delay_ticks:   # the delay acts on both sides (not ignored by both)
        undelayed = run_offline(load_scenario('paper', {'duration': 1.0}))
        assert np.max(np.abs(stack.eta - undelayed.eta)) > 1e-6


def test_best_effort_streams_equal_offline_and_are_recorded(ros_domain_id, tmp_path):
    """stream_reliability best_effort on every node and the recorder: in one process no sample is lost, the
    run is the offline one (a lost sample would only wait for the plant's retransmit), and the bag holds
    every tick of every stream."""
    from heli_bags.reader import open_bag
    from heli_bags.recorder import BagRecording
    from heli_bags.stack import read_trajectory
    scenario = load_scenario('paper', {'duration': 1.0})
    recording = BagRecording(tmp_path / 'bag', scenario, 'lockstep', stream_reliability='best_effort')
    stack = run_stack(scenario, executor='events', domain_id=ros_domain_id, stream_reliability='best_effort',
                      extra_nodes=recording.extra_nodes())
    recording.close()
    offline = run_offline(scenario)
    assert_equals_offline(stack, offline)
    recorded = read_trajectory(open_bag(tmp_path / 'bag'))
    assert len(recorded.t) == len(offline.t)
    assert np.max(np.abs(recorded.eta - offline.eta)) <= TOL_RAD


def test_a_second_law_records_its_own_internals_message(ros_domain_id, tmp_path):
    """The super-twisting controller publishes its law's message on its law's topic, and the bag holds it:
    one per tick, its command the tick's servo command, its gains the scenario's."""
    from heli_bags.reader import open_bag
    from heli_bags.recorder import BagRecording
    from heli_bags.stack import read_stack_messages
    scenario = load_scenario('paper', {'duration': 0.5, 'controller.law': 'super_twisting',
                                       'controller.k1': [0.4, 0.5, 0.6]})
    recording = BagRecording(tmp_path / 'bag', scenario, 'lockstep')
    stack = run_stack(scenario, executor='events', domain_id=ros_domain_id, extra_nodes=recording.extra_nodes())
    recording.close()
    bag = open_bag(tmp_path / 'bag')
    topics = {name.rsplit('/', 1)[-1]: info for name, info in bag.topics.items()}
    assert 'rise_state' not in topics
    assert topics['super_twisting_state'].msgtype == 'heli_msgs/msg/SuperTwistingState'
    store_msgs = read_stack_messages(bag)
    topic = next(n for n in bag.topics if n.rsplit('/', 1)[-1] == 'super_twisting_state')
    states = [bag.decode(topic, data) for _, _, data in bag.messages(topics=[topic])]
    assert len(states) == len(stack.t) == len(store_msgs['servo_command'])
    for state, command in zip(states, store_msgs['servo_command']):
        assert list(state.delta) == [command.delta_lon, command.delta_lat, command.delta_ped]
        assert list(state.k1) == [0.4, 0.5, 0.6] and list(state.d) == scenario.gains.d.tolist()
    assert [s.tick for s in states] == list(range(len(states)))


@pytest.mark.parametrize('reliability', ['reliable', 'best_effort'])
def test_stream_reliability_sets_every_data_stream(reliability, ros_domain_id):
    from rclpy.qos import ReliabilityPolicy
    expected = ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort' else ReliabilityPolicy.RELIABLE
    with Stack(load_scenario('paper', {'duration': 0.1}), domain_id=ros_domain_id,
               stream_reliability=reliability) as stack:
        seen = {}
        for node in stack.nodes:
            for endpoint in list(node.publishers) + list(node.subscriptions):
                seen[(node.get_name(), endpoint.topic_name)] = endpoint.qos_profile.reliability
    data = {k: v for k, v in seen.items() if k[1].rsplit('/', 1)[-1] in
            ('true_state', 'measured_state', 'reference', 'servo_command', 'rise_state')}
    assert len(data) == 9, sorted(data)     # 5 publishers, 4 subscriptions
    assert all(v == expected for v in data.values()), data
    assert seen[('plant_simulator', '/clock')] == ReliabilityPolicy.RELIABLE


def test_other_seeds_change_the_run(ros_domain_id):
    """The seeds reach the nodes: another noise seed gives another measurement (a guard against the
    equality test above passing because a seed is ignored on both sides)."""
    base = run_stack(load_scenario('paper', {'duration': 0.2}), domain_id=ros_domain_id)
    other = run_stack(load_scenario('paper', {'duration': 0.2, 'noise.seed': 12345, 'disturbance.seed': 99}),
                      domain_id=ros_domain_id)
    assert not np.array_equal(base.eta_measured, other.eta_measured)
    assert not np.array_equal(base.eta, other.eta)


def test_d_identity_crashes_like_offline(ros_domain_id):
    scenario = load_scenario('paper', {'duration': 3.0, 'controller.variant': 'd_identity'})
    offline = run_offline(scenario)
    assert offline.divergence_time is not None and offline.divergence_time < 1.0
    stack = run_stack(scenario, executor='events', domain_id=ros_domain_id)
    assert stack.meta['completed'], 'a crash ends the lockstep run'
    assert stack.divergence_time is not None
    assert math.isclose(stack.divergence_time, offline.divergence_time, rel_tol=0, abs_tol=1e-12), \
        (stack.divergence_time, offline.divergence_time)
    pinned = reference_figures.row('d_identity')['metrics']['divergence_time_s']
    assert stack.divergence_time == pytest.approx(pinned, abs=reference_figures.TIME_ABS_TOL)
    assert stack.meta['plant_ticks'] < scenario.control_ticks
    # Up to the crash, the same trajectory.
    assert_equals_offline(stack, offline)


# ----- a lost sample: the plant's retransmit -----

def test_a_dropped_tick_is_retransmitted_with_the_same_measurement(ros_domain_id):
    """The noise node drops 2 % of the measurements (drop_fraction: a lost DDS sample). In lockstep each
    dropped tick stalls the loop until the plant's retransmit timer publishes that tick again; the noise
    node answers it with the measurement it drew the first time (no new draw), so the run is the offline
    run (to rounding), and every drop is one retransmit."""
    scenario = load_scenario('paper', {'duration': 0.4, 'noise.drop_fraction': 0.02, 'noise.drop_seed': 3})
    with Stack(scenario, 'lockstep', 'events', ros_domain_id, scenario.duration) as stack:
        collector = TrajectoryCollector(stack, scenario.control_ticks + 1)
        assert stack.spin_until_done(120.0), 'the lockstep run did not complete'
        dropped, forwarded = stack.noise.loop.dropped, stack.noise.loop.forwarded
        retransmits = stack.plant.loop.driver.retransmits
        traj = collector.trajectory({'completed': True})
    assert dropped >= 2, f'{dropped} measurements dropped: the test needs some'
    # One retransmit per drop; more only if the process stalled for a retransmit period (0.2 s) on a tick.
    print(f'lockstep with 2 % loss: {dropped} dropped, {retransmits} retransmitted ticks')
    assert retransmits >= dropped, f'{retransmits} retransmits for {dropped} dropped measurements'
    # Every tick the plant published measured once (ticks 0 .. 199): the drops were not redrawn.
    assert dropped + forwarded == scenario.control_ticks
    offline = run_offline(load_scenario('paper', {'duration': 0.4}))
    n = len(offline.t)
    assert len(traj.t) >= n
    # To rounding, as every lockstep run (TOL_RAD): a redrawn measurement would differ by the noise's sigma
    # (1e-4 rad and more), a held one would change the commands by far more.
    for name in ('eta', 'eta_dot', 'eta_r', 'eta_measured', 'eta_dot_measured', 'delta'):
        np.testing.assert_allclose(getattr(traj, name)[:n], getattr(offline, name), rtol=0, atol=TOL_RAD,
                                   err_msg=name)
