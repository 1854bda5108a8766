"""The servo model (heli_sim.actuators): hand-worked steps of the dead band, the lag, the rate limit and the
travel, the CCPM mixer's round trip, the compiled twin (heli_sim.compiled_plant.servo_update) against it,
and the plant with ideal actuators against the plant without any, bit for bit."""

import math
import re

import numpy as np
import pytest

from heli_runtime.param_schema import declared

from heli_sim import actuators as act
from heli_sim import compiled_plant
from heli_sim.actuators import Actuators, ActuatorSpec, actuator_parameters, actuators_from_parameters, mix, unmix
from heli_sim.compiled_plant import CompiledPlant, make_plant, servo_update
from heli_sim.disturbance import Disturbance
from heli_sim.models.registry import load_model
from heli_sim.plant import Plant
from heli_sim.plant_loop import PlantLoop

H = 0.001
INF3 = (math.inf, math.inf, math.inf)


def _servos(**figures):
    return Actuators(ActuatorSpec(**figures), H)


def test_ideal_figures_pass_the_command_exactly():
    servos = _servos()
    for delta in [(0.1, -0.2, 3.0), (1e-17, -5.0, 0.0), (0.3, 0.3, -7.25)]:
        assert servos.update(delta) == delta


def test_lag_is_the_exact_discretisation():
    tau = 0.02
    servos = _servos(time_constant=(tau, 0.0, 0.0))
    e = math.exp(-H / tau)
    p = 0.0
    for k in range(5):
        p = 1.0 + (p - 1.0) * e   # r + (p - r) e
        assert servos.update((1.0, 1.0, 1.0)) == (p, 1.0, 1.0)
    assert p == pytest.approx(1.0 - math.exp(-5 * H / tau), rel=1e-12)   # the continuous step response


def test_rate_limit_bounds_each_step():
    servos = _servos(rate_limit=(10.0, math.inf, 100.0))   # 0.01 and 0.1 per 1 ms step
    assert servos.update((1.0, 1.0, 1.0)) == (0.01, 1.0, 0.1)
    assert servos.update((1.0, -1.0, -1.0)) == (0.02, -1.0, 0.0)
    assert servos.update((0.025, 0.0, 0.05)) == (0.025, 0.0, 0.05)   # within one step's reach: exact
    assert servos.update((-1.0, 0.0, 0.05)) == (0.025 - 0.01, 0.0, 0.05)


def test_travel_saturates():
    servos = _servos(travel=(1.0, 0.5, 10.0))
    assert servos.update((1.5, -0.7, 9.0)) == (1.0, -0.5, 9.0)
    assert servos.update((-2.0, 0.2, 11.0)) == (-1.0, 0.2, 10.0)


def test_order_lag_then_rate_then_travel():
    tau = 0.001   # e = exp(-1): the lag alone would move 0.632 of the way in one step
    servos = _servos(time_constant=(tau, tau, tau), rate_limit=(math.inf, 100.0, 1000.0), travel=(0.5, 1.0, 0.3))
    lag = 1.0 - math.exp(-1.0)
    lon, lat, ped = servos.update((1.0, 1.0, 1.0))
    assert lon == 0.5                 # lag 0.632 -> no rate limit -> travel 0.5
    assert lat == pytest.approx(0.1)  # lag 0.632 -> rate 0.1 per step -> within travel
    assert ped == 0.3                 # lag 0.632 -> rate 1.0 per step, not binding -> travel 0.3
    assert lag > 0.5


def test_dead_band_holds_the_target():
    servos = _servos(dead_band=(0.1, 0.0, 0.05))
    assert servos.update((0.05, 0.05, 0.05)) == (0.0, 0.05, 0.0)    # 0.05 within 0.1 of target 0; 0.05 not > 0.05
    assert servos.update((0.15, 0.15, 0.06)) == (0.15, 0.15, 0.06)  # 0.15 beyond 0.1: the target moves
    assert servos.update((0.2, 0.2, 0.1)) == (0.15, 0.2, 0.06)      # a change of 0.05 from 0.15: held
    assert servos.update((0.05, 0.2, 0.02)) == (0.15, 0.2, 0.06)    # 0.1 below 0.15: not beyond the band
    assert servos.update((0.04, 0.2, 0.0)) == (0.04, 0.2, 0.0)      # 0.11 below: moves
    servos.reset()
    assert servos.update((0.05, 0.0, 0.0)) == (0.0, 0.0, 0.0)       # reset: target and position at centre


def test_ccpm120_mixing_and_round_trip():
    s1, s2, s3 = mix(0.3, 0.2)
    assert (s1, s2, s3) == pytest.approx((0.3, -0.15 + math.sqrt(3) / 2 * 0.2, -0.15 - math.sqrt(3) / 2 * 0.2))
    assert s1 + s2 + s3 == pytest.approx(0.0, abs=1e-16)   # collective 0
    rng = np.random.default_rng(3)
    servos = _servos(mixer='ccpm120')
    for lon, lat, ped in rng.uniform(-2.0, 2.0, (200, 3)):
        assert unmix(*mix(lon, lat)) == pytest.approx((lon, lat), abs=1e-14)
        applied = servos.update((lon, lat, ped))
        assert applied[:2] == pytest.approx((lon, lat), abs=1e-14) and applied[2] == ped


def test_ccpm120_servo_figures_and_swashplate_travel():
    spec = ActuatorSpec(travel=(0.2, 0.1, 5.0), mixer='ccpm120')
    servos = Actuators(spec, H)
    assert servos.travel == (0.2, 0.1, 0.1, 5.0)   # s1 lon's, s2 and s3 lat's, the tail its own
    lon, lat, ped = servos.update((0.0, 0.5, 6.0))  # s2 = 0.433, s3 = -0.433: both held at 0.1
    assert lat == pytest.approx(0.2 / math.sqrt(3)) and lon == pytest.approx(0.0, abs=1e-17) and ped == 5.0


@pytest.mark.parametrize('figures', [
    {'time_constant': (0.02, 0.03, 0.01), 'rate_limit': (5.0, 8.0, 80.0), 'travel': (0.4, 0.3, 4.0),
     'dead_band': (0.004, 0.002, 0.04)},
    {'time_constant': (0.025, 0.025, 0.0), 'rate_limit': (13.3, 13.3, math.inf), 'travel': (0.5, 0.45, 10.0),
     'dead_band': (0.004, 0.004, 0.0), 'mixer': 'ccpm120'},
], ids=['none', 'ccpm120'])
def test_compiled_update_equals_the_python_update(figures):
    servos = _servos(**figures)
    params, state, mixed = servos.kernel_arguments()
    rng = np.random.default_rng(5)
    delta = np.zeros(3)
    for k in range(3000):
        if k % 20 == 0:
            delta = rng.uniform(-1.0, 1.0, 3) * (1.0, 1.0, 10.0)
        expected = servos.update(delta)
        got = servo_update(float(delta[0]), float(delta[1]), float(delta[2]), params, state, mixed)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
        np.testing.assert_allclose(state[1], servos.position, rtol=0, atol=1e-9)


def test_compiled_constants_are_the_modules():
    assert (compiled_plant.DECAY, compiled_plant.MAX_STEP, compiled_plant.TRAVEL, compiled_plant.DEAD_BAND) == (
        act.DECAY, act.MAX_STEP, act.TRAVEL, act.DEAD_BAND)
    assert compiled_plant.HALF_SQRT3 == act.HALF_SQRT3 and compiled_plant.SQRT3 == act.SQRT3


def test_spec_refuses_bad_figures():
    for figures, text in [({'time_constant': (-0.1, 0, 0)}, 'time_constant[0]'), ({'travel': (1, 0, 1)}, 'travel[1]'),
                          ({'rate_limit': (1, 1, 0)}, 'rate_limit[2]'), ({'mixer': 'ccpm90'}, 'mixer')]:
        with pytest.raises(ValueError, match=re.escape(text)):
            ActuatorSpec(**figures)


SPEC = ActuatorSpec(time_constant=(0.025, 0.02, 0.01), rate_limit=(3.0, 13.3, 133.0), travel=(0.5, 0.4, 10.0),
                    dead_band=(0.004, 0.004, 0.04), mixer='ccpm120')


def _commands(n, seed=2):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-0.3, 0.3, 3) * (1.0, 1.0, 5.0) for _ in range(n)]


@pytest.mark.parametrize('spec', [SPEC, ActuatorSpec(time_constant=(0.03, 0.03, 0.03), mixer='none')],
                         ids=['ccpm120', 'none'])
def test_compiled_plant_with_servos_equals_the_python_plant(spec):
    model, disturbance = load_model('default'), Disturbance.from_seed(7)
    python = Plant(model, disturbance, 1000.0, actuators=spec)
    compiled = CompiledPlant(model, disturbance, 1000.0, actuators=spec)
    stepped = CompiledPlant(model, disturbance, 1000.0, actuators=spec)
    for delta in _commands(150):   # 0.3 s open loop: before the model's bias overturns it
        for _ in range(2):
            python.step(delta)
            stepped.step(delta)
        assert compiled.advance(delta, 2, 1.5)
        np.testing.assert_allclose(compiled.x, python.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(stepped.x, python.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.servo_state[1], python.servos.position, rtol=0, atol=1e-9)
    for plant in (python, compiled):
        plant.reset()
    assert compiled.x == python.x == (0.0,) * 6 and not compiled.servo_state.any()
    assert python.servos.position == [0.0] * (4 if spec.mixer == 'ccpm120' else 3)


def test_servos_change_the_trajectory():
    model, disturbance = load_model('default'), Disturbance.from_seed(7)
    ideal, servo = Plant(model, disturbance), Plant(model, disturbance, actuators=SPEC)
    for delta in _commands(50):
        ideal.step(delta)
        servo.step(delta)
    assert ideal.x != servo.x


def test_no_actuators_is_the_plant_without_servos_bit_for_bit():
    """The default (actuators None) and make_plant without actuators integrate exactly as before: the
    plant takes no servo step, so no floating-point operation touches delta."""
    model, disturbance = load_model('default'), Disturbance.from_seed(7)
    plain = Plant(model, disturbance, 1000.0)
    assert plain.servos is None
    compiled, _ = make_plant(model, disturbance, 1000.0)
    none, _ = make_plant(model, disturbance, 1000.0, actuators=None)
    assert compiled.servos is None and none.servos is None
    for delta in _commands(200):
        x = plain.step(delta)
        x = plain.step(delta)
        compiled.advance(delta, 2, 1.4)
        none.step(delta)
        none.step(delta)
        assert compiled.x == x == none.x


def test_plant_parameters_map_both_ways():
    decl = declared('heli_sim', 'plant_simulator')
    defaults = decl.defaults()
    assert actuators_from_parameters(defaults) is None   # the node's default: ideal actuators
    spec = actuators_from_parameters({**defaults, 'actuators': True})
    assert spec == ActuatorSpec(time_constant=tuple(defaults['actuator_time_constant']),
                                rate_limit=tuple(defaults['actuator_rate_limit']),
                                travel=tuple(defaults['actuator_travel']),
                                dead_band=tuple(defaults['actuator_dead_band']), mixer='none')
    unlimited = ActuatorSpec(time_constant=(0.01, 0.0, 0.0), rate_limit=(math.inf, 2.0, math.inf),
                             travel=(1.0, 2.0, 1.0e6))
    params = actuator_parameters(unlimited)
    assert params['actuator_rate_limit'] == [0.0, 2.0, 0.0]   # 0: no rate limit
    assert decl.check_values(params) and actuators_from_parameters({**defaults, **params}) == unlimited
    assert actuator_parameters(None) == {'actuators': False}


def test_plant_loop_flies_the_servos_of_its_parameters():
    settings = {**declared('heli_sim', 'plant_simulator').defaults(), 'actuators': True, 'actuator_mixer': 'ccpm120',
                'command_auth': 'off'}
    loop = PlantLoop(True, settings)
    assert loop.actuators.mixer == 'ccpm120' and loop.plant.servos is not None
    ideal = PlantLoop(True, {**declared('heli_sim', 'plant_simulator').defaults(), 'command_auth': 'off'})
    assert ideal.actuators is None and ideal.plant.servos is None
