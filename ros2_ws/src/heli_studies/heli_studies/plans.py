"""A checked study and its runs: the Study, the plan of one run, its seed and draws, the checks of a
drawn or given value against the scenario, and the study-file readers that the common part of a study
file and every kind's section share (key paths, counts, relative paths). No ROS import.

Every run has its own seed, derived from the study seed and the run's spawn key with numpy's
SeedSequence; its values come from a generator of that seed, so a run's values and results do not
depend on which process computes it or in which order.
"""

import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from heli_control.laws.rise.law import GainError
from heli_offline.key_paths import format_override, nominal_value, parse_key_path
from heli_offline.scenario import apply_overrides, scenario_from_mapping
from heli_runtime.config_schema import ConfigError
from heli_sim.models.paper.model import MODEL_KEYS

from heli_studies.distributions import RunSeed, parse_distribution

# Model constants a `model.*` draw covers: every numeric constant entering the equations of motion.
_CHOICES = ('rotor_speed_source', 'a33', 'm22', 'c_delta')
WILDCARD_MODEL_KEYS = tuple(k for k in MODEL_KEYS if k not in _CHOICES + ('rotor_speed', 'A_lat', 'B_lon'))
SCENARIO_ERRORS = (ConfigError, GainError, ValueError)


@dataclass
class RunPlan:
    """One run: its index in the table, its seed, the values it draws (by key path) and every key
    path it sets over the study's base scenario."""
    index: int
    seed: int
    values: dict
    overrides: dict
    variant: str = None
    group: int = None

    def set_arguments(self):
        """The run's overrides in `--set KEY=VALUE` form (with the study's fixed ones, a replay)."""
        return ' '.join(f'--set {shlex.quote(format_override(k, v))}' for k, v in self.overrides.items())


@dataclass
class Study:
    kind: str                  # the name of its StudyKind (kinds.py)
    name: str
    path: str
    scenario: str
    seed: int
    fixed: dict
    base_data: dict
    draws: dict = field(default_factory=dict)
    runs: int = 1
    grid: dict = field(default_factory=dict)
    variants: dict = field(default_factory=dict)
    success_rms_deg: float = 1.0
    chunk: int = None
    options: dict = field(default_factory=dict)   # the settings of a kind's own section (tune, sensitivity)
    description: str = ''

    def replay_prefix(self):
        """`./heli offline <scenario> --set ...` with the study's fixed overrides."""
        fixed = ' '.join(f'--set {shlex.quote(format_override(k, v))}' for k, v in self.fixed.items())
        return f'./heli offline {self.scenario} {fixed}'.rstrip()

    def replay_command(self, overrides):
        """The command that flies one run again: the replay prefix and the run's `overrides` (its
        overrides column of runs.csv: space-separated KEY=VALUE)."""
        return f'{self.replay_prefix()} ' + ' '.join(f'--set {shlex.quote(o)}' for o in overrides.split())


def run_seed_sequence(study_seed, *key):
    return np.random.SeedSequence(study_seed, spawn_key=tuple(key))


def draw_values(draws, study_seed, *key):
    """(run seed, {key: value}) of the run with spawn key `key`: the run seed is the first word of its
    SeedSequence; the values come, in the study's key order, from a generator seeded by that sequence."""
    sequence = run_seed_sequence(study_seed, *key)
    seed = int(sequence.generate_state(1, dtype=np.uint32)[0])
    rng = np.random.default_rng(sequence)
    values = {}
    for name, dist in draws.items():
        values[name] = seed if isinstance(dist, RunSeed) else dist.draw(rng)
    return seed, values


def drawn_plans(study, count, *stream):
    """`count` runs of the study's draws on the base scenario, spawn keys (*stream, i) for i < count."""
    plans = []
    for i in range(count):
        seed, values = draw_values(study.draws, study.seed, *stream, i)
        plans.append(RunPlan(index=i, seed=seed, values=values, overrides=dict(values)))
    return plans


def check_path(key, where):
    try:
        parse_key_path(key)
    except ConfigError as exc:
        raise ConfigError(f"key '{where}.{key}': {exc}") from None


def check_value(base_data, key, value, where, what):
    """Build the scenario with `key` at `value`; a refusal names the study field and the value."""
    try:
        scenario_from_mapping(apply_overrides(base_data, {key: value}))
    except SCENARIO_ERRORS as exc:
        raise ConfigError(f"key '{where}': {what} {value!r} is refused by the scenario: {exc}") from None


def read_draws(raw, where, base_data, allow=None):
    """{key path: Distribution}, with `model.*` expanded, each checked at the edges of its support."""
    if not isinstance(raw, dict):
        raise ConfigError(f"key '{where}': expected a mapping of key paths to distributions, got {raw!r}")
    draws = {}
    for key, spec in raw.items():
        if key == 'model.*':
            for constant in WILDCARD_MODEL_KEYS:
                name = f'model.{constant}'
                if name not in raw:
                    draws[name] = (spec, f'{where}.model.*')
            continue
        check_path(key, where)
        draws[key] = (spec, f'{where}.{key}')
    result = {}
    for key, (spec, field_name) in draws.items():
        dist = parse_distribution(spec, f"key '{field_name}'", nominal=lambda k=key: _nominal(base_data, k, field_name))
        if allow is not None and not allow(dist):
            raise ConfigError(f"key '{field_name}': a {dist.name} distribution cannot be used here")
        for point in dist.support_points():
            check_value(base_data, key, point, field_name if field_name.endswith(key) else f'{field_name} ({key})',
                        f'the edge of its support ({dist.describe()}),')
        result[key] = dist
    return result


def read_count(top, key, default):
    """A count key of a study file (runs, samples): an integer >= 1; with `default` ... the key is required."""
    value = top.raw(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"key '{key}': expected an integer >= 1, got {value!r}")
    if value < 1:
        raise ConfigError(f"key '{key}': must be >= 1, got {value!r}")
    return value


def resolve_relative(path_text, study_dir):
    """A path as given, or relative to the study file's folder when it exists there."""
    candidate = Path(path_text)
    if not candidate.is_absolute() and study_dir is not None and (Path(study_dir) / candidate).exists():
        return str(Path(study_dir) / candidate)
    return path_text


def _nominal(base_data, key, field_name):
    try:
        return nominal_value(base_data, key)
    except ConfigError as exc:
        raise ConfigError(f"key '{field_name}': {exc}") from None
