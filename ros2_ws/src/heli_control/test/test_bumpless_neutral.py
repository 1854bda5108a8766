"""Bumpless transfer of the RISE law (reset from the command in force, gain changes without a step) and
the failsafe's neutral command (heli_control.neutral)."""

import math

import numpy as np
import pytest

from heli_control.laws.rise.law import RiseController, RiseGains
from heli_control.neutral import NeutralCommand

TC = 0.002
RNG = np.random.default_rng(3)


def _random_inputs(n):
    return [(k * TC, RNG.normal(0, 0.01, 3), RNG.normal(0, 0.05, 3), RNG.normal(0, 0.01, 3),
             RNG.normal(0, 0.05, 3)) for k in range(n)]


def test_reset_with_hold_starts_from_the_command_in_force():
    ctrl = RiseController(RiseGains.published(), TC)
    inputs = _random_inputs(60)
    for args in inputs[:50]:
        held = ctrl.step(*args).delta
    assert np.any(held != 0)
    ctrl.reset(held)
    first = ctrl.step(*inputs[50])
    assert first.tick == 0 and first.t0 == inputs[50][0]
    np.testing.assert_array_equal(first.integral_e2, np.zeros(3))
    np.testing.assert_allclose(first.delta, held, rtol=0, atol=1e-15)
    np.testing.assert_allclose(first.pi, RiseGains.published().d * held, rtol=0, atol=0)
    # From there on the law acts on the error as usual: the next command differs from the first by the
    # law's own increment, D K (e2_1 - e2_0 + alpha e2_0 Tc) + D beta sgn(e2_0) Tc.
    g = ctrl.gains
    second = ctrl.step(*inputs[51])
    increment = g.d * g.k * (second.e2 - first.e2 + g.alpha * first.e2 * TC) + g.d * g.beta * np.sign(first.e2) * TC
    np.testing.assert_allclose(second.delta - first.delta, increment, rtol=1e-12, atol=1e-15)


def test_reset_without_hold_is_the_papers_zero_start():
    ctrl = RiseController(RiseGains.published(), TC)
    for args in _random_inputs(20):
        ctrl.step(*args)
    ctrl.reset()
    first = ctrl.step(*_random_inputs(1)[0])
    np.testing.assert_array_equal(first.delta, np.zeros(3))


def test_reset_refuses_a_non_finite_hold():
    ctrl = RiseController(RiseGains.published(), TC)
    with pytest.raises(ValueError, match=r'reset hold command: expected 3 finite servo values, got \[0.0, nan, 0.0\]'):
        ctrl.reset([0.0, math.nan, 0.0])


@pytest.mark.parametrize('change', [
    {'k': (5.6, 2.6, 9.5)}, {'alpha': (0.5, 3.0, 1.5)}, {'beta': (0.0, 0.0, 0.0)}, {'d': (-1.0, 1.0, 1.0)},
    {'k': (0.1, 0.1, 0.1), 'alpha': (10.0, 10.0, 10.0), 'beta': (9.0, 0.1, 1.0), 'd': (1.0, 1.0, 1.0)}])
def test_gain_change_moves_no_servo_at_the_tick_it_takes_effect(change):
    """At the tick of the change, the command equals the one the old gains give for the same input."""
    inputs = _random_inputs(100)
    plain = RiseController(RiseGains.published(), TC)
    bumpless = RiseController(RiseGains.published(), TC)
    for args in inputs[:80]:
        plain.step(*args)
        bumpless.step(*args)
    new = RiseGains.published().replace(**change)
    bumpless.set_gains(new)
    at_change = bumpless.step(*inputs[80])
    old_gains_would = plain.step(*inputs[80])
    np.testing.assert_allclose(at_change.delta, old_gains_would.delta, rtol=0, atol=1e-12)
    assert at_change.gains is new
    # Afterwards the new gains act: the increment per tick is the new law's.
    nxt = bumpless.step(*inputs[81])
    g = new
    increment = (g.d * g.k * (nxt.e2 - at_change.e2 + g.alpha * at_change.e2 * TC)
                 + g.d * g.beta * np.sign(at_change.e2) * TC)
    np.testing.assert_allclose(nxt.delta - at_change.delta, increment, rtol=1e-12, atol=1e-14)


def test_gain_change_then_reset_takes_the_new_gains_and_the_hold():
    ctrl = RiseController(RiseGains.published(), TC)
    for args in _random_inputs(10):
        ctrl.step(*args)
    new = RiseGains.published().replace(d=(-1.0, -1.0, 1.0))
    ctrl.set_gains(new)
    ctrl.reset([0.3, -0.2, 1.0])
    assert ctrl.gains is new
    first = ctrl.step(*_random_inputs(1)[0])
    np.testing.assert_allclose(first.delta, [0.3, -0.2, 1.0], rtol=0, atol=1e-15)


# ----- neutral command -----

def test_hold_filtered_is_the_first_order_low_pass_of_the_active_commands():
    tau, dt = 0.5, 0.002
    neutral = NeutralCommand('hold_filtered', trim=(1.0, 2.0, 3.0), time_constant=tau)
    np.testing.assert_array_equal(neutral.value(), [1.0, 2.0, 3.0])   # no active command yet: the trim
    neutral.observe([0.0, 0.0, 0.0], dt)
    np.testing.assert_array_equal(neutral.value(), [0.0, 0.0, 0.0])   # the first command starts the filter
    n = int(round(tau / dt))
    for _ in range(n):
        neutral.observe([1.0, -2.0, 4.0], dt)
    # A step input reaches 1 - exp(-1) of its height after one time constant.
    np.testing.assert_allclose(neutral.value(), (1 - math.exp(-1)) * np.array([1.0, -2.0, 4.0]), rtol=1e-12)


def test_hold_filtered_averages_out_an_oscillation():
    """A command oscillating at 10 rad/s around a mean: the filter's value stays near the mean (first
    order, tau 0.5 s: the oscillation attenuated by 1/sqrt(1 + 25), about 0.2)."""
    neutral = NeutralCommand('hold_filtered', time_constant=0.5)
    mean = np.array([-0.31, -0.08, -2.4])
    for k in range(5000):
        t = k * 0.002
        neutral.observe(mean + np.array([0.5, 0.2, 3.0]) * math.sin(10 * t), 0.002)
    assert np.all(np.abs(neutral.value() - mean) <= 0.2 * np.array([0.5, 0.2, 3.0]) + 1e-3)


def test_centre_and_trim_modes():
    for mode, expected in (('centre', [0.0, 0.0, 0.0]), ('trim', [0.1, 0.2, 0.3])):
        neutral = NeutralCommand(mode, trim=(0.1, 0.2, 0.3))
        neutral.observe([5.0, 5.0, 5.0], 0.002)
        np.testing.assert_array_equal(neutral.value(), expected)


@pytest.mark.parametrize('kwargs, message', [
    ({'mode': 'hover'}, "neutral_mode: expected one of hold_filtered, centre, trim, got 'hover'"),
    ({'time_constant': 0.0}, 'neutral_time_constant: expected a positive number of seconds, got 0.0'),
    ({'trim': (0.0, 1.0)}, r'neutral_command: expected 3 finite servo values, got \[0.0, 1.0\]'),
])
def test_bad_neutral_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NeutralCommand(**kwargs)


def test_the_low_pass_gain_follows_a_change_of_dt_or_of_the_time_constant():
    """The filter's gain 1 - exp(-dt / tau) is kept between ticks only while dt and tau stay: a new control
    period or a run-time change of neutral_time_constant takes effect at the next command, exactly."""
    n = NeutralCommand(time_constant=0.5)
    assert n.mode == 'hold_filtered' and n.trim.tolist() == [0.0, 0.0, 0.0] and n.value().tolist() == [0.0] * 3
    n.observe((1.0, -2.0, 4.0), 0.002)            # the first command starts the filter
    expected = np.array([1.0, -2.0, 4.0])
    for dt, tau in ((0.002, 0.5), (0.002, 0.5), (0.004, 0.5), (0.004, 0.1), (0.001, 2.0)):
        n.time_constant = tau
        u = np.array([3.0, 1.0, -1.0])
        n.observe(tuple(u), dt)
        a = 1.0 - math.exp(-dt / tau)
        expected = expected + a * (u - expected)
        np.testing.assert_array_equal(n.value(), expected)
