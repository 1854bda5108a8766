"""The compiled RISE tick (heli_control.laws.rise.compiled) against the reference RiseController: the same
commands and internals to the last bit, through resets with a held command, bumpless gain changes, zero
and non-finite errors."""

import math

import numpy as np
import pytest

from heli_control.laws.rise.compiled import CompiledRiseController
from heli_control.laws.rise.law import RiseController, RiseGains

TC = 0.002
FIELDS = ('e1', 'e2', 'e2_initial', 'integral_e2', 'pi', 'delta')


def _inputs(rng):
    return (rng.normal(0, 0.01, 3), rng.normal(0, 0.05, 3), rng.normal(0, 0.01, 3), rng.normal(0, 0.05, 3))


def _assert_same(a, b, k):
    assert (a.tick, a.t, a.t0, a.gains.describe()) == (b.tick, b.t, b.t0, b.gains.describe()), k
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype == np.float64 and np.array_equal(x, y, equal_nan=True), (k, name, x, y)
        assert np.array_equal(np.signbit(x), np.signbit(y)), (k, name)


@pytest.mark.parametrize('windup_limit', [None, (0.02, 0.0, 0.05)], ids=['off', 'anti-windup'])
def test_step_equals_the_reference_step_bit_for_bit(windup_limit):
    gains = RiseGains.published()
    if windup_limit is not None:   # a limit the random walk crosses: ticks held and not
        gains = gains.replace(windup_limit=windup_limit)
    compiled, python = CompiledRiseController(gains, TC), RiseController(gains, TC)
    rng = np.random.default_rng(5)
    changed = gains.replace(k=(5.6, 0.7, 9.5), alpha=(0.5, 3.0, 1.5), beta=(0.0, 2.0, 9.0), d=(-1.0, 1.0, 1.0))
    for k in range(600):
        if k == 150:
            for c in (compiled, python):
                c.set_gains(changed)
        if k == 300:
            held = python.step(k * TC, *_inputs(np.random.default_rng(1))).delta
            compiled.step(k * TC, *_inputs(np.random.default_rng(1)))
            for c in (compiled, python):
                c.reset(held)
        if k == 450:
            for c in (compiled, python):
                c.set_gains(gains)
                c.reset()     # a reset takes a pending gain change at once
        args = _inputs(rng)
        if k % 97 == 0:
            args = (args[0], args[1], args[0], args[1])   # zero error: sgn(e2) = 0, Pi unchanged
        _assert_same(compiled.step(k * TC, *args), python.step(k * TC, *args), k)


def test_advance_gives_the_steps_command_and_internals():
    gains = RiseGains.published()
    compiled, python = CompiledRiseController(gains, TC), RiseController(gains, TC)
    rng = np.random.default_rng(8)
    for k in range(200):
        if k == 100:
            for c in (compiled, python):
                c.set_gains(gains.replace(k=(1.0, 2.0, 3.0)))
        args = _inputs(rng)
        expected = python.step(k * TC, *args)
        delta = compiled.advance(k * TC, *args)
        assert type(delta) is tuple and delta == tuple(expected.delta.tolist()), k
        assert tuple(compiled.internals()) == FIELDS
        for name, row in compiled.internals().items():
            assert np.array_equal(row, getattr(expected, name)), (k, name)
        assert compiled.tick == python.tick and compiled.t0 == python.t0


def test_reference_advance_matches_its_step():
    a, b = RiseController(RiseGains.published(), TC), RiseController(RiseGains.published(), TC)
    rng = np.random.default_rng(2)
    for k in range(20):
        args = _inputs(rng)
        step = a.step(k * TC, *args)
        assert b.advance(k * TC, *args) == tuple(step.delta.tolist())
        assert tuple(b.internals()) == FIELDS
        for name, row in b.internals().items():
            assert np.array_equal(row, getattr(step, name)), (k, name)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_input_gives_what_numpy_gives(bad):
    compiled, python = CompiledRiseController(RiseGains.published(), TC), RiseController(RiseGains.published(), TC)
    with np.errstate(invalid='ignore'):
        for k in range(4):
            eta = [0.01, bad if k == 2 else 0.02, 0.03]
            _assert_same(compiled.step(k * TC, eta, [0.0] * 3, [0.0] * 3, [0.1] * 3),
                         python.step(k * TC, eta, [0.0] * 3, [0.0] * 3, [0.1] * 3), k)


def test_lists_and_tuples_are_taken_as_the_reference_takes_them():
    compiled, python = CompiledRiseController(RiseGains.published(), TC), RiseController(RiseGains.published(), TC)
    args = ([0.1, 0.2, 0.3], (0.0, 0.1, 0.0), [0.0, 0.0, 0.0], np.array([1, 2, 3]))
    _assert_same(compiled.step(0.0, *args), python.step(0.0, *args), 0)


def test_rise_axis_by_hand():
    """delta = D (K (e2 - e2(t0) + alpha I) + Pi); I += e2 T; Pi += beta sgn(e2) T."""
    from heli_control.laws.rise.compiled import rise_axis
    # e2 = 0.5, e2(t0) = 0.1, I = 2.0, Pi = -0.25; K = 3, beta = 4, alpha = 0.75, D = -1, no anti-windup, T = 0.002
    delta, integral, pi = rise_axis(0.5, 0.1, 2.0, -0.25, 3.0, 4.0, 0.75, -1.0, 0.0, 0.002)
    assert delta == -1.0 * (3.0 * (0.5 - 0.1 + 0.75 * 2.0)) + -1.0 * -0.25
    assert abs(delta - (-5.45)) < 1e-12
    assert integral == 2.0 + 0.5 * 0.002 and pi == -0.25 + 4.0 * 0.002
    assert rise_axis(-0.5, 0.0, 0.0, 0.0, 1.0, 4.0, 0.5, 1.0, 0.0, 0.002)[2] == -4.0 * 0.002


def test_anti_windup_holds_the_integrators_by_hand():
    """The same tick with windup_limit L: the integrators' part of the command is
    w = D (K (alpha I - e2(t0)) + Pi) = -(3 (0.75 * 2 - 0.1)) + 0.25 = -3.95; w D e2 = 1.975 > 0 (the update
    drives it further out). |w| > L = 3: I and Pi hold; L = 4: they integrate; e2 of the other sign
    (the update drives it back in): they integrate whatever L."""
    from heli_control.laws.rise.compiled import rise_axis
    args = (0.1, 2.0, -0.25, 3.0, 4.0, 0.75, -1.0)
    delta, integral, pi = rise_axis(0.5, *args, 3.0, 0.002)
    assert (delta, integral, pi) == (rise_axis(0.5, *args, 0.0, 0.002)[0], 2.0, -0.25)
    assert rise_axis(0.5, *args, 4.0, 0.002)[1:] == (2.0 + 0.5 * 0.002, -0.25 + 4.0 * 0.002)
    assert rise_axis(-0.5, *args, 3.0, 0.002)[1:] == (2.0 - 0.5 * 0.002, -0.25 - 4.0 * 0.002)
    # The reference class on the same numbers (yaw axis; the other two axes off): one tick from t0 builds
    # e2(t0) = 0.1 and I = 0.1 T; the held tick keeps I and Pi where they are.
    gains = RiseGains.create(k=[1.0, 1.0, 3.0], beta=[1.0, 1.0, 4.0], alpha=[1.0, 1.0, 0.75], d=[1, 1, -1],
                             windup_limit=[0.0, 0.0, 3.0])
    for law in (RiseController(gains, 0.002), CompiledRiseController(gains, 0.002)):
        law._integral, law._pi, law._e2_initial, law.t0 = np.array([0, 0, 2.0]), np.array([0, 0, -0.25]), \
            np.array([0, 0, 0.1]), 0.0
        step = law.step(0.002, [0.0, 0.0, -0.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        assert step.e2[2] == 0.5 and step.delta[2] == delta
        assert law._integral.tolist() == [0.0, 0.0, 2.0] and law._pi.tolist() == [0.0, 0.0, -0.25]
