"""Strict reading of the project's YAML configuration files (model, scenario).

Every value a user writes is checked here, so that a typo or a wrong type is refused with an error that
names the file, the key and the value, instead of silently falling back to a default. No ROS import.
"""

import math
from pathlib import Path

import yaml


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

    def number(self, key, default=..., minimum=None, maximum=None, strict_minimum=False):
        value = self.raw(key, default)
        return check_number(value, self._name(key), minimum, maximum, strict_minimum)

    def integer(self, key, default=..., minimum=None):
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"key '{self._name(key)}': expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise ConfigError(f"key '{self._name(key)}': must be >= {minimum}, got {value!r}")
        return value

    def vector(self, key, default=..., length=3, minimum=None, maximum=None, strict_minimum=False):
        value = self.raw(key, default)
        return check_vector(value, self._name(key), length, minimum, maximum, strict_minimum)

    def choice(self, key, choices, default=...):
        value = self.raw(key, default)
        if value not in choices:
            allowed = ', '.join(repr(c) for c in choices)
            raise ConfigError(f"key '{self._name(key)}': expected one of {allowed}, got {value!r}")
        return value

    def string(self, key, default=...):
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise ConfigError(f"key '{self._name(key)}': expected a string, got {value!r}")
        return value

    def section(self, key, default=...):
        value = self.raw(key, default)
        return Section({} if value is None else value, self._name(key))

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


def check_number(value, name, minimum=None, maximum=None, strict_minimum=False):
    """A finite real number (bool refused), optionally within [minimum, maximum]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"key '{name}': expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"key '{name}': expected a finite number, got {value!r}")
    if minimum is not None:
        if strict_minimum and value <= minimum:
            raise ConfigError(f"key '{name}': must be > {minimum:g}, got {value!r}")
        if not strict_minimum and value < minimum:
            raise ConfigError(f"key '{name}': must be >= {minimum:g}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"key '{name}': must be <= {maximum:g}, got {value!r}")
    return value


def check_vector(value, name, length=3, minimum=None, maximum=None, strict_minimum=False):
    """A list of `length` finite numbers."""
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ConfigError(f"key '{name}': expected a list of {length} numbers, got {value!r}")
    return tuple(check_number(v, f'{name}[{i}]', minimum, maximum, strict_minimum)
                 for i, v in enumerate(value))
