"""The plant model of docs/model.md ("Plant"): C_delta, the Coriolis property, the sign structure of the input
gain g along the reference for every rotor speed, the scalar fast path, and the literal reading."""

import dataclasses
import math

import numpy as np
import pytest

from heli_control.reference import SineReference
from heli_control.sdu import SDUError, leading_minors, sdu

from heli_sim.models.paper.model import HelicopterModel
from heli_sim.models.registry import load_model


@pytest.fixture(scope='module')
def model():
    return load_model('default')


@pytest.fixture(scope='module')
def literal():
    return load_model('paper_literal')


def test_default_parameters_as_printed(model):
    p = model.p
    assert model.name == 'default'
    printed = dict(c0=7.5, c1=0.4305, c2=3e-4, c3=-4.143, c4=0.108, c5=0.4993, c6=6.214e-4, c7=-73.58,
                   c8=3.411, c9=0.6004, c10=3.679, c11=-0.1525, c12=12.01, c14=1.204e-4, c15=-2.642,
                   A_lon=-0.1, A_b=-0.189, B_a=0.368, B_lat=0.14, K_ped=2.16, A_lat=0.0313, B_lon=0.0138)
    for key, value in printed.items():
        assert getattr(p, key) == value, key
    # The spec's choices.
    assert p.c13 == 1e-5
    assert p.rotor_speed == 30.0
    assert (p.rotor_speed_source, p.a33, p.m22, p.c_delta) == ('constant', 'c15', 'cos_squared', 'derived')


def test_literal_parameters(literal):
    p = literal.p
    assert literal.name == 'paper_literal'
    assert p.c13 == 1e5
    assert (p.rotor_speed_source, p.a33, p.m22, p.c_delta) == ('yaw_rate', 'c15_rotor_speed_squared', 'cos',
                                                               'printed')


def test_c_delta_matches_model_md(model):
    expected = [[0.107475, -0.028438, 0.0], [-0.039551, 0.150465, 0.0], [0.0, 0.0, 2.16]]
    np.testing.assert_allclose(model.c_delta, expected, rtol=0, atol=1e-6)
    # Exactly: den = 1 + A_b B_a; the tail entry is K_ped.
    den = 1.0 + (-0.189) * 0.368
    np.testing.assert_allclose(model.c_delta[0], [0.1 / den, -0.189 * 0.14 / den, 0.0], rtol=1e-15)
    np.testing.assert_allclose(model.c_delta[1], [0.368 * -0.1 / den, 0.14 / den, 0.0], rtol=1e-15)
    assert model.c_delta[2, 2] == pytest.approx(2.16, rel=1e-15)


def test_c_delta_solves_eq_5(model):
    # Eq. (5): a = A_b b - A_lon d_lon, b = -B_a a + B_lat d_lat, T_T = K_ped d_ped. C_delta is its
    # solution for (a, b, T_T): check by substitution on random inputs.
    p = model.p
    rng = np.random.default_rng(5)
    for _ in range(20):
        d_lon, d_lat, d_ped = rng.uniform(-1, 1, 3)
        a, b, thrust = model.c_delta @ np.array([d_lon, d_lat, d_ped])
        assert a == pytest.approx(p.A_b * b - p.A_lon * d_lon, rel=1e-12, abs=1e-15)
        assert b == pytest.approx(-p.B_a * a + p.B_lat * d_lat, rel=1e-12, abs=1e-15)
        assert thrust == pytest.approx(p.K_ped * d_ped, rel=1e-14)


def test_printed_c_delta_swaps_row_2(model, literal):
    np.testing.assert_array_equal(literal.c_delta[0], model.c_delta[0])
    np.testing.assert_allclose(literal.c_delta[1], model.c_delta[1][[1, 0, 2]], rtol=1e-15)
    np.testing.assert_array_equal(literal.c_delta[2], model.c_delta[2])


def test_c6_is_the_coriolis_coefficient_of_m22(model):
    p = model.p
    assert p.c6 == pytest.approx(-p.c2 * p.c3 / 2.0, rel=1e-3)


def _skew_defect(m, eta, eta_dot, eps=1e-6):
    """(||(M_dot - 2C) + (M_dot - 2C)^T||, ||M_dot||), M_dot by central difference along eta_dot."""
    eta = np.asarray(eta, float)
    eta_dot = np.asarray(eta_dot, float)
    m_dot = (m.inertia(eta + eps * eta_dot) - m.inertia(eta - eps * eta_dot)) / (2 * eps)
    n = m_dot - 2.0 * m.coriolis(eta, eta_dot)
    return np.linalg.norm(n + n.T), np.linalg.norm(m_dot)


def test_m_dot_minus_2c_is_skew_symmetric(model):
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(100):
        eta = rng.uniform(-1.0, 1.0, 3)
        eta_dot = rng.uniform(-2.0, 2.0, 3)
        defect, size = _skew_defect(model, eta, eta_dot)
        assert defect <= 1e-3 * size + 1e-12
        checked += size > 1e-5
    assert checked > 50  # M_dot is not trivially zero on the points checked


def test_skew_symmetry_fails_with_the_printed_m22(model):
    # The check above can fail: with M22 = c1 + c2 cos(c3 psi) (as printed) C is not M's Coriolis matrix.
    cos_model = HelicopterModel(dataclasses.replace(model.p, m22='cos'))
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(50):
        defect, size = _skew_defect(cos_model, rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3))
        worst = max(worst, defect / size)
    assert worst > 0.1


def _reference_points(n=200):
    ref = SineReference()
    for t in np.linspace(0.0, 100.0, n):
        yield ref.evaluate(t)[:2]


@pytest.mark.parametrize('rotor_speed', [5.0, 10.0, 30.0, 60.0, 120.0])
def test_input_gain_sign_structure_along_the_reference(model, rotor_speed):
    m = HelicopterModel(dataclasses.replace(model.p, rotor_speed=rotor_speed))
    assert m.rotor_speed((0.0, 0.0, 0.0)) == rotor_speed
    for eta, eta_dot in _reference_points():
        g = m.input_gain(eta, eta_dot)
        minors = leading_minors(g)
        np.testing.assert_array_equal(np.sign(minors), [1.0, -1.0, 1.0])
        np.testing.assert_array_equal(sdu(g).d, np.diag([1.0, -1.0, -1.0]))


def test_input_gain_grows_with_rotor_speed_squared(model):
    # Roll and pitch authority come through c8 W^2 and c11 W^2.
    eta = np.zeros(3)
    g30 = model.input_gain(eta)
    g60 = HelicopterModel(dataclasses.replace(model.p, rotor_speed=60.0)).input_gain(eta)
    np.testing.assert_allclose(g60[0], 4.0 * g30[0], rtol=1e-14)


def test_input_gain_formula(model):
    eta = np.array([0.1, -0.2, 0.3])
    g = model.input_gain(eta, (0.0, 0.0, 0.0))
    a, _ = model.rotor_matrices((0.0, 0.0, 0.0))
    expected = np.linalg.inv(model.inertia(eta)) @ model.s_h_inverse(eta).T @ a @ model.c_delta
    np.testing.assert_allclose(g, expected, rtol=1e-12, atol=1e-14)
    # A of the spec at W = 30, A33 = c15.
    p = model.p
    np.testing.assert_allclose(a, [[p.c8 * 900, 0, 0], [0, p.c11 * 900, 0], [p.c12 * 30 + p.c13, 0, p.c15]],
                               rtol=1e-15)


def test_s_h_inverse_inverts_eq_4(model):
    # Eq. (4): the rate matrix S_h(eta) maps body rates to Euler-angle rates (roll-pitch-yaw).
    phi, theta = 0.3, -0.4
    s_h = np.array([[1.0, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
                    [0.0, math.cos(phi), -math.sin(phi)],
                    [0.0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)]])
    np.testing.assert_allclose(model.s_h_inverse((phi, theta, 0.7)) @ s_h, np.eye(3), atol=1e-14)


def test_gravity_and_rotor_bias(model):
    np.testing.assert_array_equal(model.gravity((0.0, 0.5, 0.5)), [-73.58, 0.0, 0.0])
    _, b = model.rotor_matrices((0.0, 0.0, 0.0))
    p = model.p
    np.testing.assert_allclose(b, [p.c9 * 30 + p.c10, 0.0, p.c14 * 900 + p.c15], rtol=1e-15)


@pytest.mark.parametrize('name', ['default', 'paper_literal'])
def test_scalar_fast_path_equals_numpy(name):
    m = load_model(name)
    rng = np.random.default_rng(2024)
    for _ in range(300):
        eta = rng.uniform(-1.2, 1.2, 3)
        eta_dot = rng.uniform(-3.0, 3.0, 3)
        if abs(eta_dot[2]) < 0.05:
            eta_dot[2] = 0.5  # the literal model needs a non-zero yaw rate (its rotor speed)
        delta = rng.uniform(-2.0, 2.0, 3)
        f_d = rng.uniform(0.0, 2.0, 3)
        fast = np.array(m.acceleration(*eta, *eta_dot, *delta, *f_d))
        ref = m.acceleration_np(eta, eta_dot, delta, f_d)
        scale = max(1.0, float(np.max(np.abs(ref))))
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12 * scale)


def test_acceleration_at_rest_by_hand(model):
    # eta = eta_dot = 0, delta = 0, f_d = 0: M eta_ddot = B - G.
    p = model.p
    acc = model.acceleration(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    b1 = p.c9 * 30 + p.c10
    b3 = p.c14 * 900 + p.c15
    m22 = p.c1 + p.c2
    det = m22 * p.c5 - p.c4 ** 2
    assert acc[0] == pytest.approx((b1 - p.c7) / p.c0, rel=1e-14)
    assert acc[1] == pytest.approx(-p.c4 * b3 / det, rel=1e-14)
    assert acc[2] == pytest.approx(m22 * b3 / det, rel=1e-14)


def test_disturbance_enters_with_a_minus_sign(model):
    base = np.array(model.acceleration(0.1, 0.2, 0.3, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0, 0, 0))
    pushed = np.array(model.acceleration(0.1, 0.2, 0.3, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 1.0, 0, 0))
    assert pushed[0] - base[0] == pytest.approx(-1.0 / model.p.c0, rel=1e-12)
    np.testing.assert_allclose(pushed[1:], base[1:], rtol=1e-15)


def test_literal_input_gain_is_singular_at_zero_yaw_rate(literal):
    g = literal.input_gain(np.zeros(3), np.zeros(3))
    minors = leading_minors(g)
    # With psi_dot = 0, the first two rows of A vanish; the roll row of g (decoupled by M) is zero.
    first_zero = 1 + int(np.argmax(np.abs(minors) <= 1e-12 * np.max(np.abs(g)) ** np.arange(1, 4)))
    assert first_zero == 1
    assert np.all(g[0] == 0.0)
    with pytest.raises(SDUError) as info:
        sdu(g)
    assert f'minor Delta_{first_zero} ' in str(info.value)


def test_literal_input_gain_at_the_reference_start_is_nearly_singular(literal):
    # At eta_r(0) the yaw rate is 2 deg/s: A is no longer zero, but g is still nearly rank one in its
    # leading 2x2 block, and the SDU decomposition refuses it (second minor).
    eta, eta_dot = SineReference().evaluate(0.0)[:2]
    with pytest.raises(SDUError, match=r'minor Delta_2 '):
        sdu(literal.input_gain(eta, eta_dot))


def test_literal_rotor_speed_is_the_yaw_rate(literal):
    assert literal.rotor_speed((0.0, 0.0, 2.5)) == 2.5
    a, b = literal.rotor_matrices((0.0, 0.0, 2.0))
    p = literal.p
    assert a[2, 2] == pytest.approx(p.c15 * 4.0, rel=1e-15)
    assert a[0, 0] == pytest.approx(p.c8 * 4.0, rel=1e-15)
    assert b[0] == pytest.approx(p.c9 * 2.0 + p.c10, rel=1e-15)


def test_every_choice_gives_the_16_combinations_and_keeps_the_rest():
    from heli_sim.models.paper.model import A33_FORMS, C_DELTA_FORMS, M22_FORMS, ROTOR_SPEED_SOURCES, every_choice
    base = load_model('default').p
    variants = list(every_choice(base))
    switches = [(p.rotor_speed_source, p.a33, p.m22, p.c_delta) for p in variants]
    assert len(set(switches)) == 16
    assert {s[0] for s in switches} == set(ROTOR_SPEED_SOURCES) and {s[1] for s in switches} == set(A33_FORMS)
    assert {s[2] for s in switches} == set(M22_FORMS) and {s[3] for s in switches} == set(C_DELTA_FORMS)
    unchanged = {'rotor_speed_source', 'a33', 'm22', 'c_delta'}
    for p in variants:
        assert {f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.name not in unchanged} == \
            {f.name: getattr(base, f.name) for f in dataclasses.fields(base) if f.name not in unchanged}
