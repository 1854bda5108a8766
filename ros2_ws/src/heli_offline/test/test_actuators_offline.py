"""Servo dynamics in the offline loop (scenario section `actuators:`): the keys and their one-line refusals,
a scenario without the section flying exactly the plant without servos, ideal figures through the servo
path flying the same run bit for bit, and the compiled core equal to the pure-Python loop with servos on."""

import math

import numpy as np
import pytest

from heli_runtime.config_schema import ConfigError
from heli_sim.actuators import ActuatorSpec

from heli_offline import fast_simulation as fs
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline

FIELDS = ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured')
# Figures of servos that do nothing: no lag, no rate limit (0), a travel beyond any command, no dead band.
IDEAL_SECTION = {'actuators': {'time_constant': [0.0, 0.0, 0.0], 'rate_limit': [0.0, 0.0, 0.0],
                               'travel': [1.0e6, 1.0e6, 1.0e6], 'dead_band': [0.0, 0.0, 0.0], 'mixer': 'none'}}


def _error(overrides, name='paper'):
    with pytest.raises(ConfigError) as info:
        load_scenario(name, overrides)
    return str(info.value)


def _assert_same_run(a, b, atol):
    assert len(a.t) == len(b.t)
    for name in FIELDS:
        if atol == 0:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        else:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name)
    assert a.divergence_time == b.divergence_time


def test_no_section_is_ideal_and_the_shipped_scenario_turns_servos_on():
    assert load_scenario('paper').actuators is None
    assert 'actuators' not in load_scenario('paper').describe()
    assert load_scenario('paper', {'actuators.enabled': False, 'actuators.travel': [2.0, 2.0, 2.0]}).actuators is None
    servos = load_scenario('realistic_servos')
    assert servos.actuators == ActuatorSpec(time_constant=(0.025, 0.025, 0.025), rate_limit=(13.3, 13.3, 133.0),
                                            travel=(1.0, 1.0, 10.0), dead_band=(0.004, 0.004, 0.04), mixer='ccpm120')
    assert servos.describe()['actuators']['mixer'] == 'ccpm120'
    # An empty section: the plant node's declared figures, one servo per channel.
    defaults = load_scenario('paper', {'actuators': {}}).actuators
    assert defaults == ActuatorSpec(time_constant=(0.025, 0.025, 0.025), rate_limit=(13.3, 13.3, 133.0),
                                    travel=(1.0, 1.0, 10.0), dead_band=(0.004, 0.004, 0.04), mixer='none')
    # A rate limit of 0 is none.
    assert load_scenario('paper', {'actuators.rate_limit': [0.0, 5.0, 0.0]}).actuators.rate_limit == (
        math.inf, 5.0, math.inf)


@pytest.mark.parametrize('overrides, message', [
    ({'actuators.travel': [1.0, 0.0, 1.0]}, "key 'actuators.travel[1]': must be > 0, got 0.0"),
    ({'actuators.travel': [1.0, 1.0, -2.0]}, "key 'actuators.travel[2]': must be > 0, got -2.0"),
    ({'actuators.time_constant': [-0.01, 0.0, 0.0]}, "key 'actuators.time_constant[0]': must be >= 0, got -0.01"),
    ({'actuators.mixer': 'ccpm140'},
     "key 'actuators.mixer': expected one of none, ccpm120, got 'ccpm140'"),
    ({'actuators.dead_band': [0.0, 0.0]}, "key 'actuators.dead_band': expected a list of 3 numbers, got [0.0, 0.0]"),
    ({'actuators.lag': 0.1}, "unknown key in 'actuators': 'actuators.lag' (value 0.1)"),
])
def test_bad_actuator_keys_are_refused_in_one_line(overrides, message):
    text = _error(overrides)
    assert text.endswith(message) and '\n' not in text
    assert 'paper.yaml' in text


def test_no_section_flies_the_plant_without_servos_exactly():
    """The paper's run with the section absent or switched off, and through servos whose figures do
    nothing: the same trajectory to the last bit (the servo path adds no operation that changes delta)."""
    overrides = {'duration': 10.0}
    plain = fs.run_fast(load_scenario('paper', overrides))
    off = fs.run_fast(load_scenario('paper', {**overrides, 'actuators.enabled': False}))
    through_servos = fs.run_fast(load_scenario('paper', {**overrides, **IDEAL_SECTION}))
    _assert_same_run(off, plain, atol=0)
    _assert_same_run(through_servos, plain, atol=0)
    python = run_offline(load_scenario('paper', {**overrides, **IDEAL_SECTION, 'duration': 2.0}))
    _assert_same_run(python, run_offline(load_scenario('paper', {'duration': 2.0})), atol=0)


@pytest.mark.parametrize('overrides', [
    {'duration': 20.0},
    {'duration': 20.0, 'actuators.mixer': 'none', 'actuators.rate_limit': [8.0, 13.3, 133.0],
     'actuators.travel': [0.5, 0.3, 8.0]},   # commands beyond the travel of lon and lat
    {'duration': 20.0, 'actuators.mixer': 'none', 'actuators.rate_limit': [3.0, 13.3, 133.0]},   # diverges
], ids=['realistic_servos', 'none-saturating', 'diverging'])
def test_compiled_core_equals_the_python_loop_with_servos(overrides):
    scenario = load_scenario('realistic_servos', overrides)
    fast, python = fs.run_fast(scenario), run_offline(load_scenario('realistic_servos', overrides))
    assert fast.meta['engine'] == 'numba' and python.meta['engine'] == 'python'
    _assert_same_run(fast, python, atol=1e-9)
    if fast.divergence_time is None:
        plain = fs.run_fast(load_scenario('paper', {'duration': 20.0}))
        assert np.max(np.abs(fast.eta - plain.eta)) > 1e-5   # the servos change the flight
    else:
        assert fast.divergence_time < 20.0


def test_run_metrics_with_servos_equals_the_metrics_of_the_run():
    scenario = load_scenario('realistic_servos', {'duration': 30.0, 'metrics.window': 10.0})
    from heli_offline.metrics import compute_metrics
    assert fs.run_metrics(scenario, chunk_ticks=1000) == compute_metrics(fs.run_fast(scenario), 10.0)


def test_the_kernel_cache_watches_the_plant_and_the_servo_loops_have_their_own_entries():
    assert fs.RUN_CHUNK_ACTUATED['rise'].py_func.__globals__['plant_advance'] is fs.advance_steps_actuated
    assert fs.RUN_CHUNK['rise'].py_func.__globals__['plant_advance'] is fs._advance_ideal
    assert {k._cache._cache_path for k in fs.RUN_CHUNK_ACTUATED.values()} == {fs.KERNEL_CACHE}


def test_key_paths_index_the_declared_figures():
    """`--set actuators.travel[1]=0.5` on a scenario without the section: the other entries are the
    declared defaults (heli_offline.scenario_defaults), and the section is on."""
    servos = load_scenario('paper', {'actuators.travel[1]': 0.5, 'actuators.time_constant[2]': 0.0}).actuators
    assert servos.travel == (1.0, 0.5, 10.0) and servos.time_constant == (0.025, 0.025, 0.0)


# Upset recovery against a roll servo whose travel (0.32) is just beyond the hover trim (-0.31): released at
# 0.5 rad of roll, level reference, the other servo figures ideal (docs/actuators.md, "Anti-windup").
UPSET = {'actuators': {'travel': [0.32, 1.0, 10.0], 'time_constant': [0.0, 0.0, 0.0], 'rate_limit': [0.0, 0.0, 0.0],
                       'dead_band': [0.0, 0.0, 0.0], 'mixer': 'none'},
         'initial_state': [0.5, 0.0, 0.0, 0.0, 0.0, 0.0], 'reference': {'shape': 'constant'}, 'duration': 20.0}


def _roll_recovery(law, windup_limit=None):
    overrides = {**UPSET, 'controller.law': law}
    if windup_limit is not None:
        overrides['controller.windup_limit'] = windup_limit
    run = fs.run_fast(load_scenario('paper', overrides))
    assert run.divergence_time is None
    e = np.degrees(run.eta_r - run.eta)[:, 0]
    return e.max(), np.max(np.abs(e[run.t >= 10.0]))   # past level (the error starts at -28.6 deg); late


@pytest.mark.parametrize('law', ['rise', 'super_twisting'])
def test_anti_windup_removes_the_overshoot_after_saturation(law):
    """Without anti-windup the integrators wind up while delta_lon is beyond its travel (74 % of the run for
    rise): roll swings past level by 1.59 deg (super-twisting 1.25) and is still 1.3 deg off after 10 s;
    with windup_limit = the travel it comes to level from one side (0.16 deg short at most) and stays
    within 0.26 deg after 10 s."""
    overshoot, late = _roll_recovery(law)
    held_overshoot, held_late = _roll_recovery(law, [0.32, 1.0, 10.0])
    assert overshoot > 1.0 and late > 1.0
    assert held_overshoot < 0.0 and held_late < 0.3


def test_compiled_core_equals_the_python_loop_with_anti_windup():
    for law in ('rise', 'super_twisting'):
        overrides = {**UPSET, 'duration': 3.0, 'controller.law': law, 'controller.windup_limit': [0.32, 1.0, 10.0]}
        _assert_same_run(fs.run_fast(load_scenario('paper', overrides)), run_offline(load_scenario('paper', overrides)),
                         atol=1e-9)


def test_anti_windup_that_never_engages_is_the_run_without_it():
    """realistic_servos never reaches the travel: windup_limit = the travel gives the same run bit for bit."""
    plain = fs.run_fast(load_scenario('realistic_servos', {'duration': 20.0}))
    limited = fs.run_fast(load_scenario('realistic_servos', {'duration': 20.0,
                                                             'controller.windup_limit': [1.0, 1.0, 10.0]}))
    _assert_same_run(limited, plain, atol=0)
