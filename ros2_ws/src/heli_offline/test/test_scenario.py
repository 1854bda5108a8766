"""Scenario files (heli_offline/config/scenarios): the paper scenario's values, variants, overrides, and
errors that name the file, the key and the value."""

import json
import math

import numpy as np
import pytest

from heli_control.reference import DEG, SineReference, SmoothStepReference
from heli_runtime.config_schema import ConfigError
from heli_sim.disturbance import Disturbance

from heli_offline.scenario import SCENARIOS_DIR, apply_overrides, load_scenario, scenario_from_mapping

PAPER = SCENARIOS_DIR / 'paper.yaml'


@pytest.fixture(scope='module')
def paper():
    return load_scenario('paper')


def _error(overrides=None, name='paper'):
    with pytest.raises(ConfigError) as info:
        load_scenario(name, overrides)
    return str(info.value)


def test_paper_scenario_values(paper):
    s = paper
    assert s.name == 'paper'
    assert s.duration == 100.0
    assert s.physics_rate == 1000.0 and s.control_rate == 500.0
    assert s.substeps == 2 and s.control_period == 0.002 and s.control_ticks == 50_000
    assert s.model.name == 'default'
    assert s.initial_state.tolist() == [0.0] * 6
    assert s.variant == 'rise'
    assert s.gains.k.tolist() == [2.8, 1.3, 4.75]
    assert s.gains.beta.tolist() == [3.6, 1.5, 4.2]
    assert s.gains.alpha.tolist() == [1.0, 1.0, 1.0]
    # d: auto, from the SDU decomposition of the model's g.
    assert s.gains.d.tolist() == [1.0, -1.0, -1.0]
    assert 'sdu' in s.d_source
    assert isinstance(s.reference, SineReference)
    np.testing.assert_allclose(s.reference.amplitude / DEG, [10.0, 15.0, 20.0], rtol=1e-15)
    assert s.reference.frequency == 0.1
    assert s.noise.seed == 1
    np.testing.assert_allclose(s.noise.sigma[:3] / DEG, np.array([10.0, 15.0, 20.0]) / math.sqrt(2) * 10 ** -2.5,
                               rtol=1e-12)
    assert s.noise_config == {'enabled': True, 'mode': 'snr', 'snr_db': 50.0, 'drop_fraction': 0.0, 'drop_seed': 0}
    assert s.disturbance.seed == 7
    np.testing.assert_array_equal(s.disturbance.coefficients, Disturbance.from_seed(7).coefficients)
    assert s.metrics_window == 20.0 and s.divergence_limit_deg == 80.0


def test_describe_is_json_and_complete(paper):
    d = json.loads(json.dumps(paper.describe()))
    assert d['name'] == 'paper' and d['duration'] == 100.0 and d['control_rate'] == 500.0
    assert d['gains']['d'] == [1.0, -1.0, -1.0]
    assert d['noise']['seed'] == 1 and d['disturbance']['seed'] == 7
    assert d['model'] == 'default' and d['model_parameters']['c13'] == 1e-5
    assert d['reference']['shape'] == 'sine'


def test_variant_pid_zeroes_beta():
    s = load_scenario('paper', {'controller.variant': 'pid'})
    assert s.variant == 'pid'
    assert s.gains.beta.tolist() == [0.0, 0.0, 0.0]
    assert s.gains.k.tolist() == [2.8, 1.3, 4.75]
    assert s.gains.d.tolist() == [1.0, -1.0, -1.0]


def test_variant_d_identity():
    s = load_scenario('paper', {'controller.variant': 'd_identity'})
    assert s.gains.d.tolist() == [1.0, 1.0, 1.0]
    assert s.gains.beta.tolist() == [3.6, 1.5, 4.2]
    assert s.d_source == 'variant d_identity'


def test_explicit_d():
    s = load_scenario('paper', {'controller.d': [1, 1, -1]})
    assert s.gains.d.tolist() == [1.0, 1.0, -1.0]
    assert s.d_source == 'scenario file'


def test_overrides_of_rates_and_seeds():
    s = load_scenario('paper', {'control_rate': 250.0, 'duration': 3.0, 'noise.seed': 5, 'disturbance.seed': 11})
    assert s.control_rate == 250.0 and s.substeps == 4 and s.control_ticks == 750
    assert s.noise.seed == 5
    np.testing.assert_array_equal(s.disturbance.coefficients, Disturbance.from_seed(11).coefficients)
    s = load_scenario('paper', {'physics_rate': 2000.0, 'control_rate': 2000.0})
    assert s.substeps == 1


def test_apply_overrides_copies_and_nests():
    data = {'a': 1, 'sec': {'b': 2}}
    out = apply_overrides(data, {'sec.b': 3, 'new.deep.key': 4, 'a': 5})
    assert out == {'a': 5, 'sec': {'b': 3}, 'new': {'deep': {'key': 4}}}
    assert data == {'a': 1, 'sec': {'b': 2}}
    with pytest.raises(ConfigError) as info:
        apply_overrides({'duration': 100.0}, {'duration.x': 1})
    assert "'duration.x'" in str(info.value) and 'not a section' in str(info.value)


def test_smooth_step_reference():
    s = load_scenario('paper', {'reference': {'shape': 'smooth_step', 'final_deg': [2.0, 3.0, 4.0], 'start': 2.0,
                                              'duration': 3.0}})
    assert isinstance(s.reference, SmoothStepReference)
    np.testing.assert_allclose(s.reference.final / DEG, [2.0, 3.0, 4.0], rtol=1e-15)
    assert s.reference.start == 2.0 and s.reference.duration == 3.0
    # The noise follows the reference's sampled RMS.
    rms_eta, _ = s.reference.rms(100.0)
    np.testing.assert_allclose(s.noise.sigma[:3], rms_eta * 10 ** -2.5, rtol=1e-12)


def test_constant_reference_and_sigma_noise(tmp_path):
    path = tmp_path / 'hover.yaml'
    path.write_text('duration: 2.0\nreference:\n  shape: constant\n  value_deg: [1.0, 2.0, 3.0]\n'
                    'noise:\n  sigma_eta_deg: [0.1, 0.2, 0.3]\n  sigma_eta_dot_deg: [1.0, 1.0, 1.0]\n  seed: 4\n'
                    'disturbance:\n  coefficients: [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]\n', encoding='utf-8')
    s = load_scenario(str(path))
    assert s.name == 'hover'  # from the file name
    assert s.duration == 2.0 and s.control_rate == 500.0 and s.physics_rate == 1000.0  # defaults
    np.testing.assert_allclose(s.reference.value / DEG, [1.0, 2.0, 3.0], rtol=1e-15)
    np.testing.assert_allclose(s.noise.sigma / DEG, [0.1, 0.2, 0.3, 1.0, 1.0, 1.0], rtol=1e-15)
    assert s.noise.seed == 4
    assert s.noise_config == {'enabled': True, 'mode': 'sigma', 'drop_fraction': 0.0, 'drop_seed': 0}
    np.testing.assert_array_equal(s.disturbance.coefficients, [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    assert s.disturbance(0.0) == (0.1, 0.3, 0.5)


def test_minimal_file_uses_every_default(tmp_path):
    path = tmp_path / 'minimal.yaml'
    path.write_text('{}\n', encoding='utf-8')
    s = load_scenario(str(path))
    paper = load_scenario('paper')
    assert s.describe() | {'name': 'paper'} == paper.describe()


def test_noise_can_be_disabled():
    # The paper file gives snr_db; `heli_offline --no-noise` adds noise.enabled: false on top of it.
    s = load_scenario('paper', {'noise.enabled': False})
    assert s.noise.sigma.tolist() == [0.0] * 6
    assert s.noise_config == {'enabled': False, 'drop_fraction': 0.0, 'drop_seed': 0}


def test_disturbance_can_be_disabled():
    s = load_scenario('paper', {'disturbance.enabled': False})
    assert s.disturbance(1.0) == (0.0, 0.0, 0.0)


# ----- errors -----

def test_errors_name_the_scenario_file():
    msg = _error({'duration': 'fast'})
    assert msg.startswith(str(PAPER) + ': ')


def test_unknown_top_level_key():
    msg = _error({'durration': 5})
    assert "'durration'" in msg and '5' in msg and 'unknown key' in msg


def test_wrong_type():
    msg = _error({'duration': 'fast'})
    assert "'duration'" in msg and "'fast'" in msg and 'number' in msg


@pytest.mark.parametrize('value', [math.inf, -math.inf, math.nan])
def test_non_finite_rate(value):
    msg = _error({'control_rate': value})
    assert "'control_rate'" in msg and 'finite' in msg


@pytest.mark.parametrize('key, value, rule', [
    ('control_rate', -5.0, 'must be >= 1, got -5.0'), ('control_rate', 0.5, 'must be >= 1, got 0.5'),
    ('physics_rate', 0.0, 'must be >= 1, got 0.0'), ('duration', 0.0, 'must be > 0, got 0.0'),
    ('duration', -1.0, 'must be > 0, got -1.0')])
def test_rates_and_duration_follow_the_declared_rules(key, value, rule):
    # A rate is checked by the rule of the node parameter it becomes (the controller's and the plant's
    # rate: at least 1 Hz); the duration by the scenario's own declaration (positive).
    assert _error({key: value}).endswith(f"key '{key}': {rule}")


@pytest.mark.parametrize('overrides', [{'physics_rate': 300.0}, {'control_rate': 300.0}, {'physics_rate': 1250.0}])
def test_physics_rate_not_a_multiple_of_control_rate(overrides):
    msg = _error(overrides)
    assert "'physics_rate'" in msg and "'control_rate'" in msg and 'multiple' in msg
    for value in overrides.values():
        assert f'{value:g}' in msg


def test_reference_shape_lists_the_allowed():
    msg = _error({'reference.shape': 'square'})
    assert "'reference.shape'" in msg and "'square'" in msg
    assert msg.endswith("key 'reference.shape': expected one of sine, smooth_step, constant, got 'square'")


def test_reference_keys_of_another_shape_are_refused():
    # Changing only the shape leaves the sine's keys, which a smooth step does not read.
    msg = _error({'reference.shape': 'smooth_step'})
    assert "'reference.amplitude_deg'" in msg and "'reference.frequency'" in msg


def test_noise_snr_and_sigma_exclude_each_other():
    msg = _error({'noise.sigma_eta_deg': [0.1, 0.1, 0.1], 'noise.sigma_eta_dot_deg': [0.1, 0.1, 0.1]})
    assert "'noise.snr_db'" in msg and 'sigma' in msg and 'exclude' in msg


def test_disturbance_seed_and_coefficients_exclude_each_other():
    msg = _error({'disturbance.coefficients': [[0, 0], [0, 0], [0, 0]]})
    assert "'disturbance.seed'" in msg and "'disturbance.coefficients'" in msg


def test_literal_model_with_auto_d_is_refused_naming_the_minor():
    msg = _error({'model': 'paper_literal'})
    assert 'SDU' in msg and 'Delta_2' in msg and "controller.d 'auto'" in msg


def test_literal_model_with_explicit_d_loads():
    s = load_scenario('paper', {'model': 'paper_literal', 'controller.d': [1, -1, -1]})
    assert s.model.name == 'paper_literal' and s.gains.d.tolist() == [1.0, -1.0, -1.0]


@pytest.mark.parametrize('overrides, words', [
    ({'controller.d': [1, 0.5, 1]}, ["'controller.d[1]': expected one of -1.0, 1.0, got 0.5"]),
    ({'controller.d': 'automatic'}, ["'controller.d'", "'automatic'"]),
    ({'controller.k': [1, 0, 1]}, ["'controller.k[1]': must be > 0, got 0.0"]),
    ({'controller.k': [1, 2]}, ["'controller.k'", 'list of 3']),
    ({'controller.alpha': [1, 1, 0.2]}, ["'controller.alpha[2]': must be >= 0.5, got 0.2"]),
    ({'controller.variant': 'lqr'}, ["'controller.variant': expected one of rise, d_identity, pid, got 'lqr'"]),
    ({'controller.gain': 1}, ["'controller.gain'"]),
    ({'noise.seed': -1}, ["'noise.seed'", '>= 0']),
    ({'noise.seed': 1.5}, ["'noise.seed'", 'integer', '1.5']),
    ({'noise.enabled': 'yes'}, ["'noise.enabled'", "'yes'"]),
    ({'noise.snr_db': 'loud'}, ["'noise.snr_db'", "'loud'"]),
    ({'disturbance.enabled': 1}, ["'disturbance.enabled'"]),
    ({'metrics.divergence_limit_deg': 95}, ["'metrics.divergence_limit_deg'", '89', '95']),
    ({'metrics.window': 0}, ["'metrics.window'", '> 0']),
    ({'initial_state': [0, 0, 0]}, ["'initial_state'", 'list of 6']),
    ({'model': 'no_such_model'}, ["'no_such_model'", 'default', 'paper_literal']),
    ({'controller': 5}, ['controller', 'mapping']),
])
def test_errors_name_key_and_value(overrides, words):
    msg = _error(overrides)
    for word in words:
        assert word in msg, (word, msg)


def test_unknown_scenario_name():
    with pytest.raises(ConfigError) as info:
        load_scenario('no_such_scenario')
    assert "'no_such_scenario'" in str(info.value) and 'paper' in str(info.value)


def test_bad_yaml_file_is_named(tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('duration: [1\n', encoding='utf-8')
    with pytest.raises(ConfigError) as info:
        load_scenario(str(path))
    assert str(path) in str(info.value)


def test_scenario_from_mapping_directly():
    s = scenario_from_mapping({'duration': 1.0, 'control_rate': 100.0}, default_name='direct')
    assert s.name == 'direct' and s.control_ticks == 100 and s.substeps == 10


# ----- the control law -----

def test_the_law_is_chosen_by_name_with_its_own_declared_gains():
    rise = load_scenario('paper')
    assert rise.law.name == 'rise' and rise.describe()['law'] == 'rise'
    twisting = load_scenario('paper', {'controller.law': 'super_twisting', 'controller.k1[2]': 0.75})
    assert twisting.law.name == 'super_twisting' and twisting.describe()['law'] == 'super_twisting'
    assert twisting.gains.describe() == {'k1': [0.01183, 0.1272, 0.75], 'k2': [2.914, 6.557, 9.212],
                                         'k3': [1.756, 2.158, 3.972], 'k4': [13.58, 9.591, 17.44],
                                         'windup_limit': [0.0, 0.0, 0.0], 'd': [1.0, -1.0, -1.0]}
    assert load_scenario('paper', {'controller.law': 'super_twisting', 'controller.variant': 'd_identity'}
                         ).gains.d.tolist() == [1.0, 1.0, 1.0]


@pytest.mark.parametrize('overrides, message', [
    ({'controller.law': 'lqr'}, "key 'controller.law': law 'lqr': no such law (known laws: rise, super_twisting)"),
    ({'controller.k1': [1.0, 1.0, 1.0]},
     "key 'controller.k1': a gain of law super_twisting, not of law 'rise' (its gains: k, beta, alpha, windup_limit, "
     "d), got [1.0, 1.0, 1.0]"),
    ({'controller.law': 'super_twisting', 'controller.beta': [1.0, 1.0, 1.0]},
     "key 'controller.beta': a gain of law rise, not of law 'super_twisting' (its gains: k1, k2, k3, k4, "
     "windup_limit, d), got [1.0, 1.0, 1.0]"),
    ({'controller.law': 'super_twisting', 'controller.k2': [1.0, 0.0, 1.0]},
     "key 'controller.k2[1]': must be > 0, got 0.0"),
    ({'controller.law': 'super_twisting', 'controller.variant': 'pid'},
     "key 'controller.variant': 'pid' is the rise law with beta = 0, got law 'super_twisting'"),
])
def test_a_law_or_gain_that_does_not_fit_is_refused_in_one_line(overrides, message):
    assert _error(overrides).endswith(message)
