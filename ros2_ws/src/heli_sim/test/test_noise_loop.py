"""heli_sim.noise_loop without ROS: new ticks measured once each, retransmits answered with the same bytes,
non-finite states refused, the seeded loss, the held initial state never dropped, diagnostics."""

import math

import numpy as np

from heli_runtime.wire import StateSample, decode_state

from heli_sim.noise import SensorNoise
from heli_sim.noise_loop import NoiseLoop

SIGMA = ([1e-3, 2e-3, 3e-3], [1e-2, 2e-2, 3e-2])


def state(tick, eta=(0.1, 0.2, 0.3), eta_dot=(0.0, -0.1, 0.5)):
    msg = StateSample.blank('world')
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(tick * 2_000_000, 1_000_000_000)
    msg.tick, msg.eta, msg.eta_dot = tick, np.array(eta), np.array(eta_dot)
    return msg


def test_each_new_tick_is_one_draw_and_a_retransmit_the_same_bytes():
    loop, reference = NoiseLoop(SensorNoise(*SIGMA, seed=4)), SensorNoise(*SIGMA, seed=4)
    first = loop.on_true_state(state(1), 10)
    assert loop.on_true_state(state(1), 20) is first          # retransmitted tick: no new draw
    second = decode_state(loop.on_true_state(state(2), 30))
    for tick, data in ((1, decode_state(first)), (2, second)):
        noise = reference.sample()
        np.testing.assert_array_equal(data.eta, np.array([0.1, 0.2, 0.3]) + noise[:3])
        np.testing.assert_array_equal(data.eta_dot, np.array([0.0, -0.1, 0.5]) + noise[3:])
        assert data.tick == tick
    assert (loop.forwarded, loop.dropped, loop.received_ns) == (2, 0, 30)


def test_a_non_finite_state_is_refused_and_never_forwarded():
    warned = []
    loop = NoiseLoop(SensorNoise(*SIGMA, seed=1), warn=lambda kind, text: warned.append((kind, text)))
    assert loop.on_true_state(state(3, eta=(0.1, math.nan, 0.0)), 5) is None
    assert (loop.refused_inputs, loop.forwarded, loop.received_ns) == (1, 0, None)
    assert warned == [('non_finite', 'dropped a non-finite true state (1 so far)')]
    loop.malformed('too short')
    assert loop.malformed_inputs == 1 and warned[-1][0] == 'malformed'


def test_the_seeded_loss_spares_tick_0_and_a_dropped_tick_goes_out_on_its_retransmit():
    loop = NoiseLoop(SensorNoise(*SIGMA, seed=2), drop_fraction=1.0, drop_seed=9)
    assert loop.on_true_state(state(0), 0) is not None and loop.forwarded_initial == 1
    assert loop.on_true_state(state(1), 1) is None and loop.dropped == 1
    assert loop.on_true_state(state(1), 2) is not None          # the retransmit carries it
    half = NoiseLoop(SensorNoise(*SIGMA, seed=2), drop_fraction=0.5, drop_seed=9)
    kept = [half.on_true_state(state(k), k) is not None for k in range(1, 201)]
    rng = np.random.default_rng(9)
    assert kept == [rng.random() >= 0.5 for _ in range(200)]
    assert half.dropped == kept.count(False) and half.forwarded == kept.count(True)


def test_diagnostics_say_when_the_true_state_is_missing_or_stale():
    loop = NoiseLoop(SensorNoise(*SIGMA, seed=1))
    values, problem = loop.diagnostic_values(0)
    assert problem == 'no true state received yet' and values['age of newest true state (s)'] == 'never'
    loop.on_true_state(state(1), 1_000)
    assert loop.diagnostic_values(999_999_999 + 1_000)[1] is None
    values, problem = loop.diagnostic_values(1_000_001_000)
    assert problem == 'true state stale' and values['age of newest true state (s)'] == 1.0
    assert list(values) == ['forwarded (total)', 'forwarded initial states (tick 0)',
                            'dropped on purpose (drop_fraction)', 'refused inputs: non_finite',
                            'refused inputs: malformed', 'age of newest true state (s)']
