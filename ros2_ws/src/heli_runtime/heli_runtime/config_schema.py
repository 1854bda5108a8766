"""Strict reading of the project's YAML configuration files (scenario, study, model). No ROS import.

Every value a user writes is checked here, so that a typo or a wrong type is refused with an error that
names the file, the key and the value, instead of silently falling back to a default. The rules are the
ones node parameters use (heli_runtime.param_schema.ParameterSpec): a key that becomes a node parameter
is read with that parameter's declared spec (`Section.declared`), so its rule is written once, in the
node's parameter file; a key of a file alone is read with a spec made on the spot (`number`, `vector`,
...), which goes through the same checks and wording.
"""

from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import yaml

from heli_runtime.param_schema import ParameterSpec


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def load_yaml_mapping(path):
    """Read a YAML file whose top level must be a mapping; errors name the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read the file: {exc.strerror}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: the top level must be a mapping of keys, got {type(data).__name__}')
    return data


def resolve_named_file(name_or_path, directory, kind):
    """A configuration file given by name (a YAML file in `directory`) or by its path."""
    candidate = Path(name_or_path)
    if candidate.suffix in ('.yaml', '.yml') or candidate.exists():
        return candidate
    named = Path(directory) / f'{name_or_path}.yaml'
    if not named.exists():
        known = ', '.join(sorted(p.stem for p in Path(directory).glob('*.yaml')))
        raise ConfigError(f'{kind} {name_or_path!r}: no such {kind} file (known {kind}s: {known})')
    return named


def checked(spec, value, name=None):
    """`value` coerced and checked by `spec` under the key name `name` (default: the spec's name); a
    ConfigError "key 'name[i]': rule, got value" when it breaks the rule."""
    spec = spec if name is None else replace(spec, name=name)
    value = spec.coerce(value)
    found = spec.violation(value)
    if found is not None:
        raise ConfigError(f"key '{found[0]}': {found[1]}")
    if spec.type == 'double':
        return float(value)
    if spec.type == 'double_array':
        return tuple(float(v) for v in value)
    return value


def in_unit(spec, factor, name):
    """`spec` for a key written in another unit: value and bounds times `factor` (degrees for radians)."""
    minimum = None if spec.minimum is None else spec.minimum * factor
    maximum = None if spec.maximum is None else spec.maximum * factor
    return replace(spec, name=name, minimum=minimum, maximum=maximum, default=None, unset=None)


def check_number(value, name, minimum=None, maximum=None, strict_minimum=False):
    """A finite real number (bool refused), optionally within [minimum, maximum] ((minimum, ...] strict)."""
    return checked(ParameterSpec(name=name, type='double', default=None, description='', minimum=minimum,
                                 maximum=maximum, exclusive_minimum=strict_minimum), value)


def check_vector(value, name, length=3, minimum=None, maximum=None, strict_minimum=False):
    """A list of `length` finite numbers, each optionally within bounds, as a tuple of floats."""
    spec = ParameterSpec(name=name, type='double_array', default=None, description='', minimum=minimum,
                         maximum=maximum, exclusive_minimum=strict_minimum, length=length)
    if isinstance(value, (list, tuple)) and len(value) == length:
        for i, v in enumerate(value):   # a non-number element is named by its index
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"key '{name}[{i}]': expected a number, got {v!r}")
    return checked(spec, value)


# The readers that want to know which declared spec each key is read with (`declarations_read`).
_declaration_listeners = []


@contextmanager
def declarations_read():
    """Within the block, every key read by `Section.declared` is noted: yields {key name: (spec, factor)},
    the spec of the parameter the key becomes and the factor of the key's own unit (None: the spec's).
    What a key means and its unit thus come from the declaration that checks it."""
    seen = {}
    _declaration_listeners.append(seen)
    try:
        yield seen
    finally:
        _declaration_listeners.remove(seen)


class Section:
    """A mapping being read: remembers where it came from and which keys were used.

    `finish()` refuses any key that no reader asked for (an unknown key is almost always a typo).
    """

    def __init__(self, data, where):
        if not isinstance(data, dict):
            raise ConfigError(f'{where}: expected a mapping of keys, got {data!r}')
        self._data = data
        self._where = where
        self._used = set()

    def _name(self, key):
        return f'{self._where}.{key}' if self._where else key

    def has(self, key):
        return key in self._data

    def raw(self, key, default=...):
        self._used.add(key)
        if key not in self._data:
            if default is ...:
                raise ConfigError(f"missing key '{self._name(key)}'")
            return default
        return self._data[key]

    def declared(self, key, spec, default=..., factor=None):
        """The key read by a declared parameter's rule (type, bounds, choices, size): the parameter it
        becomes. `factor` scales value and bounds for a key written in another unit (the result stays in
        the key's unit). Left out: `default`, or the parameter's declared default."""
        if key not in self._data and default is ...:
            default = spec.default
        value = self.raw(key, default)
        for seen in _declaration_listeners:
            seen[self._name(key)] = (spec, factor)
        rule = in_unit(spec, factor, self._name(key)) if factor is not None else spec
        return checked(rule, value, self._name(key))

    def number(self, key, default=..., minimum=None, maximum=None, strict_minimum=False):
        value = self.raw(key, default)
        return check_number(value, self._name(key), minimum, maximum, strict_minimum)

    def integer(self, key, default=..., minimum=None):
        value = self.raw(key, default)
        return checked(ParameterSpec(name=self._name(key), type='integer', default=None, description='',
                                     minimum=minimum), value)

    def boolean(self, key, default=...):
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise ConfigError(f"key '{self._name(key)}': expected true or false, got {value!r}")
        return value

    def vector(self, key, default=..., length=3, minimum=None, maximum=None, strict_minimum=False):
        value = self.raw(key, default)
        return check_vector(value, self._name(key), length, minimum, maximum, strict_minimum)

    def choice(self, key, choices, default=...):
        value = self.raw(key, default)
        return checked(ParameterSpec(name=self._name(key), type='string', default=None, description='',
                                     choices=tuple(choices)), value)

    def string(self, key, default=...):
        value = self.raw(key, default)
        return checked(ParameterSpec(name=self._name(key), type='string', default=None, description=''), value)

    def section(self, key, default=...):
        value = self.raw(key, default)
        return Section({} if value is None else value, self._name(key))

    def unread(self):
        """The keys no reader has asked for yet, in file order."""
        return [key for key in self._data if key not in self._used]

    def ignore_rest(self):
        """Accept the keys not read (a disabled section keeps its settings for later)."""
        self._used.update(self._data)

    def finish(self):
        unknown = sorted(set(self._data) - self._used, key=str)
        if unknown:
            where = f" in '{self._where}'" if self._where else ''
            raise ConfigError(
                f'unknown key{"s" if len(unknown) > 1 else ""}{where}: '
                + ', '.join(f"'{self._name(k)}' (value {self._data[k]!r})" for k in unknown))
