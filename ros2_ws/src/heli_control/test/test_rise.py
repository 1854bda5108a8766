"""The discrete RISE/SDU law (docs/model.md, "Controller"): hand-computed ticks, reset, gain changes, gain rules."""

import dataclasses
import math

import numpy as np
import pytest

from heli_control.laws.rise.law import GAIN_NAMES, GainError, RiseController, RiseGains, gain_rules

TC = 0.01
# Constant errors: eta = eta_dot = 0, so e1 = eta_r and e2 = eta_r_dot + eta_r.
ETA_R = np.array([0.1, 0.2, -0.3])
ETA_R_DOT = np.array([0.01, -0.5, 0.02])
E2 = np.array([0.11, -0.3, -0.28])          # signs (+, -, -)
ZERO = np.zeros(3)


def simple_gains():
    return RiseGains.create(k=(2.0, 3.0, 4.0), beta=(1.0, 1.0, 1.0), alpha=(1.0, 1.0, 1.0), d=(1.0, -1.0, -1.0))


def test_first_three_ticks_by_hand():
    ctrl = RiseController(simple_gains(), TC)
    steps = [ctrl.step(k * TC, ZERO, ZERO, ETA_R, ETA_R_DOT) for k in range(3)]

    # Tick 0: delta_0 = D K (e2_0 - e2_0 + alpha * 0) + D * 0 = 0 exactly.
    assert steps[0].delta.tolist() == [0.0, 0.0, 0.0]
    # Tick 1: I_1 = e2 Tc, Pi_1 = beta sgn(e2) Tc:
    #   roll   +1 * 2 * 0.11 * 0.01 + 1 * (+1) * 0.01 = 0.0122
    #   pitch  -1 * 3 * -0.3 * 0.01 - 1 * (-1) * 0.01 = 0.019
    #   yaw    -1 * 4 * -0.28 * 0.01 - 1 * (-1) * 0.01 = 0.0212
    assert steps[1].delta.tolist() == pytest.approx([0.0122, 0.019, 0.0212], rel=1e-15)
    # Tick 2: twice the integrals.
    assert steps[2].delta.tolist() == pytest.approx([0.0244, 0.038, 0.0424], rel=1e-15)

    for k, st in enumerate(steps):
        assert st.tick == k
        assert st.t == k * TC
        assert st.t0 == 0.0
        assert st.e1.tolist() == pytest.approx(ETA_R.tolist(), rel=1e-15)
        assert st.e2.tolist() == pytest.approx(E2.tolist(), rel=1e-15)
        assert st.e2_initial.tolist() == pytest.approx(E2.tolist(), rel=1e-15)
        assert st.integral_e2.tolist() == pytest.approx((k * TC * E2).tolist(), rel=1e-15, abs=0)
        assert st.pi.tolist() == pytest.approx((k * TC * np.array([1.0, -1.0, -1.0])).tolist(), rel=1e-15,
                                               abs=0)


def _law_from_the_spec(gains, period, e2_sequence):
    """docs/model.md, "Discrete form", written out per axis:

    delta_k = D K (e2_k - e2_0 + alpha I_k) + D Pi_k;  I_(k+1) = I_k + e2_k Tc;  Pi_(k+1) = Pi_k + beta sgn(e2_k) Tc
    """
    out = []
    integral = [0.0, 0.0, 0.0]
    pi = [0.0, 0.0, 0.0]
    e2_0 = e2_sequence[0]
    for e2 in e2_sequence:
        delta = []
        for i in range(3):
            delta.append(gains.d[i] * gains.k[i] * (e2[i] - e2_0[i] + gains.alpha[i] * integral[i])
                         + gains.d[i] * pi[i])
        out.append(delta)
        for i in range(3):
            integral[i] += e2[i] * period
            value = float(e2[i])
            sgn = (value > 0) - (value < 0)
            pi[i] += gains.beta[i] * sgn * period
    return np.array(out)


def test_varying_errors_and_distinct_gains_follow_the_discrete_law():
    gains = RiseGains.create(k=(2.0, 3.0, 4.0), beta=(0.5, 2.0, 3.0), alpha=(1.5, 0.5, 2.0), d=(-1.0, 1.0, -1.0))
    period = 0.004
    rng = np.random.default_rng(3)
    n = 40
    eta = rng.normal(0.0, 0.2, (n, 3))
    eta_dot = rng.normal(0.0, 0.5, (n, 3))
    eta_r = rng.normal(0.0, 0.2, (n, 3))
    eta_r_dot = rng.normal(0.0, 0.5, (n, 3))
    e2 = (eta_r_dot - eta_dot) + (eta_r - eta)
    ctrl = RiseController(gains, period)
    got = np.array([ctrl.step(k * period, eta[k], eta_dot[k], eta_r[k], eta_r_dot[k]).delta for k in range(n)])
    expected = _law_from_the_spec(gains, period, e2)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
    # The law must actually depend on each term: the sequence is far from trivial.
    assert np.min(np.abs(got[1:])) > 0.0


def test_sign_of_zero_error_leaves_pi_unchanged():
    gains = RiseGains.create(k=(1.0, 1.0, 1.0), beta=(5.0, 5.0, 5.0), alpha=(1.0, 1.0, 1.0), d=(1.0, 1.0, 1.0))
    ctrl = RiseController(gains, TC)
    eta_r = np.array([0.0, 0.1, -0.1])
    for k in range(3):
        st = ctrl.step(k * TC, ZERO, ZERO, eta_r, ZERO)
    assert st.pi.tolist() == pytest.approx([0.0, 2 * 5.0 * TC, -2 * 5.0 * TC], rel=1e-15)


def test_t0_is_the_first_tick_time():
    ctrl = RiseController(simple_gains(), TC)
    assert ctrl.active_since is None
    ctrl.step(3.5, ZERO, ZERO, ETA_R, ETA_R_DOT)
    st = ctrl.step(3.51, ZERO, ZERO, ETA_R, ETA_R_DOT)
    assert ctrl.active_since == 3.5
    assert st.t0 == 3.5
    assert st.t == 3.51


def test_reset_restarts_t0_and_the_integrators():
    ctrl = RiseController(simple_gains(), TC)
    for k in range(5):
        ctrl.step(k * TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
    ctrl.reset()
    assert ctrl.active_since is None
    # A different constant error after the reset: e2(t0) is taken again, integrals restart from zero.
    eta_r = np.array([-0.2, 0.05, 0.1])
    e2 = eta_r  # eta_r_dot = 0
    st0 = ctrl.step(7.0, ZERO, ZERO, eta_r, ZERO)
    assert st0.tick == 0
    assert st0.t0 == 7.0
    assert st0.delta.tolist() == [0.0, 0.0, 0.0]
    assert st0.integral_e2.tolist() == [0.0, 0.0, 0.0]
    assert st0.pi.tolist() == [0.0, 0.0, 0.0]
    assert st0.e2_initial.tolist() == pytest.approx(e2.tolist(), rel=1e-15)
    st1 = ctrl.step(7.01, ZERO, ZERO, eta_r, ZERO)
    # delta_1 = D K alpha e2 Tc + D beta sgn(e2) Tc with the new e2:
    #   roll   2 * -0.2 * 0.01 + (-1) * 0.01 = -0.014
    #   pitch  -(3 * 0.05 * 0.01) - (+1) * 0.01 = -0.0115
    #   yaw    -(4 * 0.1 * 0.01) - (+1) * 0.01 = -0.014
    assert st1.delta.tolist() == pytest.approx([-0.014, -0.0115, -0.014], rel=1e-14)
    assert st1.t0 == 7.0


def test_set_gains_is_bumpless_keeps_the_integral_and_takes_effect_at_the_next_step():
    first = simple_gains()
    second = RiseGains.create(k=(1.0, 5.0, 0.5), beta=(2.0, 0.0, 3.0), alpha=(2.0, 1.0, 0.5), d=(-1.0, -1.0, 1.0))
    ctrl = RiseController(first, TC)
    for k in range(2):
        ctrl.step(k * TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
    ctrl.set_gains(second)
    assert ctrl.gains is first                       # not before the next step
    st = ctrl.step(2 * TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
    sgn = np.sign(E2)
    # The integral carries over (I_2 = 2 e2 Tc); the command at the change is the one the first gains
    # give: D K alpha I_2 + D Pi_2 with Pi_2 = 2 beta_first sgn Tc (e2 - e2(t0) = 0 here).
    integral = 2 * TC * E2
    old_pi = 2 * TC * first.beta * sgn
    held = first.d * first.k * first.alpha * integral + first.d * old_pi
    np.testing.assert_allclose(st.integral_e2, integral, rtol=1e-15, atol=0)
    np.testing.assert_allclose(st.delta, held, rtol=1e-14, atol=1e-17)
    assert st.t0 == 0.0
    assert st.gains is second
    # Pi re-initialised so that the new gains give that command: Pi' = D' delta - K' alpha' I.
    pi = second.d * held - second.k * second.alpha * integral
    np.testing.assert_allclose(st.pi, pi, rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(second.d * second.k * second.alpha * integral + second.d * st.pi, st.delta,
                               rtol=1e-14, atol=1e-17)
    # The next Pi update uses the new beta (beta_pitch = 0: Pi_pitch stops growing).
    st3 = ctrl.step(3 * TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
    np.testing.assert_allclose(st3.pi, pi + second.beta * sgn * TC, rtol=1e-14, atol=1e-17)
    assert st3.pi[1] == st.pi[1]
    np.testing.assert_allclose(st3.integral_e2, 3 * TC * E2, rtol=1e-15, atol=0)


def test_step_outputs_are_not_mutated_by_later_ticks():
    ctrl = RiseController(simple_gains(), TC)
    st1 = None
    for k in range(3):
        st = ctrl.step(k * TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
        if k == 1:
            st1 = st
            saved = (st.integral_e2.copy(), st.pi.copy(), st.delta.copy())
    np.testing.assert_array_equal(st1.integral_e2, saved[0])
    np.testing.assert_array_equal(st1.pi, saved[1])
    np.testing.assert_array_equal(st1.delta, saved[2])


# ----- gains -----

def _message(**kwargs):
    values = dict(k=(2.8, 1.3, 4.75), beta=(3.6, 1.5, 4.2), alpha=(1.0, 1.0, 1.0), d=(1.0, -1.0, -1.0))
    values.update(kwargs)
    with pytest.raises(GainError) as info:
        RiseGains.create(**values)
    return str(info.value)


@pytest.mark.parametrize('gains, message', [
    ({'k': (2.8, 0.0, 4.75)}, 'k[1]: must be > 0, got 0.0'),
    ({'beta': (3.6, 1.5, -1e-12)}, 'beta[2]: must be >= 0, got -1e-12'),
    ({'alpha': (0.4999, 1.0, 1.0)}, 'alpha[0]: must be >= 0.5, got 0.4999'),
    ({'d': (1.0, 0.0, -1.0)}, 'd[1]: expected one of -1.0, 1.0, got 0.0'),
    ({'k': (2.8, 1.3)}, 'k: expected a list of 3 numbers, got [2.8, 1.3]'),
    ({'alpha': ('one', 1.0, 1.0)}, "alpha: expected a list of 3 numbers, got ('one', 1.0, 1.0)"),
    ({'beta': (3.6, math.inf, 4.2)}, 'beta[1]: expected a finite number, got inf'),
])
def test_a_gain_that_breaks_its_declared_rule_is_refused_by_name_index_and_value(gains, message):
    # The node's parameter refusal has the same words: one rule, one message.
    assert _message(**gains) == message


def test_the_gain_rules_are_the_rise_controller_parameters():
    from heli_control.laws.registry import controller_declarations
    node = controller_declarations('rise')
    assert {name: rule for name, rule in gain_rules().items()} == {name: node[name] for name in GAIN_NAMES}
    # At the bounds themselves: K just above 0, beta 0, alpha 1/2 are gains.
    g = RiseGains.create(k=(1e-12, 1.0, 1.0), beta=(0.0, 0.0, 0.0), alpha=(0.5, 0.5, 0.5), d=(-1.0, 1.0, -1.0))
    assert g.alpha.tolist() == [0.5, 0.5, 0.5] and g.k[0] == 1e-12


def test_gain_error_messages_show_plain_numbers():
    # The message is for a user (it reaches the command line through the scenario loader): the value
    # must read as a number, not as a numpy repr such as 'np.float64(0.0)'.
    cases = [{'k': (2.8, 0.0, 4.75)}, {'beta': (-0.1, 1.5, 4.2)}, {'alpha': (1.0, 1.0, 0.4)},
             {'d': (0.5, -1.0, -1.0)}, {'k': (math.nan, 1.3, 4.75)}]
    messages = [_message(**kwargs) for kwargs in cases]
    assert [m for m in messages if 'np.' in m] == []


def test_alpha_exactly_one_half_is_allowed():
    gains = RiseGains.create(k=(1, 1, 1), beta=(1, 1, 1), alpha=(0.5, 0.5, 0.5), d=(1, 1, 1))
    assert gains.alpha.tolist() == [0.5, 0.5, 0.5]


@pytest.mark.parametrize('name, index', [('k', 0), ('beta', 1), ('alpha', 2), ('d', 1)])
@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_gain_error_non_finite(name, index, bad):
    vec = {'k': [2.8, 1.3, 4.75], 'beta': [3.6, 1.5, 4.2], 'alpha': [1.0, 1.0, 1.0], 'd': [1.0, -1.0, -1.0]}[name]
    vec[index] = bad
    assert _message(**{name: vec}) == f'{name}[{index}]: expected a finite number, got {bad!r}'


@pytest.mark.parametrize('value', [(1.0, 2.0), (1.0, 2.0, 3.0, 4.0), 'abc', None, [[1.0, 2.0], [3.0]]])
def test_gain_error_wrong_length(value):
    msg = _message(k=value)
    assert '3 numbers' in msg and msg.startswith('k')


def test_beta_zero_is_allowed_pid():
    gains = RiseGains.published().replace(beta=(0.0, 0.0, 0.0))
    assert gains.beta.tolist() == [0.0, 0.0, 0.0]
    # With beta = 0 the law is a PID on e2: Pi stays zero.
    ctrl = RiseController(gains, TC)
    for k in range(4):
        st = ctrl.step(k * TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
    assert st.pi.tolist() == [0.0, 0.0, 0.0]
    expected = gains.d * gains.k * gains.alpha * (3 * TC * E2)
    np.testing.assert_allclose(st.delta, expected, rtol=1e-14)


def test_published_gains():
    g = RiseGains.published()
    assert g.k.tolist() == [2.8, 1.3, 4.75]
    assert g.beta.tolist() == [3.6, 1.5, 4.2]
    assert g.alpha.tolist() == [1.0, 1.0, 1.0]
    assert g.d.tolist() == [1.0, -1.0, -1.0]
    assert RiseGains.published(d=(1, 1, 1)).d.tolist() == [1.0, 1.0, 1.0]
    assert g.describe() == {'k': [2.8, 1.3, 4.75], 'beta': [3.6, 1.5, 4.2], 'alpha': [1.0, 1.0, 1.0],
                            'd': [1.0, -1.0, -1.0], 'windup_limit': [0.0, 0.0, 0.0]}
    assert not g.anti_windup   # off by default: the paper's law


def test_gains_are_read_only_and_replace_validates():
    g = RiseGains.published()
    with pytest.raises(ValueError):
        g.k[0] = 100.0
    assert g.k[0] == 2.8
    h = g.replace(k=(1.0, 2.0, 3.0))
    assert h.k.tolist() == [1.0, 2.0, 3.0] and h.beta.tolist() == g.beta.tolist()
    assert g.k.tolist() == [2.8, 1.3, 4.75]
    with pytest.raises(GainError, match=r'alpha\[0\]'):
        g.replace(alpha=(0.1, 1.0, 1.0))


def test_gain_error_is_a_value_error():
    assert issubclass(GainError, ValueError)


@pytest.mark.parametrize('period', [0.0, -0.01, math.nan, math.inf, '0.01', None])
def test_bad_control_period(period):
    with pytest.raises(GainError, match='control period'):
        RiseController(simple_gains(), period)


# ----- reset with a held command, gain change under a varying error -----

def test_reset_with_hold_makes_the_first_command_the_held_one():
    """reset(hold): Pi(t0) = D hold, so the first command after it is `hold` exactly; the next tick adds
    the usual Euler terms to that Pi."""
    gains = simple_gains()
    ctrl = RiseController(gains, TC)
    for k in range(3):
        ctrl.step(k * TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
    hold = (0.25, -0.5, 0.75)
    ctrl.reset(hold)
    st0 = ctrl.step(1.0, ZERO, ZERO, ETA_R, ETA_R_DOT)
    assert st0.delta.tolist() == [0.25, -0.5, 0.75]
    assert st0.pi.tolist() == [0.25, 0.5, -0.75]          # D hold, D = (1, -1, -1)
    assert st0.integral_e2.tolist() == [0.0, 0.0, 0.0] and st0.t0 == 1.0 and st0.tick == 0
    st1 = ctrl.step(1.0 + TC, ZERO, ZERO, ETA_R, ETA_R_DOT)
    # Pi_1 = D hold + beta sgn(e2) Tc; delta_1 = D K alpha e2 Tc + D Pi_1.
    np.testing.assert_allclose(st1.pi, [0.26, 0.49, -0.76], rtol=1e-15)
    np.testing.assert_allclose(st1.delta, gains.d * gains.k * E2 * TC + gains.d * st1.pi, rtol=1e-15)


def test_reset_refuses_a_hold_that_is_not_finite():
    """A held command with a NaN or an infinity is refused, with the values in the message."""
    ctrl = RiseController(simple_gains(), TC)
    with pytest.raises(ValueError) as info:
        ctrl.reset((0.1, math.nan, math.inf))
    assert str(info.value) == 'reset hold command: expected 3 finite servo values, got [0.1, nan, inf]'


def test_reset_takes_pending_gains_at_once():
    """Gains set before a reset are in force from the reset: the held command's Pi uses their D."""
    ctrl = RiseController(simple_gains(), TC)
    second = simple_gains().replace(d=(-1.0, 1.0, 1.0))
    ctrl.set_gains(second)
    ctrl.reset((0.25, -0.5, 0.75))
    assert ctrl.gains is second
    st0 = ctrl.step(0.0, ZERO, ZERO, ETA_R, ETA_R_DOT)
    assert st0.pi.tolist() == [-0.25, -0.5, 0.75] and st0.delta.tolist() == [0.25, -0.5, 0.75]
    assert st0.gains is second


def test_gain_change_under_a_varying_error_is_bumpless_and_then_follows_the_new_gains():
    """With e2 away from e2(t0), the command at the change is the old gains' D K (e2 - e2(t0) + alpha I)
    + D Pi, and Pi' = D' delta - K' (e2 - e2(t0) + alpha' I); later ticks follow the discrete law with
    the new gains from that Pi."""
    first = simple_gains()
    second = RiseGains.create(k=(1.0, 5.0, 0.5), beta=(2.0, 0.0, 3.0), alpha=(2.0, 1.0, 0.5), d=(-1.0, -1.0, 1.0))
    e2_seq = [np.array([0.11, -0.3, -0.28]), np.array([0.31, 0.2, -0.58]), np.array([-0.19, 0.7, 0.42]),
              np.array([0.05, -0.1, 0.9])]
    ctrl = RiseController(first, TC)
    steps = []
    for k, e2 in enumerate(e2_seq):
        if k == 2:
            ctrl.set_gains(second)
        steps.append(ctrl.step(k * TC, ZERO, ZERO, e2, ZERO))   # eta_r_dot = 0: e2 = e1 = eta_r
    e2_0 = e2_seq[0]
    integral2 = (e2_seq[0] + e2_seq[1]) * TC
    pi2 = first.beta * (np.sign(e2_seq[0]) + np.sign(e2_seq[1])) * TC
    held = first.d * first.k * (e2_seq[2] - e2_0 + first.alpha * integral2) + first.d * pi2
    np.testing.assert_allclose(steps[2].delta, held, rtol=1e-13)
    pi_new = second.d * held - second.k * (e2_seq[2] - e2_0 + second.alpha * integral2)
    np.testing.assert_allclose(steps[2].pi, pi_new, rtol=1e-13)
    assert steps[2].gains is second and ctrl.gains is second
    integral3 = integral2 + e2_seq[2] * TC
    pi3 = pi_new + second.beta * np.sign(e2_seq[2]) * TC
    np.testing.assert_allclose(steps[3].delta,
                               second.d * second.k * (e2_seq[3] - e2_0 + second.alpha * integral3) + second.d * pi3,
                               rtol=1e-13)


def test_gains_cannot_be_rebound():
    """RiseGains is a frozen record: a gain vector cannot be swapped for an unchecked one."""
    g = simple_gains()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.k = np.array([-1.0, -1.0, -1.0])
    assert g.k.tolist() == [2.0, 3.0, 4.0]


def test_node_declarations_of_a_law_refuse_another_laws_gain_and_an_unknown_law():
    from heli_control.laws.registry import declarations_for_node
    names = {spec.name for spec in declarations_for_node('super_twisting', {'k1': [1.0, 1.0, 1.0]}).specs}
    assert {'k1', 'k2', 'k3', 'k4', 'd', 'law', 'rate'} <= names and not names & {'k', 'beta', 'alpha'}
    with pytest.raises(ValueError) as info:
        declarations_for_node('rise', {'rate': 500.0, 'k3': [0.0, 0.0, 0.0]})
    assert str(info.value) == ("parameter k3: a gain of law super_twisting, not of law 'rise' (its gains: k, beta, "
                               "alpha, windup_limit, d), got [0.0, 0.0, 0.0]")
    with pytest.raises(ValueError, match=r"^parameter law 'lqr': no such law \(known laws: rise, super_twisting\)$"):
        declarations_for_node('lqr', {})
