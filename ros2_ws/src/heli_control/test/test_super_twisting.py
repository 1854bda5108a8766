"""The super-twisting law (heli_control.laws.super_twisting): hand-worked ticks, bumpless reset and gain
change, the compiled tick equal to the reference, finite-time convergence of e2 on a double integrator
with a bounded matched disturbance, and the gains' rules. No ROS."""

import math

import numpy as np
import pytest

from heli_control.laws.law import GainError
from heli_control.laws.super_twisting.compiled import CompiledSuperTwistingController
from heli_control.laws.super_twisting.law import SuperTwistingController, SuperTwistingGains

TC = 0.002
ZERO = np.zeros(3)


def gains(**changes):
    values = dict(k1=(2.0, 0.5, 4.0), k2=(3.0, 1.0, 0.25), k3=(0.0, 1.5, 2.0), k4=(0.0, 0.5, 8.0),
                  d=(1.0, -1.0, -1.0))
    values.update(changes)
    return SuperTwistingGains.create(**values)


def test_hand_worked_ticks():
    """e2 = (0.25, -0.04, 0.0) held: the first command is the one in force (zero), v(t0) = -(k1 |e2|^(1/2)
    sgn(e2) + k3 e2); then v grows by (k2 sgn(e2) + k4 e2) Tc per tick."""
    g = gains()
    ctrl = SuperTwistingController(g, TC)
    eta_r = np.array([0.25, -0.04, 0.0])     # eta = eta_dot = eta_r_dot = 0: e1 = e2 = eta_r
    st0 = ctrl.step(0.0, ZERO, ZERO, eta_r, ZERO)
    # Twisting term: roll 2 * 0.5 = 1.0; pitch 0.5 * (-0.2) + 1.5 * (-0.04) = -0.16; yaw 0.
    np.testing.assert_allclose(st0.v, [-1.0, 0.16, 0.0], rtol=0, atol=1e-15)
    assert st0.delta.tolist() == [0.0, 0.0, 0.0] and st0.t0 == 0.0 and st0.tick == 0
    st1 = ctrl.step(TC, ZERO, ZERO, eta_r, ZERO)
    # v_1 = v_0 + (k2 sgn(e2) + k4 e2) Tc: roll -1 + 3 * 0.002; pitch 0.16 + (-1 - 0.02) * 0.002; yaw 0.
    np.testing.assert_allclose(st1.v, [-0.994, 0.16 - 0.00204, 0.0], rtol=0, atol=1e-15)
    # delta_1 = D (twisting term + v_1): roll 1 - 0.994; pitch -(-0.16 + 0.15796); yaw -(0 + 0).
    np.testing.assert_allclose(st1.delta, [0.006, 0.00204, 0.0], rtol=0, atol=1e-15)
    assert st1.tick == 1 and st1.t0 == 0.0


def test_classic_form_and_sign_matrix():
    """k3 = k4 = 0 is the classic algorithm; D flips each axis's command."""
    g = gains(k3=(0.0, 0.0, 0.0), k4=(0.0, 0.0, 0.0), d=(-1.0, 1.0, 1.0))
    ctrl = SuperTwistingController(g, TC)
    ctrl.reset((0.3, -0.2, 0.1))
    e2 = np.array([0.09, -0.16, 0.01])
    st0 = ctrl.step(0.0, ZERO, ZERO, e2, ZERO)
    assert st0.delta.tolist() == pytest.approx([0.3, -0.2, 0.1], abs=1e-15)
    st1 = ctrl.step(TC, ZERO, ZERO, e2, ZERO)
    twisting = g.k1 * np.sqrt(np.abs(e2)) * np.sign(e2)
    v1 = st0.v + g.k2 * np.sign(e2) * TC
    np.testing.assert_allclose(st1.delta, g.d * (twisting + v1), rtol=0, atol=1e-15)
    np.testing.assert_allclose(st1.delta - st0.delta, g.d * g.k2 * np.sign(e2) * TC, rtol=0, atol=1e-15)


def test_gain_change_is_bumpless_then_follows_the_new_gains():
    first, second = gains(), gains(k1=(1.0, 3.0, 0.5), k3=(2.0, 0.0, 0.0), d=(-1.0, 1.0, -1.0))
    ctrl = SuperTwistingController(first, TC)
    e2 = [np.array([0.1, -0.2, 0.3]), np.array([0.05, -0.1, 0.4]), np.array([-0.02, 0.2, 0.1])]
    steps = [ctrl.step(0.0, ZERO, ZERO, e2[0], ZERO)]
    ctrl.set_gains(second)
    steps.append(ctrl.step(TC, ZERO, ZERO, e2[1], ZERO))
    steps.append(ctrl.step(2 * TC, ZERO, ZERO, e2[2], ZERO))
    v1_old = steps[0].v + (first.k2 * np.sign(e2[0]) + first.k4 * e2[0]) * TC
    held = first.d * (first.k1 * np.sqrt(np.abs(e2[1])) * np.sign(e2[1]) + first.k3 * e2[1] + v1_old)
    np.testing.assert_allclose(steps[1].delta, held, rtol=0, atol=1e-15)
    assert steps[1].gains is second
    v2 = steps[1].v + (second.k2 * np.sign(e2[1]) + second.k4 * e2[1]) * TC
    expected = second.d * (second.k1 * np.sqrt(np.abs(e2[2])) * np.sign(e2[2]) + second.k3 * e2[2] + v2)
    np.testing.assert_allclose(steps[2].delta, expected, rtol=0, atol=1e-15)


def _drive(ctrl, rng, ticks=400, **fixed):
    out = []
    for k in range(ticks):
        if k == 150:
            ctrl.set_gains(gains(k2=(0.5, 2.0, 1.0), k4=(1.0, 0.0, 3.0), **fixed))
        if k == 300:
            ctrl.reset((0.2, -0.1, 0.05))
        eta, eta_dot, eta_r, eta_r_dot = (rng.normal(0.0, 0.3, 3) for _ in range(4))
        st = ctrl.step(k * TC, eta, eta_dot, eta_r, eta_r_dot)
        out.append(np.concatenate((st.e1, st.e2, st.v, st.delta, [st.tick, st.t0])))
    return np.array(out)


@pytest.mark.parametrize('fixed', [{}, {'windup_limit': (0.05, 0.02, 0.1)}], ids=['off', 'anti-windup'])
def test_compiled_tick_equals_the_reference_bit_for_bit(fixed):
    """Over random inputs with a gain change and a reset with a held command: every internal equal (with
    anti-windup on, at limits that v crosses: ticks held and not)."""
    reference = _drive(SuperTwistingController(gains(**fixed), TC), np.random.default_rng(5), **fixed)
    compiled = _drive(CompiledSuperTwistingController(gains(**fixed), TC), np.random.default_rng(5), **fixed)
    np.testing.assert_array_equal(compiled, reference)


def test_anti_windup_holds_v_by_hand():
    """v = 2 with e2 = 0.5 (v e2 > 0: its update drives D v further out): with windup_limit 1.5 (|v| > 1.5) v
    holds; with 2.5, or with e2 of the other sign, it integrates, (k2 sgn(e2) + k4 e2) Tc."""
    from heli_control.laws.super_twisting.compiled import super_twisting_axis
    k = (2.0, 3.0, 1.5, 4.0, -1.0)   # k1, k2, k3, k4, D
    delta = -1.0 * (2.0 * (math.sqrt(0.5) * 1.0) + 1.5 * 0.5 + 2.0)
    assert super_twisting_axis(0.5, 2.0, *k, 1.5, TC) == (delta, 2.0)
    assert super_twisting_axis(0.5, 2.0, *k, 2.5, TC) == (delta, 2.0 + (3.0 + 4.0 * 0.5) * TC)
    assert super_twisting_axis(-0.5, 2.0, *k, 1.5, TC)[1] == 2.0 + (-3.0 - 4.0 * 0.5) * TC
    # The reference class: yaw held at v = 2 tick after tick, roll and pitch (limit 0: off) integrating.
    g = gains(windup_limit=(0.0, 0.0, 1.5))
    for ctrl in (SuperTwistingController(g, TC), CompiledSuperTwistingController(g, TC)):
        ctrl.step(0.0, ZERO, ZERO, ZERO, ZERO)      # t0
        ctrl._v = np.array([0.1, 0.1, 2.0])
        eta_r = np.array([0.5, 0.5, 0.5])
        for _ in range(3):
            st = ctrl.step(TC, ZERO, ZERO, eta_r, ZERO)
        assert st.v[2] == 2.0 and ctrl._v[2] == 2.0 and ctrl._v[0] > 0.1


def test_compiled_internals_and_advance():
    ctrl = CompiledSuperTwistingController(gains(), TC)
    delta = ctrl.advance(0.0, ZERO, ZERO, np.array([0.25, -0.04, 0.0]), ZERO)
    assert delta == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(ctrl.internals()['v'], [-1.0, 0.16, 0.0], rtol=0, atol=1e-15)
    assert sorted(ctrl.internals()) == sorted(SuperTwistingController.INTERNALS)


def _double_integrator(law_gains, b, disturbance, duration=6.0, h=1e-4, substeps=10):
    """x_ddot = b u + w(t) on three independent axes, reference zero: e1 = -x, e2 = -(x_dot + x). Returns
    the times and |e2| of each control tick."""
    ctrl = SuperTwistingController(law_gains, h * substeps)
    x, xd = np.array([0.5, -0.3, 0.2]), np.array([0.0, 0.4, -0.6])
    times, s = [], []
    for k in range(int(round(duration / (h * substeps)))):
        t = k * h * substeps
        u = np.array(ctrl.advance(t, x, xd, ZERO, ZERO))
        times.append(t)
        s.append(np.abs(xd + x))
        for j in range(substeps):
            acc = b * u + disturbance(t + j * h)
            x, xd = x + h * xd, xd + h * acc
    return np.array(times), np.array(s)


def test_e2_reaches_zero_in_finite_time_under_a_bounded_matched_disturbance():
    """With the disturbance's rate bounded by L = 2 (w = sin 2t, |w_dot| <= 2) and k2 > L, the classic
    algorithm brings e2 to a band of the order of its sampling error within a few seconds and keeps it there,
    for either sign of the input gain (D = sign b); the linear law (k3 alone) stays about 0.45 to 0.68 away,
    four orders of magnitude wider."""
    def w(t):
        return np.sin(2.0 * t) * np.ones(3)
    for b in (1.0, -1.0):
        classic = gains(k1=(6.0,) * 3, k2=(10.0,) * 3, k3=(0.0,) * 3, k4=(0.0,) * 3, d=(b,) * 3)
        times, s = _double_integrator(classic, b, w)
        # Measured: |e2| below 1e-1, 1e-2, 1e-3, 2e-4 for good from 0.403, 0.484, 0.516, 0.527 s on, and at
        # most 1.52e-5 from 1 s on: the last decades take a few hundredths of a second each (an exponential
        # decay would take equal times per decade).
        last_outside = [times[np.nonzero(np.max(s, axis=1) >= band)[0][-1]] for band in (1e-1, 1e-3, 2e-4)]
        assert last_outside == pytest.approx([0.403, 0.516, 0.527], abs=1e-9), last_outside
        assert np.max(s[times >= 1.0]) < 2e-5, np.max(s[times >= 1.0])
    linear = gains(k1=(1e-9,) * 3, k2=(1e-9,) * 3, k3=(6.0,) * 3, k4=(0.0,) * 3, d=(1.0,) * 3)
    times, s = _double_integrator(linear, 1.0, w)
    assert 0.4 < np.min(np.max(s[times >= 2.0], axis=1)) and np.max(s[times >= 2.0]) < 0.7


@pytest.mark.parametrize('change, message', [
    ({'k1': (1.0, 0.0, 1.0)}, 'k1[1]: must be > 0, got 0.0'),
    ({'k2': (-1.0, 1.0, 1.0)}, 'k2[0]: must be > 0, got -1.0'),
    ({'k3': (0.0, 0.0, -0.5)}, 'k3[2]: must be >= 0, got -0.5'),
    ({'k4': (0.0, math.nan, 0.0)}, 'k4[1]: expected a finite number, got nan'),
    ({'d': (1.0, 0.5, 1.0)}, 'd[1]: expected one of -1.0, 1.0, got 0.5'),
    ({'k1': (1.0, 2.0)}, 'k1: expected a list of 3 numbers, got [1.0, 2.0]'),
])
def test_a_gain_that_breaks_its_rule_is_refused(change, message):
    with pytest.raises(GainError) as info:
        gains(**change)
    assert str(info.value) == message


def test_declared_defaults_and_replace():
    g = SuperTwistingGains.declared_defaults()
    assert g.d.tolist() == [1.0, -1.0, -1.0] and g.k1.tolist() == [0.01183, 0.1272, 3.407]
    assert (g.k2.tolist(), g.k3.tolist(), g.k4.tolist()) == ([2.914, 6.557, 9.212], [1.756, 2.158, 3.972],
                                                             [13.58, 9.591, 17.44])
    h = g.replace(k1=(2.0, 2.0, 2.0))
    assert h.k1.tolist() == [2.0, 2.0, 2.0] and h.k2.tolist() == g.k2.tolist()
    with pytest.raises(ValueError):
        g.k1[0] = 5.0
