"""The plant models by name: the one place a model is registered (one line per model). No ROS import.

A scenario's `model:` (and the plant node's `model` parameter) names a constant set, the stem of a YAML
file in a registered model's folder (`default`, `paper_literal`), or gives the path of a YAML file. A
file's dynamics is the model whose folder holds it; a file elsewhere names it with the key `dynamics`
(default `paper`).
"""

from functools import cache
from pathlib import Path

from heli_runtime.config_schema import ConfigError, load_yaml_mapping

from heli_sim.models import paper

MODELS = {model.name: model for model in (paper.MODEL,)}
DEFAULT_MODEL = 'paper'
DEFAULT_CONSTANTS = 'default'


def model_named(name, key='dynamics'):
    """The registered model `name`; a ConfigError naming the key, the value and the known models otherwise."""
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"key {key!r}: no such model dynamics {name!r} (known: {', '.join(MODELS)})") from None


@cache
def constant_sets():
    """{constant set name: (model, path)} over every registered model's folder."""
    found = {}
    for model in MODELS.values():
        for name, path in model.constant_sets().items():
            if name in found:
                raise RuntimeError(f'constant set {name!r}: in the folders of models {found[name][0].name} and '
                                   f'{model.name}; a name must be unique')
            found[name] = (model, path)
    return found


def model_sources():
    """Every model's compiled source files (the compiled kernels' cache keys)."""
    return tuple(path for model in MODELS.values() for path in model.sources)


def resolve_model_path(name_or_path, key='model'):
    """The YAML file of a constant set given by name ('default', 'paper_literal') or by path; a ConfigError
    naming the key, the value and the known names for an unknown name."""
    candidate = Path(str(name_or_path))
    if candidate.suffix in ('.yaml', '.yml') or candidate.exists():
        return candidate
    known = constant_sets()
    if name_or_path not in known:
        raise ConfigError(f"key {key!r}: no model {name_or_path!r} (known models: {', '.join(sorted(known))})")
    return known[name_or_path][1]


def _dynamics_of(path, data):
    """The registered model of a constant-set file: its folder's, else its `dynamics` key (default paper)."""
    folder = Path(path).resolve().parent
    owner = next((m for m in MODELS.values() if Path(m.folder).resolve() == folder), None)
    given = data.pop('dynamics', None)
    if given is None:
        return owner or MODELS[DEFAULT_MODEL]
    model = model_named(given)
    if owner is not None and model is not owner:
        raise ConfigError(f"key 'dynamics': {given!r}, but the file is in the folder of model {owner.name!r}")
    return model


_FILE_CACHE = {}


def _read_model_file(path):
    """The mapping of a model file, parsed once per file version (a study builds thousands of scenarios
    from one model file; PyYAML takes ~5 ms per parse)."""
    try:
        stat = Path(path).stat()
        key = (str(Path(path).resolve()), stat.st_mtime_ns, stat.st_size)
    except OSError:
        return load_yaml_mapping(path)   # names the file and the reason
    if key not in _FILE_CACHE:
        if len(_FILE_CACHE) > 64:
            _FILE_CACHE.clear()
        _FILE_CACHE[key] = load_yaml_mapping(path)
    return dict(_FILE_CACHE[key])


def load_model(name_or_path=DEFAULT_CONSTANTS, overrides=None):
    """The model object of a constant set (by name or path); `overrides` ({'c8': 3.1, ...}) replace single
    constants or choices of the file before it is checked, and an unknown one is refused with its name and
    value."""
    path = resolve_model_path(name_or_path)
    data = _read_model_file(path)
    try:
        dynamics = _dynamics_of(path, data)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None
    data.setdefault('name', path.stem)
    if not overrides:
        return dynamics.from_mapping(data, str(path))
    unknown = sorted(str(k) for k in overrides if k not in dynamics.keys)
    if unknown:
        raise ConfigError(', '.join(f"key 'model.{k}': not a model constant (value {overrides[k]!r})"
                                    for k in unknown) + f"; the model's keys are {', '.join(dynamics.keys)}")
    data.update(overrides)
    return dynamics.from_mapping(data, f'model {path.stem!r} with overrides')
