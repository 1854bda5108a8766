"""Fixed-step RK4 with a zero-order-held servo input: convergence order, stage times, the hold, time base."""

import math

import numpy as np
import pytest

from heli_sim.disturbance import Disturbance
from heli_sim.models.registry import load_model
from heli_sim.plant import Plant

X0 = (0.05, -0.03, 0.1, 0.2, -0.1, 0.3)
DELTA = (-0.03, 0.02, 0.1)
# Large time-varying amplitudes, so that the stage times of the disturbance matter.
DIST = Disturbance([[0.5, 2.0], [0.3, 1.5], [0.2, 1.0]])


@pytest.fixture(scope='module')
def model():
    return load_model('default')


def _integrate(model, rate, duration=1.0):
    plant = Plant(model, DIST, rate, X0)
    for _ in range(int(round(duration * rate))):
        plant.step(DELTA)
    return np.array(plant.x), plant


def test_rk4_is_fourth_order(model):
    reference, _ = _integrate(model, 6400.0)
    coarse, p1 = _integrate(model, 100.0)
    fine, p2 = _integrate(model, 200.0)
    assert p1.t == 1.0 and p2.t == 1.0
    e_coarse = np.linalg.norm(coarse - reference)
    e_fine = np.linalg.norm(fine - reference)
    assert e_fine > 1e-12  # well above rounding: the ratio is meaningful
    ratio = e_coarse / e_fine
    assert 12.0 <= ratio <= 20.0, ratio
    # And the solution moved: this is not a trivial trajectory.
    assert np.linalg.norm(reference - np.array(X0)) > 1.0


def _rk4_step(model, x, t, h, delta, dist):
    """One classical RK4 step of x' = f(x, t) with f from the numpy model, delta held."""
    def f(state, time):
        acc = model.acceleration_np(state[:3], state[3:], delta, dist(time))
        return np.concatenate([state[3:], acc])
    k1 = f(x, t)
    k2 = f(x + 0.5 * h * k1, t + 0.5 * h)
    k3 = f(x + 0.5 * h * k2, t + 0.5 * h)
    k4 = f(x + h * k3, t + h)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_step_matches_an_independent_rk4(model):
    plant = Plant(model, DIST, 250.0, X0)
    x = np.array(X0)
    for k in range(25):
        delta = (0.1 * math.sin(k), -0.05 * k / 25, 0.2 * math.cos(k))
        x = _rk4_step(model, x, k / 250.0, 1 / 250.0, np.array(delta), DIST)
        plant.step(delta)
        np.testing.assert_allclose(np.array(plant.x), x, rtol=1e-12, atol=1e-14)


class _Recorder:
    """A model and a disturbance that record what the integrator passes to them."""

    def __init__(self):
        self.deltas = []
        self.times = []

    def acceleration(self, phi, theta, psi, dphi, dtheta, dpsi, d_lon, d_lat, d_ped, f1, f2, f3):
        self.deltas.append((d_lon, d_lat, d_ped))
        return (d_lon, d_lat, d_ped)

    def __call__(self, t):
        self.times.append(t)
        return (0.0, 0.0, 0.0)


def test_zero_order_hold_and_stage_times():
    rec = _Recorder()
    plant = Plant(rec, rec, 100.0)
    command = [0.5, -1.0, 2.0]
    plant.step(command)
    # The command passed in is used at every one of the four stages.
    assert rec.deltas == [(0.5, -1.0, 2.0)] * 4
    assert rec.times == [0.0, 0.005, 0.005, 0.01]
    # With eta_ddot = delta held, one step from rest gives exactly delta h^2 / 2 and delta h.
    h = 0.01
    np.testing.assert_allclose(plant.x, [0.5 * h * h / 2, -1.0 * h * h / 2, 2.0 * h * h / 2, 0.5 * h, -1.0 * h,
                                         2.0 * h], rtol=1e-14)
    rec.deltas.clear()
    rec.times.clear()
    plant.step((1.0, 1.0, 1.0))
    assert rec.deltas == [(1.0, 1.0, 1.0)] * 4
    assert rec.times == pytest.approx([0.01, 0.015, 0.015, 0.02], rel=1e-15)


def test_constant_input_over_many_steps_is_exact_for_a_double_integrator():
    rec = _Recorder()
    plant = Plant(rec, rec, 50.0)
    for _ in range(50):
        plant.step((1.0, -2.0, 0.5))
    # RK4 integrates a constant acceleration exactly: x = a t^2 / 2, v = a t at t = 1.
    np.testing.assert_allclose(plant.x, [0.5, -1.0, 0.25, 1.0, -2.0, 0.5], rtol=1e-12)


def test_time_is_tick_times_h():
    rec = _Recorder()
    plant = Plant(rec, rec, 1000.0)
    assert plant.h == 1.0 / 1000.0
    for n in range(1, 3001):
        plant.step((0.0, 0.0, 0.0))
        if n in (1, 7, 1000, 2999, 3000):
            assert plant.tick == n
            assert plant.t == n * (1.0 / 1000.0)
    assert plant.t == 3.0
    # Summing h would drift; the tick count does not.
    plant3 = Plant(rec, rec, 3.0)
    for _ in range(3):
        plant3.step((0.0, 0.0, 0.0))
    assert plant3.t == 1.0


def test_reset_and_initial_state(model):
    plant = Plant(model, DIST, 500.0, X0)
    assert plant.x == X0
    np.testing.assert_array_equal(plant.eta, X0[:3])
    np.testing.assert_array_equal(plant.eta_dot, X0[3:])
    for _ in range(10):
        plant.step(DELTA)
    assert plant.x != X0 and plant.tick == 10
    plant.reset()
    assert plant.x == X0 and plant.tick == 0 and plant.t == 0.0
    # Zero initial state by default.
    assert Plant(model, DIST).x == (0.0,) * 6
    assert Plant(model, DIST).physics_rate == 1000.0


def test_is_finite():
    rec = _Recorder()
    plant = Plant(rec, rec, 10.0)
    assert plant.is_finite()
    plant.step((math.inf, 0.0, 0.0))
    assert not plant.is_finite()


@pytest.mark.parametrize('rate', [0.0, -100.0, math.nan, math.inf])
def test_bad_physics_rate(model, rate):
    with pytest.raises(ValueError, match='physics_rate'):
        Plant(model, DIST, rate)
