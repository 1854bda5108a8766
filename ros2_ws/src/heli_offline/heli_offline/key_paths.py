"""Key paths into a scenario mapping: `control_rate`, `noise.snr_db`, `controller.k[2]`, `model.c8`,
`initial_state[0]`. No ROS import.

A key path is dot-separated mapping keys, each optionally followed by list indices in brackets. Setting
one writes into the scenario mapping before it is read, so the scenario's own strict reader judges the
result (an unknown key or a value breaking its rule is refused with its name). Two conveniences:
- `model.<constant>` turns `model: <name>` into `model: {base: <name>, <constant>: value}`, the
  scenario form that overrides single constants of a model file;
- indexing a list the scenario does not write (`controller.k[2]` when `controller.k` is absent) starts
  from the list's default value (heli_offline.scenario_defaults, which the scenario reader reads too).

The command-line form of an override is `KEY=VALUE` (`--set model.c8=3.1`), VALUE read as YAML with
numbers in any Python float syntax (`1e-05`); `format_override` writes it back so that reading it gives
the same value exactly.
"""

import math
import re

import yaml

from heli_control.laws.law import GainError
from heli_control.laws.registry import DEFAULT_LAW, law_named
from heli_runtime.config_schema import ConfigError, load_yaml_mapping

from heli_offline.scenario_defaults import scenario_defaults

# Lists the scenario reader fills in when a scenario omits them, and its scalars (nominal values for
# relative draws): views of heli_offline.scenario_defaults, the one table of a scenario's defaults.
DEFAULT_LISTS = {k: v for k, v in scenario_defaults().items() if isinstance(v, list)}
DEFAULT_SCALARS = {k: v for k, v in scenario_defaults().items() if not isinstance(v, list)}

_SEGMENT = re.compile(r'([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$')


def parse_key_path(path):
    """'controller.k[2]' -> ['controller', 'k', 2]; a malformed path is refused with its text."""
    if not isinstance(path, str) or not path:
        raise ConfigError(f'key path: expected a text like controller.k[2], got {path!r}')
    tokens = []
    for part in path.split('.'):
        match = _SEGMENT.match(part)
        if not match:
            raise ConfigError(f"key path {path!r}: '{part}' is not a key name with optional [index] suffixes")
        tokens.append(match.group(1))
        tokens.extend(int(i) for i in re.findall(r'\[(\d+)\]', match.group(2)))
    return tokens


def _prefix(tokens):
    text = ''
    for tok in tokens:
        text += f'[{tok}]' if isinstance(tok, int) else (f'.{tok}' if text else tok)
    return text


def _model_as_mapping(data, tokens):
    if tokens[0] == 'model' and len(tokens) > 1 and not isinstance(data.get('model'), dict):
        base = data.get('model', 'default')
        data['model'] = {'base': base}


def set_key_path(data, path, value):
    """Set `path` in the scenario mapping `data` (in place)."""
    tokens = parse_key_path(path)
    _model_as_mapping(data, tokens)
    node = data
    for i, tok in enumerate(tokens[:-1]):
        nxt = tokens[i + 1]
        where = _prefix(tokens[:i + 1])
        if isinstance(tok, str):
            if not isinstance(node, dict):
                raise ConfigError(f"key path {path!r}: '{_prefix(tokens[:i])}' is not a section (value {node!r})")
            if tok not in node or node[tok] is None:
                if isinstance(nxt, int):
                    if where not in DEFAULT_LISTS:
                        raise ConfigError(f"key path {path!r}: the scenario has no list '{where}' to index; "
                                          f'set the whole list')
                    node[tok] = list(DEFAULT_LISTS[where])
                else:
                    node[tok] = {}
            node = node[tok]
        else:
            node = _index(node, tok, path, tokens[:i])
    last = tokens[-1]
    if isinstance(last, str):
        if not isinstance(node, dict):
            raise ConfigError(f"key path {path!r}: '{_prefix(tokens[:-1])}' is not a section (value {node!r})")
        node[last] = value
    else:
        _index(node, last, path, tokens[:-1])
        node[last] = value


def _index(node, index, path, parent_tokens):
    if not isinstance(node, list):
        raise ConfigError(f"key path {path!r}: '{_prefix(parent_tokens)}' is not a list (value {node!r})")
    if index >= len(node):
        raise ConfigError(f"key path {path!r}: index {index} is out of range for '{_prefix(parent_tokens)}' "
                          f'({len(node)} values)')
    return node[index]


def nominal_value(data, path):
    """The value `path` has in the scenario mapping `data` (its default when the scenario omits it; a
    model constant from the model file), for draws relative to the nominal value."""
    from heli_sim.models.registry import load_model

    tokens = parse_key_path(path)
    if tokens[0] == 'model' and len(tokens) == 2:
        model = data.get('model', 'default')
        base, overrides = (model.get('base', 'default'), model) if isinstance(model, dict) else (model, {})
        if tokens[1] in overrides:
            return overrides[tokens[1]]
        params = load_model(base).p
        if not hasattr(params, tokens[1]) or tokens[1] == 'name':
            raise ConfigError(f"key path {path!r}: '{tokens[1]}' is not a model constant")
        return getattr(params, tokens[1])
    node = data
    for tok in tokens:
        if isinstance(tok, str) and isinstance(node, dict) and tok in node:
            node = node[tok]
        elif isinstance(tok, int) and isinstance(node, list) and tok < len(node):
            node = node[tok]
        else:
            return _default_value(path, tokens)
    return node


def _default_value(path, tokens):
    if path in DEFAULT_SCALARS:
        return DEFAULT_SCALARS[path]
    listed = DEFAULT_LISTS.get(_prefix(tokens[:-1]))
    if listed is not None and isinstance(tokens[-1], int) and tokens[-1] < len(listed):
        return listed[tokens[-1]]
    raise ConfigError(f"key path {path!r}: the scenario gives no value and no default is known; "
                      f'give the value in the scenario or draw it with absolute bounds')


def parse_value(text):
    """A command-line value: an integer, a float (any Python float syntax), else YAML (lists, names)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f'value {text!r}: not valid YAML: {exc}') from None


def parse_set_argument(text):
    """'controller.k[2]=5' -> ('controller.k[2]', 5); the key path is checked for its form."""
    if '=' not in text:
        raise ConfigError(f'--set {text!r}: expected KEY=VALUE, for example model.c8=3.1')
    key, value = text.split('=', 1)
    key = key.strip()
    parse_key_path(key)
    return key, parse_value(value.strip())


def format_value(value):
    """The text parse_value reads back as exactly `value` (floats by repr: shortest round-trip)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f'format_value: non-finite value {value!r}')
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(format_value(v) for v in value) + ']'
    return str(value)


def format_override(key, value):
    return f'{key}={format_value(value)}'


def load_gains_file(path):
    """The overrides of a gains file: a YAML scenario fragment `controller: {law: <name>, <gain>: [...],
    d: [...]}` (law left out: rise, whose gains are k, beta, alpha; any subset of the law's gains), as
    written by a tuning study."""
    data = load_yaml_mapping(path)
    unknown = sorted(set(data) - {'controller'})
    if unknown or not isinstance(data.get('controller'), dict):
        raise ConfigError(f"{path}: a gains file holds one section 'controller' with a law's gains (rise: k, beta, "
                          f"alpha, d); got keys {sorted(data)}")
    try:
        law = law_named(data['controller'].get('law', DEFAULT_LAW))
    except GainError as exc:
        raise ConfigError(f"{path}: key 'controller.law': {exc}") from None
    allowed = ('law', *law.parameter_names)
    bad = sorted(set(data['controller']) - set(allowed))
    if bad:
        raise ConfigError(f"{path}: unknown key 'controller.{bad[0]}' (value {data['controller'][bad[0]]!r}); "
                          f"a gains file gives {', '.join(allowed)}")
    return {f'controller.{k}': v for k, v in data['controller'].items()}
