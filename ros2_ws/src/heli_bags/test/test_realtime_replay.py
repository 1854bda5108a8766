"""heli_bags.realtime_replay on a synthetic real-time flight (no ROS): the controller's own loop
(heli_control.controller_loop, realtime) driven with a fake clock through a held initial state, a gain
change, a reset, a failsafe and its recovery, references that lag the measurements; its commands and
internals replayed from the record alone."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from heli_control.controller_loop import ControllerLoop
from heli_control.laws.registry import controller_declarations, law_named
from heli_runtime.wire import CommandSample, Stamp

from heli_bags import realtime_replay
from heli_bags.regression import _gains_of

MS = 1_000_000
PERIOD = 2 * MS                 # 500 Hz
T0 = 1_000_000 * MS             # the fake clock at activation (ns)


def _stamp(ns):
    return Stamp(*divmod(int(ns), 1_000_000_000))


def _copy_stamp(stamp):
    return Stamp(stamp.sec, stamp.nanosec)


def _reference(ns):
    t = ns * 1e-9
    a = np.array([0.1, 0.15, 0.2])
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(ns)), eta_r=a * math.sin(0.5 * t),
                           eta_r_dot=a * 0.5 * math.cos(0.5 * t), eta_r_ddot=-a * 0.25 * math.sin(0.5 * t))


def _measurement(ns, tick):
    t = ns * 1e-9
    eta = np.array([0.08 * math.sin(0.5 * t + 0.1), -0.01 + 0.1 * math.sin(0.5 * t), 0.02 * math.cos(t)])
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(ns)), eta=eta, eta_dot=0.3 * eta, tick=tick, status=0)


def fly(law_name, ticks=400):
    """The record of a synthetic real-time flight: (commands, measurements, references, internals), each a
    list in publication order, as a bag holds them."""
    law = law_named(law_name)
    settings = {**controller_declarations(law_name).defaults(), 'rate': 500.0, 'law': law_name}
    loop = ControllerLoop(False, settings, CommandSample.blank('world', 0), CommandSample.blank('world', 1))
    assert loop.configure(settings) is None
    loop.activate(T0)
    record = {'commands': [], 'measurements': [], 'references': [], 'states': []}

    def out(command):
        c = command
        record['commands'].append(SimpleNamespace(
            header=SimpleNamespace(stamp=_copy_stamp(c.header.stamp)), mode=c.mode,
            delta_lon=c.delta_lon, delta_lat=c.delta_lat, delta_ped=c.delta_ped, measurement_tick=c.measurement_tick,
            measurement_stamp=_copy_stamp(c.measurement_stamp), reference_stamp=_copy_stamp(c.reference_stamp)))

    def internals(command):
        described = loop.law.gains.describe()
        record['states'].append(SimpleNamespace(header=SimpleNamespace(stamp=_copy_stamp(command.header.stamp)),
                                                tick=loop.law.tick - 1,
                                                **{n: list(described[n]) for n in law.parameter_names
                                                   if n != 'windup_limit'}))

    changed_gain = law.gain_names[0]
    plant_tick = 0
    for k in range(ticks):
        now = T0 + k * PERIOD + 300_000
        silent = 200 <= k < 360                 # inputs stop for 0.32 s: failsafe, then recovery
        if k == 120:
            value = [2.0 * x for x in loop.law.gains.describe()[changed_gain]]
            assert loop.propose_gains({changed_gain: value}) is None
        if k == 160:
            loop.request_reset()
        if not silent:
            if k % 3 != 2:                      # every third reference is missing: the newest one is older
                ref = _reference(T0 + k * PERIOD)
                record['references'].append(ref)
                loop.on_reference(ref, now)
            plant_tick = plant_tick + 1 if k >= 5 else 0   # the plant holds its initial state 5 ticks
            meas = _measurement(T0 + k * PERIOD, plant_tick)
            record['measurements'].append(meas)
            before = loop.ticks
            command = loop.on_measurement(meas, now + 100_000)
            if command is not None:
                out(command)
                if loop.ticks != before:
                    internals(command)
        for command in loop.on_watchdog(now + PERIOD // 2):
            out(command)
            if command.mode == 0:               # a backlog's step
                internals(command)
    return law, record


@pytest.mark.parametrize('law_name', ['rise', 'super_twisting'])
def test_a_realtime_flight_replays_exactly_at_its_gains_and_differs_with_others(law_name):
    law, rec = fly(law_name)
    handed = realtime_replay.pair_commands(rec['commands'], rec['measurements'], rec['references'], rec['states'])
    neutral = sum(1 for c in rec['commands'] if c.mode == 1)
    assert neutral > 20 and len(handed) == len(rec['commands'])
    # Some steps used a reference older than their measurement: pairing by the measurement's stamp would not do.
    assert any(h.reference.header.stamp.nanosec != h.measured.header.stamp.nanosec for h in handed if h.active)

    result = realtime_replay.replay(law, 1 / 500.0, handed, lambda s: _gains_of(law, s, {}))
    assert result['max_abs_difference'] == {'delta_lon': 0.0, 'delta_lat': 0.0, 'delta_ped': 0.0}, result
    # 5 held states (the first one the activation), the reset, the recovery from the failsafe.
    assert result['restarts'] == 7 and result['gain_changes'] == 1
    assert result['ticks'] == len(rec['states']) and result['neutral_commands'] == neutral
    assert result['not_replayed'] == result['skipped_before_start'] == result['without_internals'] == 0

    name = law.gain_names[0]
    given = {name: [3.0 * x for x in rec['states'][0].__dict__[name]]}
    changed = realtime_replay.replay(law, 1 / 500.0, handed, lambda s: _gains_of(law, s, given))
    assert all(d > 1e-6 for d in changed['max_abs_difference'].values()), changed
    # Bumpless from the recorded command at each restart: the held states' commands (t0 each) are the same.
    assert changed['first_difference_ns'] == handed[5].stamp_ns and handed[5].state.tick == 1


def test_a_missing_input_stops_the_comparison_until_the_next_restart():
    law, rec = fly('rise')
    handed = realtime_replay.pair_commands(rec['commands'], rec['measurements'], rec['references'], rec['states'])
    lost = next(i for i, h in enumerate(handed) if h.active and h.state.tick == 50)
    stamp = handed[lost].command.reference_stamp
    refs = [r for r in rec['references'] if (r.header.stamp.sec, r.header.stamp.nanosec) != (stamp.sec, stamp.nanosec)]
    handed = realtime_replay.pair_commands(rec['commands'], rec['measurements'], refs, rec['states'])
    result = realtime_replay.replay(law, 1 / 500.0, handed, lambda s: _gains_of(law, s, {}))
    # The reference was the newest for one or two steps; from the first of them to the reset at tick 160.
    assert 100 < result['not_replayed'] < 120 and result['restarts'] == 7
    assert all(d == 0.0 for d in result['max_abs_difference'].values())


def test_a_definition_without_reference_stamp_is_told_apart():
    old = ('std_msgs/Header header\nfloat64 delta_lon\nbuiltin_interfaces/Time measurement_stamp\nuint64 '
           'measurement_tick\nuint8 mode\n\n================\nMSG: builtin_interfaces/Time\nint32 sec\n')
    assert realtime_replay.lacks_reference_stamp(old)
    assert not realtime_replay.lacks_reference_stamp(old.replace('uint8 mode', 'builtin_interfaces/Time '
                                                                 'reference_stamp  # which\nuint8 mode'))
