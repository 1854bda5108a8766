"""Key paths over a scenario, model overrides, `--set` and gains files."""

import json
import math

import pytest
import yaml

from heli_runtime.config_schema import ConfigError
from heli_sim.models.registry import load_model

from heli_offline import offline
from heli_offline.key_paths import (
    DEFAULT_LISTS,
    DEFAULT_SCALARS,
    format_override,
    load_gains_file,
    nominal_value,
    parse_key_path,
    parse_set_argument,
    set_key_path,
)
from heli_offline.scenario import load_scenario, scenario_from_mapping


def test_parse_key_path():
    assert parse_key_path('controller.k[2]') == ['controller', 'k', 2]
    assert parse_key_path('disturbance.coefficients[1][0]') == ['disturbance', 'coefficients', 1, 0]
    with pytest.raises(ConfigError, match=r"key path 'controller\.k\[x\]'"):
        parse_key_path('controller.k[x]')


def test_default_tables_equal_the_scenario_reader():
    """DEFAULT_LISTS / DEFAULT_SCALARS are what scenario_from_mapping fills in for an empty scenario."""
    s = scenario_from_mapping({})
    twisting = scenario_from_mapping({'controller': {'law': 'super_twisting'}}).gains.describe()
    resolved = {'initial_state': s.initial_state.tolist(), 'controller.k': s.gains.k.tolist(),
                'controller.beta': s.gains.beta.tolist(), 'controller.alpha': s.gains.alpha.tolist(),
                'controller.windup_limit': s.gains.windup_limit.tolist(),
                **{f'controller.{name}': twisting[name] for name in ('k1', 'k2', 'k3', 'k4')},
                'reference.amplitude_deg': [math.degrees(v) for v in s.reference.amplitude],
                'reference.offset_deg': [math.degrees(v) for v in s.reference.offset]}
    servos = scenario_from_mapping({'actuators': {}}).actuators   # what an empty actuators section fills in
    resolved.update({f'actuators.{key}': list(getattr(servos, key))
                     for key in ('time_constant', 'rate_limit', 'travel', 'dead_band')})
    for key, value in DEFAULT_LISTS.items():
        assert resolved[key] == pytest.approx(value, abs=1e-12), key
    d = s.describe()
    scalars = {'duration': s.duration, 'physics_rate': s.physics_rate, 'control_rate': s.control_rate,
               'noise.snr_db': d['noise']['snr_db'], 'noise.seed': s.noise.seed,
               'disturbance.frequency': s.disturbance.frequency, 'reference.frequency': s.reference.frequency,
               'reference.phase': s.reference.phase, 'metrics.window': s.metrics_window,
               'metrics.divergence_limit_deg': s.divergence_limit_deg}
    for key, value in scalars.items():
        assert DEFAULT_SCALARS[key] == value, key
    seeded = scenario_from_mapping({'disturbance': {'seed': DEFAULT_SCALARS['disturbance.seed']}})
    assert (seeded.disturbance.coefficients == s.disturbance.coefficients).all()


def test_set_key_path_fills_defaults_and_model_mapping():
    data = {'model': 'default'}
    set_key_path(data, 'controller.k[2]', 5.0)
    set_key_path(data, 'model.c8', 3.1)
    set_key_path(data, 'initial_state[1]', 0.05)
    assert data == {'model': {'base': 'default', 'c8': 3.1}, 'controller': {'k': [2.8, 1.3, 5.0]},
                    'initial_state': [0.0, 0.05, 0.0, 0.0, 0.0, 0.0]}
    s = scenario_from_mapping(data)
    assert s.model.p.c8 == 3.1 and s.gains.k.tolist() == [2.8, 1.3, 5.0] and s.initial_state[1] == 0.05
    assert s.model_overrides == {'c8': 3.1}
    assert nominal_value({}, 'model.c8') == 3.411
    assert nominal_value(data, 'model.c8') == 3.1
    assert nominal_value({}, 'controller.beta[2]') == 4.2
    with pytest.raises(ConfigError, match=r"index 3 is out of range for 'controller\.k' \(3 values\)"):
        set_key_path({}, 'controller.k[3]', 1.0)
    with pytest.raises(ConfigError, match=r"'noise\.snr_db' is not a list"):
        set_key_path({'noise': {'snr_db': 50.0}}, 'noise.snr_db[0]', 1.0)


def test_model_overrides_are_checked_like_the_model_file():
    with pytest.raises(ConfigError, match=r"key 'model\.c99': not a model constant \(value 1\.0\)"):
        load_scenario('paper', {'model.c99': 1.0})
    with pytest.raises(ConfigError, match=r"key 'c8': expected a number, got 'abc'"):
        load_scenario('paper', {'model.c8': 'abc'})
    with pytest.raises(ConfigError, match=r"key 'rotor_speed': must be >= 0, got -1\.0"):
        load_scenario('paper', {'model.rotor_speed': -1.0})
    with pytest.raises(ConfigError, match=r"key 'model\.base': expected a model name or path, got 3"):
        scenario_from_mapping({'model': {'base': 3}})


def test_model_file_of_an_overridden_model_loads_the_same_constants():
    s = load_scenario('paper', {'model.c8': 3.1, 'model.rotor_speed': 42.5})
    assert s.model_file() != s.model_path
    assert load_model(s.model_file()).p == s.model.p
    assert load_scenario('paper').model_file() == 'default'


def test_set_arguments_round_trip_exactly():
    for key, value in [('model.c13', 8.588507315930635e-06), ('controller.k[2]', 5),
                       ('noise.snr_db', 47.123456789012345),
                       ('controller.d', [1.0, -1.0, -1.0]), ('controller.variant', 'pid'), ('noise.enabled', False)]:
        assert parse_set_argument(format_override(key, value)) == (key, value)
    with pytest.raises(ConfigError, match=r"--set 'model\.c8': expected KEY=VALUE"):
        parse_set_argument('model.c8')


def test_offline_set_and_gains_file(tmp_path):
    """`./heli offline --set ... --gains FILE` runs the scenario with those values."""
    gains = tmp_path / 'g.yaml'
    gains.write_text(yaml.safe_dump({'controller': {'k': [3.0, 1.5, 5.0], 'alpha': [1.2, 1.0, 0.9]}}))
    assert load_gains_file(gains) == {'controller.k': [3.0, 1.5, 5.0], 'controller.alpha': [1.2, 1.0, 0.9]}
    out = tmp_path / 'out'
    assert offline.main(['--duration', '1', '--no-figures', '--out', str(out), '--gains', str(gains),
                         '--set', 'model.c8=3.2', '--set', 'controller.k[2]=6', '--set', 'noise.snr_db=45']) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    sc = doc['scenario']
    assert sc['model_parameters']['c8'] == 3.2 and sc['model_overrides'] == {'c8': 3.2}
    assert sc['gains']['k'] == [3.0, 1.5, 6.0] and sc['gains']['alpha'] == [1.2, 1.0, 0.9]
    assert sc['noise']['snr_db'] == 45
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'controller': {'kk': [1, 2, 3]}}))
    with pytest.raises(ConfigError, match=r"unknown key 'controller\.kk' \(value \[1, 2, 3\]\)"):
        load_gains_file(bad)
    # A gains file of another law names it; a gain of another law, or an unknown law, is refused.
    st = tmp_path / 'st.yaml'
    st.write_text(yaml.safe_dump({'controller': {'law': 'super_twisting', 'k1': [0.4, 0.5, 0.6]}}))
    assert load_gains_file(st) == {'controller.law': 'super_twisting', 'controller.k1': [0.4, 0.5, 0.6]}
    st.write_text(yaml.safe_dump({'controller': {'law': 'super_twisting', 'k': [1, 2, 3]}}))
    with pytest.raises(ConfigError, match=r"unknown key 'controller\.k' \(value \[1, 2, 3\]\); a gains file "
                                          r'gives law, k1, k2, k3, k4, windup_limit, d$'):
        load_gains_file(st)
    st.write_text(yaml.safe_dump({'controller': {'law': 'lqr'}}))
    with pytest.raises(ConfigError, match=r"key 'controller\.law': law 'lqr': no such law \(known laws: rise, "
                                          r'super_twisting\)$'):
        load_gains_file(st)
