"""Strict reading of configuration files (heli_runtime.config_schema): sections, the checks of numbers
and vectors, and keys read by the rule of a declared parameter. No ROS."""

import math

import pytest

from heli_runtime.config_schema import ConfigError, Section, check_number, check_vector, load_yaml_mapping
from heli_runtime.param_schema import load_declarations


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
        (lambda: sec.choice('c', ('x', 'y')), "key 'top.c': expected one of x, y, got 'z'"),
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


def test_a_key_read_by_a_declared_parameter_follows_its_rule_and_unit(tmp_path):
    path = tmp_path / 'node.yaml'
    path.write_text("""\
node: node
parameters:
  angles:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: rad
    description: three angles
    validation: {fixed_size: 3, bounds: [-1.0, 1.0]}
  rate:
    type: double
    default: 500.0
    description: a rate
    validation: {bounds: [1.0, 1000.0]}
""")
    decl = load_declarations(path)
    sec = Section({'angles_deg': [10, -20, 57.0], 'rate': 200}, 'top')
    # Written in degrees, checked against the radian bounds turned into degrees (1 rad = 57.2958 deg).
    assert sec.declared('angles_deg', decl['angles'], factor=180.0 / math.pi) == (10.0, -20.0, 57.0)
    assert sec.declared('rate', decl['rate']) == 200.0 and isinstance(sec.declared('rate', decl['rate']), float)
    assert sec.declared('missing', decl['rate']) == 500.0
    sec.finish()
    with pytest.raises(ConfigError) as info:
        Section({'angles_deg': [10, 60, 0]}, 'top').declared('angles_deg', decl['angles'], factor=180.0 / math.pi)
    assert str(info.value) == "key 'top.angles_deg[1]': must be <= 57.2958, got 60.0"
    with pytest.raises(ConfigError) as info:
        Section({'rate': 0.5}, 'top').declared('rate', decl['rate'])
    assert str(info.value) == "key 'top.rate': must be >= 1, got 0.5"
