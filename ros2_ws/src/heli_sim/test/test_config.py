"""Model YAML files read strictly (heli_runtime.config_schema): every error names the file, the key and the value."""

import re

import pytest
import yaml

from heli_runtime.config_schema import ConfigError

from heli_sim.models.paper.model import ModelParameters, parameters_from_mapping
from heli_sim.models.registry import MODELS, load_model, resolve_model_path

MODELS_DIR = MODELS['paper'].folder

DEFAULT_TEXT = (MODELS_DIR / 'default.yaml').read_text(encoding='utf-8')


def _edited(tmp_path, pattern, replacement, append=''):
    text, count = re.subn(pattern, replacement, DEFAULT_TEXT, flags=re.M)
    assert count == 1, f'pattern {pattern!r} matched {count} lines'
    path = tmp_path / 'edited.yaml'
    path.write_text(text + append, encoding='utf-8')
    return path


def _error(path):
    with pytest.raises(ConfigError) as info:
        load_model(str(path))
    return str(info.value)


# ----- model files -----

def test_model_files_load():
    for name in ('default', 'paper_literal'):
        m = load_model(name)
        assert m.name == name
        assert isinstance(m.p, ModelParameters)
    # By path too; the name comes from the file.
    assert load_model(str(MODELS_DIR / 'default.yaml')).p == load_model('default').p


def test_copied_default_loads_identically(tmp_path):
    path = tmp_path / 'copy.yaml'
    path.write_text(DEFAULT_TEXT, encoding='utf-8')
    assert load_model(str(path)).p == load_model('default').p


MODEL_ERRORS = [
    # (pattern, replacement, appended text, words the message must contain)
    (r'^c5: .*$', '', '', ["'c5'", 'missing']),
    (r'^c0: .*$', 'c0: 7.5', '\nc99: 1\n', ["'c99'", 'unknown', '1']),
    (r'^c3: .*$', 'c3: abc', '', ["'c3'", "'abc'", 'number']),
    (r'^c3: .*$', 'c3: .nan', '', ["'c3'", 'finite']),
    (r'^c3: .*$', 'c3: true', '', ["'c3'", 'True', 'number']),
    (r'^m22: .*$', 'm22: sin', '', ["'m22'", "'sin'", "cos_squared", "cos"]),
    (r'^a33: .*$', 'a33: c16', '', ["'a33'", "c15", "c15_rotor_speed_squared"]),
    (r'^rotor_speed: .*$', 'rotor_speed: -1', '', ["'rotor_speed'", '>= 0', '-1']),
    (r'^rotor_speed_source: .*$', 'rotor_speed_source: rotor', '', ["'rotor_speed_source'", "constant",
                                                                    "yaw_rate"]),
    (r'^name: .*$', 'name: 5', '', ["'name'", 'string', '5']),
]


@pytest.mark.parametrize('pattern, replacement, append, words', MODEL_ERRORS,
                         ids=[case[1].split(':')[0] + '-' + case[3][0].strip("'") for case in MODEL_ERRORS])
def test_model_file_errors_name_key_and_value(tmp_path, pattern, replacement, append, words):
    msg = _error(_edited(tmp_path, pattern, replacement, append))
    for word in words:
        assert word in msg, (word, msg)


def test_model_file_errors_name_the_file(tmp_path):
    # config_schema's contract: an error names the file, the key and the value. A model given by path
    # may be referenced from a scenario file; without its own path the user looks in the wrong file.
    without_path = []
    for pattern, replacement, append, _ in MODEL_ERRORS:
        path = _edited(tmp_path, pattern, replacement, append)
        msg = _error(path)
        if str(path) not in msg:
            without_path.append(msg)
    assert without_path == []


def test_unknown_model_name_lists_known_models():
    with pytest.raises(ConfigError) as info:
        resolve_model_path('no_such_model')
    msg = str(info.value)
    assert "'no_such_model'" in msg and 'default' in msg and 'paper_literal' in msg


def test_missing_model_file_names_the_path(tmp_path):
    path = tmp_path / 'absent.yaml'
    with pytest.raises(ConfigError) as info:
        load_model(str(path))
    assert str(path) in str(info.value) and 'cannot read' in str(info.value)


def test_parameters_from_mapping_refuses_unknown_and_missing():
    data = yaml.safe_load(DEFAULT_TEXT)
    assert parameters_from_mapping(dict(data)).c3 == -4.143
    with pytest.raises(ConfigError, match=r"'c99'"):
        parameters_from_mapping({**data, 'c99': 1.0}, where='here')
    del data['K_ped']
    with pytest.raises(ConfigError, match=r"'K_ped'"):
        parameters_from_mapping(data)


# ----- YAML reading -----
