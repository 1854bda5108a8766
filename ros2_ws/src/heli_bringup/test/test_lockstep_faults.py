"""Faults flown in lockstep, each injected at a chosen simulated tick, their outcomes pinned exactly.

The one-process lockstep stack (heli_bringup.harness.Stack) is deterministic: the plant publishes tick k
and integrates only on the command answering measurement_tick k. A fault is injected between a node's
subscription and its callback at tick k (heli_testing.lockstep_faults: a lost, corrupted, extra or held
sample, a gate that stops a stream, an action at the tick), in process, so every count it causes is
known to the unit and the trajectory can be compared bit for bit with the unfaulted lockstep run of the
same scenario (made once per module), or with the offline loop changed at the same tick
(lockstep_faults.run_offline_with; lockstep and offline differ by rounding only: TOL).

The scenario: the paper's (noise, disturbance, sine reference), 0.6 s: 300 ticks at 500 Hz; faults from
tick K = 100 on. A lost sample costs the loop a retransmit period or two of wall time (0.2-0.4 s) and no
simulated time, so the faults are few.

The counts hold on a loaded machine too: the plant retransmits a tick only when two calls of its
retransmit timer find no progress between them, and a stall of this one process delays the timer with
the loop (a 0.5 or 0.9 s sleep in the controller's, the plant's or the noise node's callback at a tick
left every count of the run unchanged); with two busy loops beside it the file's figures were the same.

The executor is the events executor, the harness's default (lockstep_faults.fly): with the
single-threaded one the trajectories are the same, but the controller gets a tick's measurement before
its reference, so copies of a measurement that arrive before the step are not answered again, and the
stale counts below that come from such answers differ (the flood's 30 and the NaN reference's and the
stale reference's 1 are 0 there).

Every stream is signed by its writer and verified by its reader (docs/security.md), so a sample a rule
changes or copies is refused as forged or replayed before any input check sees it. The tests of faulty
values and floods (what a faulty but genuine writer sends) fly with the streams unauthenticated
(UNSIGNED), so that those samples reach the input checks they are about; the other faults fly signed.
Authentication's own refusals are tested in heli_runtime/test/test_stream_auth.py and beside `ros2 launch`
(test_ros2_tools.py).

What lockstep cannot show (the failsafe, rates and tracking under real scheduling) the real-time tests fly
(test_fault_injection.py, test_failsafes.py, test_failsafe_reference.py).
"""

import math

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from heli_msgs.msg import AttitudeState, ServoCommand
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline
from heli_sim.plant import Plant
from heli_testing import lockstep_faults as lf

DURATION_S = 0.6
TICKS = 300                      # DURATION_S at 500 Hz
K = 100                          # the first faulted tick
TOL = 1e-12                      # lockstep against offline, rad, rad/s and servo units (rounding only)
ZERO_REFUSED = {'non_finite': 0, 'out_of_order': 0, 'duplicate': 0, 'reference_jump': 0, 'crashed': 0,
                'malformed': 0}
RETRANSMITS_WHILE_STOPPED = 2    # a stopped stream flows again at the plant's 2nd retransmit
UNSIGNED = ''                    # lockstep_faults.fly's command_key_file for a run without authentication

_cache = {}


def scenario(**overrides):
    return load_scenario('paper', {'duration': DURATION_S, **overrides})


@pytest.fixture
def unfaulted(ros_domain_id):
    """The unfaulted lockstep run of the scenario, made once per module."""
    if 'unfaulted' not in _cache:
        _cache['unfaulted'] = lf.fly(scenario(), ros_domain_id)
    return _cache['unfaulted']


def refused(**counts):
    return {**ZERO_REFUSED, **counts}


def assert_counts(flight, **expected):
    """flight.counts[key] == expected[key] for each key given."""
    assert {key: flight.counts[key] for key in expected} == expected


def assert_same_run(flight, unfaulted):
    """The faulted run completed and equals the unfaulted one bit for bit, every field of every tick."""
    assert flight.counts['done'] and flight.counts['plant_ticks'] == TICKS, flight.counts
    assert lf.differing_fields(flight.traj, unfaulted.traj) == []


def applied_ticks(flight):
    return [r.measurement_tick for r in flight.commands if r.applied]


def test_unfaulted_run_is_the_offline_run_and_counts_nothing(unfaulted):
    """The yardstick: 300 ticks, each published once (and the final state, 300) and answered by one
    command the plant applied; nothing refused, stale or retransmitted; the offline run to rounding."""
    assert_counts(unfaulted, plant_ticks=TICKS, law_steps=TICKS, retransmits=0, stale_commands=0,
                  refused_inputs=ZERO_REFUSED, refused_commands=0, malformed_commands=0, noise_refused=0,
                  noise_malformed=0, noise_forwarded=TICKS, references_published=TICKS)
    assert unfaulted.published == list(range(TICKS + 1))
    assert applied_ticks(unfaulted) == list(range(TICKS))
    assert lf.max_difference(unfaulted.traj, run_offline(scenario())) <= TOL


# ----- measurement and command loss -----

def test_lost_measurements_and_commands_cost_one_retransmit_each_and_change_nothing(ros_domain_id, unfaulted):
    """The first delivery of the measurements of ticks 100-102 to the controller, and of the commands of
    ticks 150-151 to the plant, is lost. Each stalls the loop until the plant's retransmit timer publishes
    the tick again: exactly one retransmit per lost sample, 5. The noise node answers a retransmitted
    tick with the measurement it drew the first time (a lost measurement is then stepped on as new); the
    controller answers a repeated measurement of a tick it answered with the same command again (the lost
    command's tick is applied on it). The retransmitted /clock makes the reference generator publish
    those ticks' references again (5 more), which the controller takes as repeats: nothing refused,
    nothing stale, and the run is the unfaulted one bit for bit."""
    lost = {100, 101, 102, 150, 151}
    lost_meas, lost_cmd = lf.DropFirst((100, 101, 102)), lf.DropFirst((150, 151))

    def inject(rig):
        rig.add(rig.stack.controller, 'measured_state', lost_meas)
        rig.add(rig.stack.plant, 'servo_command', lost_cmd)
    flight = lf.fly(scenario(), ros_domain_id, inject)
    assert lost_meas.dropped == [100, 101, 102] and lost_cmd.dropped == [150, 151]
    assert flight.retransmitted == {tick: 1 for tick in lost}
    assert_counts(flight, retransmits=5, stale_commands=0, references_published=TICKS + 5,
                  refused_inputs=ZERO_REFUSED, law_steps=TICKS, noise_forwarded=TICKS)
    # The command answering a lost one is the same command signed anew: no replay, accepted.
    assert not any(flight.counts['unauthenticated_commands'].values())
    assert applied_ticks(flight) == list(range(TICKS))
    assert_same_run(flight, unfaulted)
    print(f"5 lost samples: {flight.counts['wall_s']:.2f} s of wall time")


# ----- a flood of duplicate and out-of-order inputs -----

def test_flood_of_duplicate_and_out_of_order_inputs_is_refused_counted_and_changes_nothing(ros_domain_id,
                                                                                           unfaulted):
    """Ticks 100-109: right after each real measurement and reference, 3 copies of it and the samples of
    the two ticks before it, into the controller's callbacks. The older samples are refused as
    out_of_order: 2 a tick x 2 streams x 10 ticks = 40. A copy carries the stamp of the newest accepted
    sample, which lockstep takes as the plant's retransmit, not as a duplicate (0 counted): a copied
    reference is ignored, a copied measurement is answered with the same command again, 30 re-sent
    commands that the plant, a tick further by then, counts as stale. No command comes from a flood
    sample (each command the plant got equals the unfaulted one of its tick), and the run is the
    unfaulted one bit for bit."""
    meas_flood, ref_flood = lf.Flood(range(K, K + 10)), lf.Flood(range(K, K + 10))

    def inject(rig):
        rig.add(rig.stack.controller, 'measured_state', meas_flood)
        rig.add(rig.stack.controller, 'reference', ref_flood)
    flight = lf.fly(scenario(), ros_domain_id, inject, command_key_file=UNSIGNED)
    assert (meas_flood.duplicated, meas_flood.replayed, ref_flood.duplicated, ref_flood.replayed) == (30, 20, 30, 20)
    assert_counts(flight, refused_inputs=refused(out_of_order=40), stale_commands=30, retransmits=0,
                  law_steps=TICKS)
    stale = [(r.measurement_tick, r.plant_tick) for r in flight.commands if not r.applied]
    assert stale == [(k, k + 1) for k in range(K, K + 10) for _ in range(3)]
    assert applied_ticks(flight) == list(range(TICKS))
    for r in flight.commands:
        assert r.delta == tuple(unfaulted.traj.delta[r.measurement_tick]), r
    assert_same_run(flight, unfaulted)


# ----- bad values -----

def test_nan_measurements_and_references_are_refused_as_non_finite_and_never_commanded(ros_domain_id, unfaulted):
    """NaN samples stamped with a tick's time, before the real sample of that tick: a measurement at ticks
    100-101, a reference at 120-121, into the controller (4 refused as non_finite; the real samples are
    accepted after them). Then the real sample itself corrupted to NaN on its first delivery: the
    measurement of tick 140, the reference of tick 160 (2 more non_finite). A refused real sample is a
    lost one: one retransmit each. At tick 160 the reference comes again with the retransmitted /clock,
    before the repeated measurement: the controller steps on the reference, then answers the repeated
    measurement with the same command again, 1 stale at the plant. A NaN true state into the noise node
    before the real one of tick 180 is refused there (1) and draws no noise. After the real one of tick
    190, a NaN copy of it (same tick and stamp) is not refused: the noise node takes the newest tick's key
    for the plant's retransmit before it looks at the values, and publishes the measurement it drew again,
    which the controller answers with the same command again (a 2nd stale). A copy of the command of tick
    170 with a NaN, before the real one, is refused by the plant as non-finite (1), the real one applied.
    Every command applied finite, none from a NaN: the run is the unfaulted one bit for bit."""
    nan_meas = lf.Inject((K, K + 1), lambda data: [lf.nan_measurement(data)])
    nan_ref = lf.Inject((120, 121), lambda data: [lf.nan_reference(data)])
    bad_meas = lf.ReplaceFirst((140,), lf.nan_measurement)
    bad_ref = lf.ReplaceFirst((160,), lf.nan_reference)
    nan_true = lf.Inject((180,), lambda data: [lf.nan_measurement(data)])
    nan_true_after = lf.Inject((190,), lambda data: [lf.nan_measurement(data)], before=False)
    nan_cmd = lf.Inject((170,), lambda data: [lf.nan_command(data)])

    def inject(rig):
        ctl = rig.stack.controller
        for topic, rule in (('measured_state', nan_meas), ('reference', nan_ref), ('measured_state', bad_meas),
                            ('reference', bad_ref)):
            rig.add(ctl, topic, rule)
        rig.add(rig.stack.noise, 'true_state', nan_true)
        rig.add(rig.stack.noise, 'true_state', nan_true_after)
        rig.add(rig.stack.plant, 'servo_command', nan_cmd)
    flight = lf.fly(scenario(), ros_domain_id, inject, command_key_file=UNSIGNED)
    assert (nan_meas.sent, nan_ref.sent, bad_meas.replaced, bad_ref.replaced, nan_true.sent) == (2, 2, [140], [160], 1)
    assert flight.retransmitted == {140: 1, 160: 1}
    assert_counts(flight, refused_inputs=refused(non_finite=6), noise_refused=1, noise_forwarded=TICKS,
                  refused_commands=1, retransmits=2, stale_commands=2, law_steps=TICKS)
    assert [(r.measurement_tick, r.plant_tick) for r in flight.commands if not r.applied] == [
        (160, 161), (170, 170), (190, 191)]
    assert all(all(math.isfinite(v) for v in r.delta) for r in flight.commands if r.applied)
    assert sum(not all(math.isfinite(v) for v in r.delta) for r in flight.commands) == 1
    assert_same_run(flight, unfaulted)


def test_jumping_reference_and_crashed_measurement_are_refused_and_change_nothing(ros_domain_id, unfaulted):
    """Before the real samples of tick 100: a reference stamped with tick 100's time whose yaw jumps 0.5 rad
    (refused as reference_jump: a new stamp, but a value no C^3 reference reaches in 2 ms) and a
    measurement of tick 100 with status CRASHED (refused as crashed). The real ones follow and are used:
    nothing stale or retransmitted, the run is the unfaulted one bit for bit."""
    tick_ns = lf.period_ns(scenario())
    jump = lf.Inject((K,), lambda data: [lf.restamped_reference(data, K, tick_ns, jump=(0.0, 0.0, 0.5))])
    crashed = lf.Inject((K,), lambda data: [lf.restamped_state(data, K, tick_ns,
                                                               status=AttitudeState.STATUS_CRASHED)])

    def inject(rig):
        rig.add(rig.stack.controller, 'reference', jump)
        rig.add(rig.stack.controller, 'measured_state', crashed)
    flight = lf.fly(scenario(), ros_domain_id, inject, command_key_file=UNSIGNED)
    assert_counts(flight, refused_inputs=refused(reference_jump=1, crashed=1), stale_commands=0, retransmits=0)
    assert_same_run(flight, unfaulted)


def test_malformed_bytes_are_refused_as_malformed_by_every_node(ros_domain_id, unfaulted):
    """Bytes that are no message of the topic's type, before the real sample of ticks 100-104: a truncated
    measurement and a reference of an unknown encapsulation to the controller (10 malformed), a truncated
    true state to the noise node (5) and a truncated command to the plant (5). And the real command of
    tick 150 truncated on its first delivery (the plant's 6th malformed): a lost command, one retransmit,
    answered by the same command again, applied. The run is the unfaulted one bit for bit."""
    ticks = range(K, K + 5)
    rules = {
        ('controller', 'measured_state'): lf.Inject(ticks, lambda data: [lf.truncated(data)]),
        ('controller', 'reference'): lf.Inject(ticks, lambda data: [lf.unknown_encapsulation(data)]),
        ('noise', 'true_state'): lf.Inject(ticks, lambda data: [lf.truncated(data)]),
        ('plant', 'servo_command'): lf.Inject(ticks, lambda data: [lf.truncated(data, 30)]),
    }
    cut_command = lf.ReplaceFirst((150,), lambda data: lf.truncated(data, 30))

    def inject(rig):
        for (node, topic), rule in rules.items():
            rig.add(getattr(rig.stack, node), topic, rule)
        rig.add(rig.stack.plant, 'servo_command', cut_command)
    flight = lf.fly(scenario(), ros_domain_id, inject)
    assert flight.retransmitted == {150: 1}
    assert_counts(flight, refused_inputs=refused(malformed=10), noise_malformed=5, malformed_commands=6,
                  refused_commands=0, retransmits=1, stale_commands=0)
    assert sum(r.mode is None for r in flight.commands) == 6
    assert applied_ticks(flight) == list(range(TICKS))
    assert_same_run(flight, unfaulted)


# ----- stopped streams -----

def _open_on_retransmit(rig, gate, tick, n):
    """Opens `gate` when the plant publishes `tick` for the n-th time again (its n-th retransmit), keeping
    the counters of the stopped loop in `gate.stopped`."""
    def listener(published):
        if published == tick and rig.times_published(tick) == n + 1:
            gate.stopped = {'applied': len(rig.commands.applied()), 'received': len(rig.commands.received),
                            **lf.counters(rig.stack)}
            gate.open()
    rig.publication_listeners.append(listener)


def test_stale_reference_freezes_the_loop_without_a_failsafe_then_resumes_unchanged(ros_domain_id, unfaulted):
    """The reference stops reaching the controller at tick 100. Lockstep has no failsafe (no watchdog, no
    input_timeout): the controller holds measurement 100 unanswered and commands nothing, not even a
    neutral command; the plant holds tick 100 and publishes it again every retransmit period. At its 2nd
    retransmit the reference flows again (2 were dropped: tick 100's and its first repeat): the reference
    of tick 100 comes with the retransmitted /clock, the controller steps, then answers the repeated
    measurement that follows with the same command again (1 stale). The run is the unfaulted one bit for
    bit: a stale reference in lockstep is a pause of wall time, not of simulated time."""
    gate = lf.Gate(K)

    def inject(rig):
        rig.add(rig.stack.controller, 'reference', gate)
        _open_on_retransmit(rig, gate, K, RETRANSMITS_WHILE_STOPPED)
    flight = lf.fly(scenario(), ros_domain_id, inject)
    stopped = gate.stopped
    assert (stopped['applied'], stopped['law_steps'], stopped['plant_ticks']) == (K, K, K)
    assert (stopped['neutral_commands'], stopped['failsafe'], stopped['lifecycle']) == (0, False, 'active')
    assert gate.dropped == RETRANSMITS_WHILE_STOPPED
    assert flight.retransmitted == {K: RETRANSMITS_WHILE_STOPPED}
    assert_counts(flight, stale_commands=1, refused_inputs=ZERO_REFUSED, neutral_commands=0,
                  law_steps=TICKS)
    assert [(r.measurement_tick, r.plant_tick) for r in flight.commands if not r.applied] == [(K, K + 1)]
    assert_same_run(flight, unfaulted)


def test_stopped_noise_stream_freezes_the_loop_then_resumes_unchanged(ros_domain_id, unfaulted):
    """The noise node stops getting (and so forwarding) true states at tick 100: the controller gets no
    measurement, commands nothing, no failsafe; the plant publishes tick 100 again every retransmit
    period. At its 2nd retransmit the stream flows again: the noise node measures tick 100 for the first
    time (the next draw of its seeded sequence, as unfaulted) and the controller steps on it. Nothing
    stale, and the run is the unfaulted one bit for bit."""
    gate = lf.Gate(K)

    def inject(rig):
        rig.add(rig.stack.noise, 'true_state', gate)
        _open_on_retransmit(rig, gate, K, RETRANSMITS_WHILE_STOPPED)
    flight = lf.fly(scenario(), ros_domain_id, inject)
    stopped = gate.stopped
    assert (stopped['applied'], stopped['law_steps'], stopped['noise_forwarded']) == (K, K, K)
    assert (stopped['neutral_commands'], stopped['failsafe']) == (0, False)
    assert gate.dropped == RETRANSMITS_WHILE_STOPPED
    assert flight.retransmitted == {K: RETRANSMITS_WHILE_STOPPED}
    assert_counts(flight, stale_commands=0, noise_forwarded=TICKS, refused_inputs=ZERO_REFUSED,
                  law_steps=TICKS)
    assert_same_run(flight, unfaulted)


# ----- transport delay -----

def test_transport_delay_equals_the_offline_run_with_the_same_delay(ros_domain_id, unfaulted):
    """transport_delay_ticks 3 (the plant's command_delay_ticks): the plant integrates tick k with the
    command of tick k - 3, neutral (zeros) for ticks 0-2; the controller still answers each tick at once,
    so the loop counts what the unfaulted run counts. The run's own commands, shifted by 3 ticks and
    replayed through a bare heli_sim Plant, give its states bit for bit; the run equals the offline run
    with the same delay to TOL, and not the undelayed run."""
    delayed = scenario(transport_delay_ticks=3)
    flight = lf.fly(delayed, ros_domain_id)
    assert_counts(flight, plant_ticks=TICKS, law_steps=TICKS, retransmits=0, stale_commands=0)
    traj = flight.traj
    plant = Plant(delayed.model, delayed.disturbance, delayed.physics_rate, delayed.initial_state)
    for k in range(TICKS):
        assert np.array_equal(plant.eta, traj.eta[k]) and np.array_equal(plant.eta_dot, traj.eta_dot[k]), k
        applied = tuple(traj.delta[k - 3]) if k >= 3 else (0.0, 0.0, 0.0)
        for _ in range(delayed.substeps):
            plant.step(applied)
    assert lf.max_difference(traj, run_offline(delayed)) <= TOL
    assert np.max(np.abs(traj.eta - unfaulted.traj.eta)) > 1e-6


# ----- run-time changes: reset, deactivation, gains -----

def _client_node(nodes):
    """An extra node factory for `fly`, keeping the node it made in `nodes`."""
    def make(context):
        node = Node('lockstep_fault_client', context=context)
        nodes.append(node)
        return node
    return make


def test_reset_at_tick_k_is_bumpless_and_equals_offline_reset_there(ros_domain_id, unfaulted):
    """`~/reset` called through the service at tick 100 (the measurement of tick 100 waits for the
    service's answer, so the reset lands just before that tick's step) and loop.request_reset() at tick
    200. The command of each of the two ticks equals the one before it bit for bit (the law restarts from
    the command in force: Pi(t0) = D delta_(k-1), e2(t0) and the integral restart); before tick 100 the
    run is the unfaulted one bit for bit, and the whole run equals the offline loop reset at the same
    ticks to TOL."""
    nodes = []
    hold = lf.HoldAtTick(K, lambda: nodes[0].client.call_async(Trigger.Request()))

    def inject(rig):
        client = nodes[0].client = nodes[0].create_client(Trigger, '/rise_controller/reset')
        assert rig.spin_until(client.service_is_ready), 'no ~/reset service'
        ctl = rig.stack.controller
        rig.add(ctl, 'measured_state', hold)
        rig.add(ctl, 'measured_state', lf.AtTick(200, ctl.loop.request_reset))
    flight = lf.fly(scenario(), ros_domain_id, inject, extra_nodes=[_client_node(nodes)])
    assert hold.response.success
    assert hold.held == 1
    delta = flight.traj.delta
    assert np.array_equal(delta[K], delta[K - 1]) and np.array_equal(delta[200], delta[199])
    assert not np.array_equal(delta[K], unfaulted.traj.delta[K])
    assert lf.differing_fields(flight.traj, unfaulted.traj, rows=K) == []
    assert_counts(flight, plant_ticks=TICKS, retransmits=0, stale_commands=0)
    offline = lf.run_offline_with(scenario(), {K: lf.reset_to_previous, 200: lf.reset_to_previous})
    assert lf.max_difference(flight.traj, offline) <= TOL


def test_deactivation_sends_the_neutral_command_once_and_reactivation_resumes_from_it(ros_domain_id, unfaulted):
    """The controller deactivated at tick 100 (before the measurement of tick 100 reaches it) publishes
    the neutral command once: MODE_NEUTRAL, the default hold_filtered value, exactly the low-pass (0.5 s)
    of the active commands of ticks 0-99 (replayed from the unfaulted run), carrying the newest
    measurement's tick, 99. The lockstep plant, at tick 100, counts it stale: it is never applied, and the
    plant keeps the command of tick 99. The inactive controller answers nothing; the plant publishes tick
    100 again each retransmit period. Reactivated at the 2nd retransmit, the controller restarts the law
    from the command in force, the neutral one: the command of tick 100 equals it bit for bit, the
    repeated measurement that follows gets it again (the 2nd stale command), and the run equals the
    offline loop reset at tick 100 with the neutral command held, to TOL. (0.2 s into the flight the
    low-pass is a third of the way from its seed, the command of t0, zero by construction: about
    (-0.105, -0.041, -0.814) against (-0.316, -0.135, -2.684) in force.)"""
    neutral = lf.neutral_filter_of(unfaulted.traj.delta[:K], scenario().control_period)
    seen = {}

    def inject(rig):
        ctl = rig.stack.controller
        rig.add(ctl, 'measured_state', lf.AtTick(K, ctl.trigger_deactivate))

        def reactivate(tick):
            if tick == K and rig.times_published(K) == 1 + RETRANSMITS_WHILE_STOPPED:
                seen['inactive'] = {'applied': len(rig.commands.applied()), **lf.counters(rig.stack)}
                ctl.trigger_activate()
        rig.publication_listeners.append(reactivate)
    flight = lf.fly(scenario(), ros_domain_id, inject)
    inactive = seen['inactive']
    sent = [r for r in flight.commands if r.mode == ServoCommand.MODE_NEUTRAL]
    assert len(sent) == 1 and sent[0].delta == neutral, (sent, neutral)
    assert (sent[0].measurement_tick, sent[0].plant_tick, sent[0].applied) == (K - 1, K, False)
    assert (inactive['neutral_commands'], inactive['lifecycle'], inactive['in_force']) == (1, 'inactive', neutral)
    assert (inactive['applied'], inactive['law_steps'], inactive['plant_ticks']) == (K, K, K)
    assert inactive['held_command'] == tuple(unfaulted.traj.delta[K - 1])
    assert flight.retransmitted == {K: RETRANSMITS_WHILE_STOPPED}
    assert tuple(flight.traj.delta[K]) == neutral
    assert lf.differing_fields(flight.traj, unfaulted.traj, rows=K) == []
    assert_counts(flight, plant_ticks=TICKS, lifecycle='active', neutral_commands=1, stale_commands=2)
    assert [(r.mode, r.measurement_tick, r.plant_tick) for r in flight.commands if not r.applied] == [
        (ServoCommand.MODE_NEUTRAL, K - 1, K), (ServoCommand.MODE_ACTIVE, K, K + 1)]
    offline = lf.run_offline_with(scenario(), {K: lf.reset_to(neutral)})
    assert lf.max_difference(flight.traj, offline) <= TOL
    print(f'deactivation at tick {K}: neutral command {neutral}')


NEW_K = [3.0, 1.3, 4.75]         # README's example


def test_gain_change_at_tick_k_is_bumpless_and_equals_offline_change_there(ros_domain_id, unfaulted):
    """Through the parameter service, each set landing just before its tick's step (the measurement waits
    for the service's answer): at tick 100 a refused set (alpha[1] = 0.4 < 0.5), at tick 150 an accepted
    one (k = [3.0, 1.3, 4.75]). The refused set changes nothing: up to tick 149 the run is the unfaulted
    one bit for bit. The accepted one is bumpless: the command of tick 150 is the one the old gains give
    (Pi re-initialised for the new gains: the unfaulted command to rounding, 1e-15), that of tick 151
    differs; the run equals the offline loop changing the gains at tick 150 to TOL."""
    nodes = []

    def call(**values):
        request = SetParameters.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
        return nodes[0].client.call_async(request)
    refused_set = lf.HoldAtTick(K, lambda: call(alpha=[1.0, 0.4, 1.0]))
    accepted_set = lf.HoldAtTick(150, lambda: call(k=NEW_K))

    def inject(rig):
        client = nodes[0].client = nodes[0].create_client(SetParameters, '/rise_controller/set_parameters')
        assert rig.spin_until(client.service_is_ready), 'no parameter service'
        rig.add(rig.stack.controller, 'measured_state', refused_set)
        rig.add(rig.stack.controller, 'measured_state', accepted_set)
    flight = lf.fly(scenario(), ros_domain_id, inject, extra_nodes=[_client_node(nodes)])
    no, yes = refused_set.response.results[0], accepted_set.response.results[0]
    assert not no.successful and no.reason.startswith('alpha[1]: must be >= 0.5'), no.reason
    assert yes.successful, yes.reason
    assert lf.differing_fields(flight.traj, unfaulted.traj, rows=150) == []
    bump = float(np.max(np.abs(flight.traj.delta[150] - unfaulted.traj.delta[150])))
    assert bump <= 1e-15
    assert np.max(np.abs(flight.traj.delta[151] - unfaulted.traj.delta[151])) > 1e-6
    assert_counts(flight, plant_ticks=TICKS, retransmits=0, stale_commands=0)
    offline = lf.run_offline_with(scenario(), {150: lf.change_gains(k=NEW_K)})
    assert lf.max_difference(flight.traj, offline) <= TOL
    print(f'gain change at tick 150: |delta_new - delta_old| = {bump:.3g} at the tick')
