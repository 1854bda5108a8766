"""Strict configuration reading (config_schema) and model YAML files: every error names the key and value."""

import re

import pytest
import yaml

from heli_sim.config_schema import ConfigError, Section, check_number, check_vector, load_yaml_mapping
from heli_sim.model import MODELS_DIR, ModelParameters, load_model, parameters_from_mapping, resolve_model_path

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
    (r'^m22: .*$', 'm22: sin', '', ["'m22'", "'sin'", "'cos_squared'", "'cos'"]),
    (r'^a33: .*$', 'a33: c16', '', ["'a33'", "'c15'", "'c15_rotor_speed_squared'"]),
    (r'^rotor_speed: .*$', 'rotor_speed: -1', '', ["'rotor_speed'", '>= 0', '-1']),
    (r'^rotor_speed_source: .*$', 'rotor_speed_source: rotor', '', ["'rotor_speed_source'", "'constant'",
                                                                    "'yaw_rate'"]),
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

def test_load_yaml_mapping_errors(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n', encoding='utf-8')
    with pytest.raises(ConfigError) as info:
        load_yaml_mapping(bad)
    assert str(bad) in str(info.value) and 'not valid YAML' in str(info.value)
    top = tmp_path / 'list.yaml'
    top.write_text('- 1\n- 2\n', encoding='utf-8')
    with pytest.raises(ConfigError) as info:
        load_yaml_mapping(top)
    assert str(top) in str(info.value) and 'mapping' in str(info.value) and 'list' in str(info.value)
    empty = tmp_path / 'empty.yaml'
    empty.write_text('', encoding='utf-8')
    with pytest.raises(ConfigError, match='mapping'):
        load_yaml_mapping(empty)
    good = tmp_path / 'good.yaml'
    good.write_text('a: 1\nb: [1, 2]\n', encoding='utf-8')
    assert load_yaml_mapping(good) == {'a': 1, 'b': [1, 2]}


# ----- Section and the checks -----

def test_section_reads_and_refuses_unknown_keys():
    sec = Section({'x': 1.5, 'n': 3, 'v': [1, 2, 3], 'c': 'b', 's': 'text', 'sub': {'y': 2}, 'typo': 9}, 'top')
    assert sec.number('x') == 1.5
    assert sec.integer('n') == 3
    assert sec.vector('v') == (1.0, 2.0, 3.0)
    assert sec.choice('c', ('a', 'b')) == 'b'
    assert sec.string('s') == 'text'
    sub = sec.section('sub')
    assert sub.number('y') == 2.0
    sub.finish()
    assert sec.number('absent', 4.0) == 4.0
    assert sec.has('x') and not sec.has('absent')
    with pytest.raises(ConfigError) as info:
        sec.finish()
    assert str(info.value) == "unknown key in 'top': 'top.typo' (value 9)"


def test_section_several_unknown_keys():
    sec = Section({'a': 1, 'b': 2}, '')
    with pytest.raises(ConfigError) as info:
        sec.finish()
    assert str(info.value) == "unknown keys: 'a' (value 1), 'b' (value 2)"


def test_section_messages():
    sec = Section({'n': 1.5, 'b': True, 'neg': -1, 's': 3, 'c': 'z', 'v': [1, 'x', 3], 'm': 5}, 'top')
    cases = [
        (lambda: sec.number('missing'), "missing key 'top.missing'"),
        (lambda: sec.integer('n'), "key 'top.n': expected an integer, got 1.5"),
        (lambda: sec.integer('b'), "key 'top.b': expected an integer, got True"),
        (lambda: sec.integer('neg', minimum=0), "key 'top.neg': must be >= 0, got -1"),
        (lambda: sec.string('s'), "key 'top.s': expected a string, got 3"),
        (lambda: sec.choice('c', ('x', 'y')), "key 'top.c': expected one of 'x', 'y', got 'z'"),
        (lambda: sec.vector('v'), "key 'top.v[1]': expected a number, got 'x'"),
        (lambda: sec.section('m'), 'top.m: expected a mapping of keys, got 5'),
    ]
    for call, message in cases:
        with pytest.raises(ConfigError) as info:
            call()
        assert str(info.value) == message


def test_section_of_none_is_empty():
    sec = Section({'empty': None}, '')
    sub = sec.section('empty')
    assert sub.number('x', 1.0) == 1.0
    sub.finish()


def test_check_number():
    assert check_number(3, 'k') == 3.0 and isinstance(check_number(3, 'k'), float)
    for value, expected in [(True, "key 'k': expected a number, got True"),
                            ('1', "key 'k': expected a number, got '1'"),
                            (None, "key 'k': expected a number, got None"),
                            (float('inf'), "key 'k': expected a finite number, got inf"),
                            (float('nan'), "key 'k': expected a finite number, got nan")]:
        with pytest.raises(ConfigError) as info:
            check_number(value, 'k')
        assert str(info.value) == expected
    with pytest.raises(ConfigError, match=r"must be > 0, got 0.0"):
        check_number(0.0, 'k', minimum=0.0, strict_minimum=True)
    assert check_number(0.0, 'k', minimum=0.0) == 0.0
    with pytest.raises(ConfigError, match=r"must be >= 1, got 0.5"):
        check_number(0.5, 'k', minimum=1.0)
    with pytest.raises(ConfigError, match=r"must be <= 89, got 90.0"):
        check_number(90.0, 'k', maximum=89.0)


def test_check_vector():
    assert check_vector([1, 2], 'v', length=2) == (1.0, 2.0)
    for value in ([1, 2], (1, 2, 3, 4), 'abc', 5, None, {'a': 1}):
        with pytest.raises(ConfigError) as info:
            check_vector(value, 'v')
        assert str(info.value).startswith("key 'v': expected a list of 3 numbers, got ")
    with pytest.raises(ConfigError, match=r"key 'v\[2\]': must be >= 0"):
        check_vector([1, 1, -1], 'v', minimum=0.0)


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)
