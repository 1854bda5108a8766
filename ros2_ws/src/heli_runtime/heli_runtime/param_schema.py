"""Declarative parameter files: each node's parameters written once, in YAML. No ROS import.

One file per node, `<package>/config/parameters/<node>.yaml`, in the spirit of ros2_controllers'
generate_parameter_library:

    node: rise_controller
    executable: rise_controller
    description: one line on the node
    parameters:
      rate:
        type: double            # bool | integer | double | string | double_array | string_array
        default: 500.0          # `!degrees [10.0, 15.0]` for an angle written in degrees (stored in rad)
        unit: Hz
        description: what it does
        read_only: true         # fixed at start-up: a run-time set is refused
        validation:             # all optional
          bounds: [1.0, 100000.0]     # inclusive; each element of an array
          one_of: [a, b]
          fixed_size: 3               # arrays
          unset: [0.0]                # one more accepted value outside the rules, with a meaning

From a file come the node's ParameterDescriptors and checks (heli_runtime.params, with rclpy), the checks
of the scenario's mapping to node parameters, the generated stack parameter files and the docs table.
Every refusal names the parameter, the value and the rule.
"""

import importlib
import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import yaml

TYPES = ('bool', 'integer', 'double', 'string', 'double_array', 'string_array')
# The word a refusal uses for each type ("expected a number, got 'x'").
NOUNS = {'bool': 'bool', 'integer': 'integer', 'double': 'number', 'string': 'string',
         'double_array': 'number list', 'string_array': 'string list'}
ENTRY_KEYS = {'type', 'default', 'unit', 'description', 'read_only', 'validation'}
VALIDATION_KEYS = {'bounds', 'exclusive_minimum', 'one_of', 'fixed_size', 'unset'}
# Parameters rclpy declares on every node itself.
RCLPY_BUILTIN = ('use_sim_time', 'start_type_description_service')
QOS_OVERRIDE_PREFIX = 'qos_overrides.'   # rclpy's per-topic QoS parameters (heli_runtime.topics)


def rclpy_builtin(name):
    """Whether parameter `name` is one rclpy declares itself (not in a node's parameter file)."""
    return name in RCLPY_BUILTIN or name.startswith(QOS_OVERRIDE_PREFIX)


class DeclarationError(ValueError):
    """A parameter file breaks the format; the message names the file and the entry."""


class Degrees(list):
    """A default written in degrees (`!degrees [...]`): the list holds radians, `degrees` the text."""

    def __init__(self, degrees):
        super().__init__(math.radians(v) for v in degrees)
        self.degrees = list(degrees)


class DegreesScalar(float):
    """A scalar default written in degrees: the float is radians, `degrees` the written value."""

    def __new__(cls, degrees):
        value = super().__new__(cls, math.radians(degrees))
        value.degrees = degrees
        return value


class _Loader(yaml.SafeLoader):
    pass


def _degrees(loader, node):
    try:
        if isinstance(node, yaml.SequenceNode):
            return Degrees([float(v) for v in loader.construct_sequence(node)])
        return DegreesScalar(float(loader.construct_scalar(node)))
    except (TypeError, ValueError):
        raise DeclarationError(f'!degrees expects numbers, got {node.value!r}') from None


def plain(value):
    """A default as a plain Python value (a list, a float): what rclpy and yaml.safe_dump take."""
    if isinstance(value, list):
        return list(value)
    if isinstance(value, DegreesScalar):
        return float(value)
    return value


_Loader.add_constructor('!degrees', _degrees)


def _is_int(v):
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_sequence(v):
    return hasattr(v, '__len__') and not isinstance(v, (str, bytes, dict))


def _choices(choices):
    return ', '.join(repr(c) if c == '' else str(c) for c in choices)


def _fmt(x):
    return f'{x:g}' if isinstance(x, float) else str(x)


@dataclass
class ParameterSpec:
    """One declared parameter: what `ros2 param describe` shows and the rule the node enforces."""

    name: str
    type: str
    default: object
    description: str
    unit: str = ''
    read_only: bool = False
    minimum: float = None
    maximum: float = None
    exclusive_minimum: bool = False     # the minimum itself refused ("must be > 0")
    choices: tuple = ()                 # arrays: for each element
    length: int = None          # arrays: required number of elements
    unset: object = None        # a value accepted outside the rules (its meaning is in the description)

    @property
    def kind(self):
        return NOUNS[self.type]

    @property
    def is_array(self):
        return self.type.endswith('_array')

    def rule(self):
        """The rule in words, for descriptors and docs: 'fixed at start-up; 3 values; each in [0, 1]'."""
        parts = []
        if self.read_only:
            parts.append('fixed at start-up')
        if self.choices:
            parts.append(f"{'each ' if self.is_array else ''}one of " + _choices(self.choices))
        if self.length is not None:
            parts.append(f'{self.length} values')
        if self.minimum is not None or self.maximum is not None:
            lo = '-inf' if self.minimum is None else _fmt(self.minimum)
            hi = 'inf' if self.maximum is None else _fmt(self.maximum)
            opening = '(' if self.exclusive_minimum else '['
            parts.append(f"{'each ' if self.is_array else ''}in {opening}{lo}, {hi}]")
        if self.unset is not None:
            parts.append(f'or {list(self.unset) if _is_sequence(self.unset) else self.unset!r}')
        return '; '.join(parts)

    def coerce(self, value):
        """An integer for a floating-point parameter becomes a float (YAML and the CLI write `500`)."""
        if self.type == 'double' and _is_int(value):
            return float(value)
        if self.type == 'double_array' and _is_sequence(value) and all(_is_int(v) for v in value):
            return [float(v) for v in value]   # rclpy gives integer arrays as array('q')
        return value

    def check(self, value):
        """None if `value` obeys this parameter's rule, else the reason (parameter, value, rule)."""
        found = self.violation(value)
        return None if found is None else f'{found[0]}: {found[1]}'

    def violation(self, value):
        """None if `value` obeys the rule, else (the parameter or element it breaks at, the rule broken
        with the value): ('k[2]', 'must be >= 1e-09, got 0.0'). Configuration files word it as
        "key 'controller.k[2]': ...", nodes as "k[2]: ..."."""
        shown = list(value) if _is_sequence(value) else value
        if self.unset is not None and _is_sequence(value) == _is_sequence(self.unset) and shown == (
                list(self.unset) if _is_sequence(self.unset) else self.unset):
            return None
        if self.is_array and self.length is not None and not (
                _is_sequence(value) and len(value) == self.length and self._of_type(value)):
            noun = 'numbers' if self.type == 'double_array' else 'strings'
            return self.name, f'expected a list of {self.length} {noun}, got {shown!r}'
        if not self._of_type(value):
            article = 'an' if self.kind[0] in 'aeiou' else 'a'
            return self.name, f'expected {article} {self.kind}, got {shown!r}'
        if not self.is_array:
            return self._check_element(self.name, value)
        for i, v in enumerate(value):
            found = self._check_element(f'{self.name}[{i}]', v)
            if found:
                return found
        return None

    def _of_type(self, value):
        t = self.type
        if t == 'bool':
            return isinstance(value, bool)
        if t == 'integer':
            return _is_int(value)
        if t == 'double':
            return _is_number(value)
        if t == 'string':
            return isinstance(value, str)
        if t == 'string_array':
            return _is_sequence(value) and len(value) > 0 and all(isinstance(v, str) for v in value)
        return _is_sequence(value) and all(_is_number(v) for v in value)

    def _check_element(self, label, v):
        if isinstance(v, float) and not math.isfinite(v):
            return label, f'expected a finite number, got {v!r}'
        if self.choices and v not in self.choices:
            return label, f'expected one of {_choices(self.choices)}, got {v!r}'
        if not _is_number(v):
            return None
        if self.minimum is not None and self.exclusive_minimum and not v > self.minimum:
            return label, f'must be > {_fmt(self.minimum)}, got {v!r}'
        if self.minimum is not None and v < self.minimum:
            return label, f'must be >= {_fmt(self.minimum)}, got {v!r}'
        if self.maximum is not None and v > self.maximum:
            return label, f'must be <= {_fmt(self.maximum)}, got {v!r}'
        return None

    def default_text(self):
        """The default as the docs show it (degrees where the file wrote degrees)."""
        d = self.default
        if isinstance(d, Degrees):
            return '[' + ', '.join(_fmt(v) for v in d.degrees) + '] deg'
        if isinstance(d, DegreesScalar):
            return f'{_fmt(d.degrees)} deg'
        if isinstance(d, str):
            return repr(d)
        if isinstance(d, bool):
            return str(d).lower()
        if isinstance(d, list):
            return '[' + ', '.join(repr(v) for v in d) + ']'
        return repr(d)


@dataclass
class NodeDeclarations:
    """The parsed parameter file of one node."""

    node: str
    package: str
    executable: str
    description: str
    path: Path
    specs: list = field(default_factory=list)

    def __getitem__(self, name):
        return self.by_name[name]

    @property
    def by_name(self):
        return {s.name: s for s in self.specs}

    def defaults(self):
        """{name: default} with plain lists (a Degrees default becomes its radians)."""
        return {s.name: plain(s.default) for s in self.specs}

    def check_values(self, values):
        """Coerced {name: value} of a mapping of parameter values (a parameter file, the scenario's
        mapping); ValueError names the node, the parameter, the value and the rule."""
        specs = self.by_name
        out = {}
        for name, value in values.items():
            if rclpy_builtin(name):
                out[name] = value
                continue
            spec = specs.get(name)
            if spec is None:
                raise ValueError(f'{self.node}: no parameter {name!r} (declared: {", ".join(specs)})')
            value = spec.coerce(value)
            reason = spec.check(value)
            if reason is not None:
                raise ValueError(f'{self.node}: parameter {reason}')
            out[name] = value
        return out


def load_declarations(path, package=''):
    """Read and check one parameter file."""
    path = Path(path)
    try:
        data = yaml.load(path.read_text(encoding='utf-8'), Loader=_Loader)
    except (OSError, yaml.YAMLError) as exc:
        raise DeclarationError(f'{path}: {exc}') from None
    if not isinstance(data, dict) or not isinstance(data.get('parameters'), dict):
        raise DeclarationError(f"{path}: expected a mapping with 'node' and 'parameters'")
    unknown = set(data) - {'node', 'executable', 'description', 'parameters'}
    if unknown:
        raise DeclarationError(f'{path}: unknown keys {sorted(unknown)}')
    decl = NodeDeclarations(node=data.get('node', path.stem), package=package,
                            executable=data.get('executable', data.get('node', path.stem)),
                            description=data.get('description', ''), path=path)
    for name, entry in data['parameters'].items():
        decl.specs.append(_spec(path, name, entry))
    return decl


def _spec(path, name, entry):
    where = f'{path}: parameter {name}'
    if not isinstance(entry, dict):
        raise DeclarationError(f'{where}: expected a mapping, got {entry!r}')
    unknown = set(entry) - ENTRY_KEYS
    if unknown:
        raise DeclarationError(f'{where}: unknown keys {sorted(unknown)}')
    for key in ('type', 'default', 'description'):
        if key not in entry:
            raise DeclarationError(f"{where}: no '{key}'")
    if entry['type'] not in TYPES:
        raise DeclarationError(f"{where}: type {entry['type']!r} is not one of {', '.join(TYPES)}")
    rules = entry.get('validation') or {}
    unknown = set(rules) - VALIDATION_KEYS
    if unknown:
        raise DeclarationError(f'{where}: unknown validation keys {sorted(unknown)}')
    bounds = rules.get('bounds', (None, None))
    if not isinstance(bounds, (list, tuple)) or len(bounds) != 2 or not all(
            b is None or _is_number(b) for b in bounds):
        raise DeclarationError(f'{where}: bounds must be [minimum, maximum] (numbers; YAML writes 1.0e+6), '
                               f'got {bounds!r}')
    spec = ParameterSpec(name=name, type=entry['type'], default=entry['default'],
                         description=' '.join(str(entry['description']).split()), unit=entry.get('unit', ''),
                         read_only=bool(entry.get('read_only', False)), minimum=bounds[0], maximum=bounds[1],
                         exclusive_minimum=bool(rules.get('exclusive_minimum', False)),
                         choices=tuple(rules.get('one_of', ())), length=rules.get('fixed_size'),
                         unset=rules.get('unset'))
    if not isinstance(spec.default, (Degrees, DegreesScalar)):
        spec.default = spec.coerce(spec.default)
    reason = spec.check(spec.default)
    if reason is not None:
        raise DeclarationError(f'{path}: the default breaks its own rule: {reason}')
    return spec


def parameters_dir(package):
    """<package>/config/parameters: beside the package's Python module in the source tree (a symlink
    install resolves to it), else in the install prefix's share/<package>/ (a plain install puts the
    module in <prefix>/lib/pythonX.Y/site-packages/<package>/)."""
    module_dir = Path(importlib.import_module(package).__file__).resolve().parent
    source = module_dir.parent / 'config' / 'parameters'
    if source.is_dir():
        return source
    return module_dir.parents[3] / 'share' / package / 'config' / 'parameters'


@cache
def declared(package, node):
    """The declarations of `node` of `package` (cached: read once per process)."""
    return load_declarations(parameters_dir(package) / f'{node}.yaml', package)


def declared_defaults(package, node):
    return declared(package, node).defaults()
