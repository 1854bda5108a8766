"""heli_testing.lockstep_faults without a ROS graph: the taps and their rules on serialized samples handed to
a stand-in subscription, the crafted samples, the offline loop with edits. The rules in a flying stack:
heli_bringup/test/test_lockstep_faults.py."""

import math

import numpy as np
import pytest
from rclpy.task import Future

from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline
from heli_runtime import wire
from heli_runtime.wire import WireFormatError

from heli_testing import lockstep_faults as lf

TICK_NS = 2_000_000


class FakeSubscription:
    def __init__(self, topic_name, callback):
        self.topic_name = topic_name
        self.callback = callback


class FakeNode:
    """A node with one subscription per topic whose callback keeps the ticks of what it gets."""

    def __init__(self, *topics):
        self.got = []
        self.subscriptions = [FakeSubscription(f'/{topic}', self.got.append) for topic in topics]

    def get_name(self):
        return 'fake'

    def ticks(self):
        return [lf.tick_of(data, TICK_NS) for data in self.got]


def state(tick, eta=(0.1, 0.2, 0.3)):
    sample = wire.StateSample.blank('world')
    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(tick * TICK_NS, lf.NS_PER_S)
    sample.eta, sample.eta_dot, sample.tick = eta, (0.0, 0.0, 0.0), tick
    return wire.encode_state(sample)


def reference(tick):
    return wire.reference_bytes('', tick * TICK_NS, [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def tapped(*rules):
    node = FakeNode('measured_state')
    tap = lf.Tap(node, 'measured_state', TICK_NS)
    for rule in rules:
        tap.add(rule)
    return node, tap


def test_tick_of_a_sample_and_of_bytes_without_one():
    assert lf.tick_of(state(7), TICK_NS) == 7
    assert lf.tick_of(reference(123), TICK_NS) == 123
    assert lf.tick_of(wire.reference_bytes('', 7 * TICK_NS + 1, [0.0] * 9), TICK_NS) is None   # off the grid
    assert lf.tick_of(state(7)[:6], TICK_NS) is None
    assert lf.tick_of(lf.unknown_encapsulation(state(7)), TICK_NS) is None


def test_subscription_is_found_by_the_last_name_of_its_topic():
    node = FakeNode('measured_state', 'reference')
    assert lf.subscription(node, 'reference') is node.subscriptions[1]
    with pytest.raises(LookupError, match=r"fake: 0 subscriptions on 'true_state' \(it has \['/measured_state', "
                                          r"'/reference'\]\)"):
        lf.subscription(node, 'true_state')


def test_a_tap_without_rules_hands_every_sample_on_and_counts_it():
    node, tap = tapped()
    for k in range(3):
        tap.sub.callback(state(k))
    assert node.ticks() == [0, 1, 2] and (tap.received, tap.delivered) == (3, 3)


def test_drop_first_drops_only_the_first_delivery_of_its_ticks():
    rule = lf.DropFirst((1, 2))
    node, tap = tapped(rule)
    for k in (0, 1, 1, 2, 3, 2):
        tap.on_data(state(k))
    assert node.ticks() == [0, 1, 3, 2] and rule.dropped == [1, 2]
    assert (tap.received, tap.delivered) == (6, 4)


def test_replace_first_replaces_the_first_delivery_only():
    rule = lf.ReplaceFirst((1,), lf.nan_measurement)
    node, _ = tapped(rule)
    for k in (1, 1):
        node.subscriptions[0].callback(state(k))
    first, second = (wire.decode_state(data) for data in node.got)
    assert math.isnan(first.eta[1]) and first.tick == 1 and list(first.eta)[::2] == [0.1, 0.3]
    assert list(second.eta) == [0.1, 0.2, 0.3] and rule.replaced == [1]


@pytest.mark.parametrize('before, order', [(True, ['extra', 'real']), (False, ['real', 'extra'])])
def test_inject_hands_extra_samples_on_before_or_after_the_real_one_once(before, order):
    rule = lf.Inject((2,), lambda data: [lf.truncated(data)], before=before)
    node, tap = tapped(rule)
    for k in (1, 2, 2):
        tap.on_data(state(k))
    kinds = ['extra' if len(data) == 40 else 'real' for data in node.got[1:3]]
    assert kinds == order and rule.sent == 1 and len(node.got) == 4


def test_flood_sends_copies_then_the_samples_of_the_ticks_before():
    rule = lf.Flood((3, 4), duplicates=2, back=(1, 2))
    node, tap = tapped(rule)
    for k in range(6):
        tap.on_data(state(k))
    assert node.ticks() == [0, 1, 2, 3, 3, 3, 2, 1, 4, 4, 4, 3, 2, 5]
    assert (rule.duplicated, rule.replayed) == (4, 4)
    # A retransmitted (repeated) tick of the range is handed on once, not flooded again.
    tap.on_data(state(4))
    assert node.ticks()[-1] == 4 and len(node.got) == 15


def test_gate_drops_from_its_tick_until_opened():
    gate = lf.Gate(2)
    node, tap = tapped(gate)
    for k in (0, 1, 2, 3, 2):
        tap.on_data(state(k))
    tap.on_data(b'\x00\x01')                     # no stamp: dropped too while closed
    gate.open()
    tap.on_data(state(2))
    assert node.ticks() == [0, 1, 2] and gate.dropped == 4


def test_at_tick_acts_once_before_the_first_delivery_of_its_tick():
    calls = []
    node, tap = tapped(lf.AtTick(1, lambda: calls.append(len(node.got))))
    for k in (0, 1, 1, 2):
        tap.on_data(state(k))
    assert calls == [1] and node.ticks() == [0, 1, 1, 2]


def test_hold_at_tick_holds_its_tick_and_what_follows_until_the_call_answers():
    future = Future()
    rule = lf.HoldAtTick(1, lambda: future)
    node, tap = tapped(rule)
    for k in (0, 1, 1, 2):
        tap.on_data(state(k))
    assert node.ticks() == [0] and rule.held == 3
    future.set_result('answer')
    assert node.ticks() == [0, 1, 1, 2] and rule.response == 'answer'
    tap.on_data(state(1))                        # after the call: handed on at once
    assert node.ticks()[-1] == 1 and rule.held == 3


def test_rules_run_in_order_and_an_injected_sample_meets_the_later_rules():
    drop = lf.DropFirst((5,))
    node, tap = tapped(lf.Inject((1,), lambda data: [state(5)]), drop)
    for k in (0, 1):
        tap.on_data(state(k))
    assert node.ticks() == [0, 1] and drop.dropped == [5]


class FakePlantLoop:
    def __init__(self):
        self.control_tick = 0


class FakePlant:
    def __init__(self):
        self.loop = FakePlantLoop()

    def on_command(self, data):
        """Advances a tick on the command answering the current one, as the lockstep plant."""
        try:
            msg = wire.decode_command(data)
        except WireFormatError:
            return
        if msg.measurement_tick == self.loop.control_tick:
            self.loop.control_tick += 1


def command(tick, values=(0.1, -0.2, 0.3), mode=0):
    sample = wire.CommandSample.blank('world', mode)
    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(tick * TICK_NS, lf.NS_PER_S)
    sample.measurement_tick = tick
    sample.delta_lon, sample.delta_lat, sample.delta_ped = values
    return wire.encode_command(sample)


def test_command_log_records_what_the_plant_got_and_whether_it_applied_it():
    plant = FakePlant()
    log = lf.CommandLog(plant)
    for data in (command(0), command(0), lf.truncated(command(1), 30), command(1, mode=1)):
        log(lf.tick_of(data, TICK_NS), data, plant.on_command)
    assert [(r.measurement_tick, r.plant_tick, r.applied, r.mode) for r in log.received] == [
        (0, 0, True, 0), (0, 1, False, 0), (None, 1, False, None), (1, 1, True, 1)]
    assert log.received[0].delta == (0.1, -0.2, 0.3)
    assert len(log.applied()) == 2 and len(log.not_applied()) == 2


def test_repeats_counts_each_tick_after_its_first():
    assert lf.repeats([0, 1, 1, 2, 1, 3]) == {1: 2}
    assert lf.repeats([]) == {}


def test_crafted_samples():
    nan = wire.decode_reference(lf.nan_reference(reference(4)))
    assert math.isnan(nan.eta_r_dot[0]) and wire.serialized_stamp_ns(lf.nan_reference(reference(4))) == 4 * TICK_NS
    moved = wire.decode_state(lf.restamped_state(state(4), 9, TICK_NS, status=1))
    assert (moved.tick, moved.status, wire.serialized_stamp_ns(lf.restamped_state(state(4), 9, TICK_NS))) == (
        9, 1, 9 * TICK_NS)
    jumped = wire.decode_reference(lf.restamped_reference(reference(4), 5, TICK_NS, jump=(0.0, 0.0, 0.5)))
    assert list(jumped.eta_r) == [0.1, 0.2, 0.3 + 0.5] and lf.tick_of(lf.restamped_reference(reference(4), 5, TICK_NS),
                                                                       TICK_NS) == 5
    nan_cmd = wire.decode_command(lf.nan_command(command(3)))
    assert math.isnan(nan_cmd.delta_lat) and (nan_cmd.delta_lon, nan_cmd.measurement_tick) == (0.1, 3)
    for bad in (lf.truncated(state(1)), lf.unknown_encapsulation(state(1))):
        with pytest.raises(WireFormatError):
            wire.decode_state(bad)


def test_neutral_filter_of_is_the_controllers_low_pass():
    from heli_control.neutral import NeutralCommand
    rows = np.array([[1.0, 2.0, 3.0], [2.0, 0.0, -1.0], [0.5, 0.5, 0.5]])
    expected = NeutralCommand('hold_filtered', time_constant=0.5)
    for row in rows:
        expected.observe(tuple(row), 0.002)
    assert lf.neutral_filter_of(rows, 0.002) == tuple(expected.value().tolist())


@pytest.fixture(scope='module')
def short():
    return load_scenario('paper', {'duration': 0.2})


def test_offline_with_no_edits_is_run_offline_bit_for_bit(short):
    assert lf.differing_fields(lf.run_offline_with(short), run_offline(short)) == []


def test_offline_reset_is_bumpless_and_gain_change_changes_the_next_tick(short):
    base = run_offline(short)
    reset = lf.run_offline_with(short, {40: lf.reset_to_previous})
    assert np.array_equal(reset.delta[40], reset.delta[39])
    assert lf.differing_fields(reset, base, rows=40) == []
    held = lf.run_offline_with(short, {40: lf.reset_to((0.5, -0.5, 1.0))})
    assert held.delta[40].tolist() == [0.5, -0.5, 1.0]
    gains = lf.run_offline_with(short, {40: lf.change_gains(k=[3.0, 1.3, 4.75])})
    assert lf.differing_fields(gains, base, rows=40) == []
    assert np.max(np.abs(gains.delta[40] - base.delta[40])) <= 1e-15
    assert np.max(np.abs(gains.delta[41] - base.delta[41])) > 1e-6


def test_differing_fields_and_max_difference(short):
    base = run_offline(short)
    other = lf.run_offline_with(short, {40: lf.reset_to_previous})
    # The reset changes the command of tick 40, and so the states from tick 41 on (t, eta_r: the same).
    assert lf.differing_fields(base, other) == [('eta', 41), ('eta_dot', 41), ('delta', 40), ('eta_measured', 41),
                                                ('eta_dot_measured', 41)]
    assert lf.differing_fields(base, base.window(end=0.1)) == [('length', len(base.window(end=0.1).t))]
    assert lf.max_difference(base, base) == 0.0 and lf.max_difference(base, other) > 0.0
    assert lf.max_difference(base, other, rows=slice(0, 40)) == 0.0
