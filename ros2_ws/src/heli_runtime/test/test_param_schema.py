"""The parameter declaration loader (heli_runtime.param_schema), on files written by the test. No ROS."""

import math

import pytest

from heli_runtime.param_schema import DeclarationError, load_declarations

GOOD = """\
node: demo
executable: demo_exe
description: a node for the test
parameters:
  rate:
    type: double
    default: 500
    unit: Hz
    description: >-
      the rate,
      folded over lines
    read_only: true
    validation: {bounds: [1.0, 1.0e+5]}
  gains:
    type: double_array
    default: [1, 2, 3]
    description: three gains
    validation: {fixed_size: 3, bounds: [0.0, 10.0]}
  angle:
    type: double_array
    default: !degrees [10.0, 20.0, 30.0]
    unit: rad
    description: angles
    validation: {fixed_size: 3, bounds: [-3.2, 3.2]}
  limit:
    type: double
    default: !degrees 80.0
    unit: rad
    description: a limit
  mode:
    type: string
    default: 'off'
    description: a mode
    validation: {one_of: ['off', 'on']}
  coefficients:
    type: double_array
    default: [0.0]
    description: six values or [0.0]
    validation: {fixed_size: 6, unset: [0.0]}
  seed:
    type: integer
    default: 7
    description: a seed
    validation: {bounds: [-1, 100]}
  names:
    type: string_array
    default: [a]
    description: names
  flag:
    type: bool
    default: true
    description: a flag
"""


@pytest.fixture
def demo(tmp_path):
    path = tmp_path / 'demo.yaml'
    path.write_text(GOOD)
    return load_declarations(path, 'demo_pkg')


def test_a_declaration_file_loads_with_its_defaults_in_si_units(demo):
    assert (demo.node, demo.executable, demo.package) == ('demo', 'demo_exe', 'demo_pkg')
    assert [s.name for s in demo.specs] == ['rate', 'gains', 'angle', 'limit', 'mode', 'coefficients', 'seed',
                                            'names', 'flag']
    d = demo.defaults()
    assert d['rate'] == 500.0 and isinstance(d['rate'], float)        # an integer for a double: coerced
    assert d['gains'] == [1.0, 2.0, 3.0] and all(isinstance(v, float) for v in d['gains'])
    assert d['angle'] == [math.radians(10.0), math.radians(20.0), math.radians(30.0)]
    assert type(d['angle']) is list and type(d['limit']) is float and d['limit'] == math.radians(80.0)
    assert d['mode'] == 'off' and d['flag'] is True and d['names'] == ['a']
    assert demo['rate'].description == 'the rate, folded over lines'


def test_rules_in_words_and_as_the_docs_show_defaults(demo):
    assert demo['rate'].rule() == 'fixed at start-up; in [1, 100000]'
    assert demo['gains'].rule() == '3 values; each in [0, 10]'
    assert demo['coefficients'].rule() == '6 values; or [0.0]'
    assert demo['mode'].rule() == 'one of off, on'
    assert demo['angle'].default_text() == '[10, 20, 30] deg'
    assert demo['limit'].default_text() == '80 deg'
    assert demo['mode'].default_text() == "'off'"
    assert demo['flag'].default_text() == 'true'
    assert demo['rate'].default_text() == '500.0' and demo['gains'].default_text() == '[1.0, 2.0, 3.0]'


@pytest.mark.parametrize('name,value,reason', [
    ('rate', 0.5, 'rate: must be >= 1, got 0.5'),
    ('rate', 'fast', "rate: expected a number, got 'fast'"),
    ('rate', math.nan, 'rate: expected a finite number, got nan'),
    ('rate', True, 'rate: expected a number, got True'),
    ('gains', [1.0, 2.0], 'gains: expected a list of 3 numbers, got [1.0, 2.0]'),
    ('gains', [1.0, 11.0, 2.0], 'gains[1]: must be <= 10, got 11.0'),
    ('mode', 'maybe', "mode: expected one of off, on, got 'maybe'"),
    ('coefficients', [1.0], 'coefficients: expected a list of 6 numbers, got [1.0]'),
    ('seed', 1.5, 'seed: expected an integer, got 1.5'),
    ('seed', -2, 'seed: must be >= -1, got -2'),
    ('names', [], 'names: expected a string list, got []'),
    ('names', ['a', 3], "names: expected a string list, got ['a', 3]"),
    ('flag', 1, 'flag: expected a bool, got 1'),
])
def test_a_value_that_breaks_its_rule_is_refused_naming_parameter_value_and_rule(demo, name, value, reason):
    assert demo[name].check(demo[name].coerce(value)) == reason


def test_accepted_values(demo):
    for name, value in [('rate', 1), ('gains', [0, 10, 5]), ('coefficients', [0.0]),
                        ('coefficients', [0.1] * 6), ('seed', -1), ('names', ['x', 'y']), ('flag', False)]:
        assert demo[name].check(demo[name].coerce(value)) is None, (name, value)


def test_check_values_of_a_mapping_names_the_node(demo):
    assert demo.check_values({'rate': 200, 'use_sim_time': True}) == {'rate': 200.0, 'use_sim_time': True}
    with pytest.raises(ValueError, match=r"^demo: parameter rate: must be >= 1, got 0.0$"):
        demo.check_values({'rate': 0.0})
    with pytest.raises(ValueError, match=r"^demo: no parameter 'rat' \(declared: rate, gains, "):
        demo.check_values({'rat': 1.0})


@pytest.mark.parametrize('entry,message', [
    ('x: {type: float, default: 1.0, description: d}', "parameter x: type 'float' is not one of bool, integer"),
    ('x: {type: double, description: d}', "parameter x: no 'default'"),
    ('x: {type: double, default: 1.0, description: d, unit: s, range: [0, 1]}', "parameter x: unknown keys ['range']"),
    ('x: {type: double, default: 1.0, description: d, validation: {min: 0}}',
     "parameter x: unknown validation keys ['min']"),
    ('x: {type: double, default: 1.0, description: d, validation: {bounds: [0, 1.0e6]}}',
     'parameter x: bounds must be [minimum, maximum] (numbers; YAML writes 1.0e+6)'),
    ('x: {type: double, default: 2.0, description: d, validation: {bounds: [0.0, 1.0]}}',
     'the default breaks its own rule: x: must be <= 1, got 2.0'),
])
def test_a_bad_declaration_file_is_refused_naming_file_and_entry(tmp_path, entry, message):
    path = tmp_path / 'bad.yaml'
    path.write_text('node: bad\nparameters:\n  ' + entry + '\n')
    with pytest.raises(DeclarationError) as info:
        load_declarations(path)
    assert str(info.value).startswith(str(path)) and message in str(info.value), str(info.value)


SIGNS_AND_POSITIVE = """\
node: law
parameters:
  signs:
    type: double_array
    default: [1.0, -1.0, -1.0]
    description: each +1 or -1
    validation: {fixed_size: 3, one_of: [-1.0, 1.0]}
  gain:
    type: double_array
    default: [2.0, 2.0, 2.0]
    description: positive gains
    validation: {fixed_size: 3, bounds: [0.0, 100.0], exclusive_minimum: true}
"""


def test_one_of_applies_to_each_element_and_an_exclusive_minimum_refuses_the_bound_itself(tmp_path):
    path = tmp_path / 'law.yaml'
    path.write_text(SIGNS_AND_POSITIVE)
    law = load_declarations(path)
    assert law['signs'].rule() == 'each one of -1.0, 1.0; 3 values'
    assert law['gain'].rule() == '3 values; each in (0, 100]'
    assert law['signs'].check([1.0, 1.0, -1.0]) is None
    assert law['signs'].check([1.0, 0.5, -1.0]) == 'signs[1]: expected one of -1.0, 1.0, got 0.5'
    assert law['gain'].check([1e-12, 100.0, 3.0]) is None
    assert law['gain'].check([1.0, 0.0, 3.0]) == 'gain[1]: must be > 0, got 0.0'
    assert law['gain'].violation([1.0, 2.0, 101.0]) == ('gain[2]', 'must be <= 100, got 101.0')


def test_a_default_that_breaks_an_exclusive_minimum_is_a_declaration_error(tmp_path):
    path = tmp_path / 'law.yaml'
    path.write_text(SIGNS_AND_POSITIVE.replace('default: [2.0, 2.0, 2.0]', 'default: [0.0, 2.0, 2.0]'))
    with pytest.raises(DeclarationError, match=r'the default breaks its own rule: gain\[0\]: must be > 0, got 0.0'):
        load_declarations(path)
