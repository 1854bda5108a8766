"""Study files: read strictly, checked in full before any run, and planned into runs. No ROS import.

A study names a base scenario, fixed overrides, the keys it varies and how, and a seed. Every run of a
study has its own seed, derived from the study seed and the run's index with numpy's SeedSequence
(spawn key (index,)), and draws its values from a generator of that seed: the runs, their values and
so their results do not depend on which process computes them or in which order.

    kind: monte_carlo | sweep | compare | tune | sensitivity    (the names of kinds.STUDY_KINDS)
    name: <text>                 (default: the file's stem)
    scenario: paper              a scenario name or a YAML path (relative paths: from the study file)
    seed: 1                      the study seed (an integer >= 0)
    set: {duration: 20, ...}     fixed key paths for every run
    success: {max_rms_e1_deg: 1.0}   a run succeeds when it does not diverge and every axis' RMS |e1| is
                                 at most this
    chunk: runs per engine task (default: about 8 tasks per worker)
    pin_d: true                  with controller.d auto, every run uses the D of the base scenario's
                                 nominal model (the controller knows the sign matrix, not the true model)
    ...                          the kind's own keys (draws, runs, grid, variants, search, parameters,
                                 samples, ...): the kind's module (monte_carlo.py, sweep.py, ...) says which

`model.*: <distribution>` draws every model constant that enters an equation (all but the rotor speed
and the printed-but-unused A_lat, B_lon) unless the key is also given on its own line.
"""

from pathlib import Path

from heli_offline.scenario import apply_overrides, resolve_scenario_path, scenario_from_mapping
from heli_runtime.config_schema import ConfigError, Section, load_yaml_mapping

from heli_studies.kinds import STUDY_KINDS, kind_named
from heli_studies.plans import SCENARIO_ERRORS, Study, check_path, resolve_relative

STUDIES_DIR = Path(__file__).resolve().parent / 'studies'


def resolve_study_path(name_or_path):
    candidate = Path(name_or_path)
    if candidate.exists() or candidate.suffix in ('.yaml', '.yml'):
        return candidate
    named = STUDIES_DIR / f'{name_or_path}.yaml'
    if not named.exists():
        known = ', '.join(sorted(p.stem for p in STUDIES_DIR.glob('*.yaml')))
        raise ConfigError(f'study {name_or_path!r}: no such study file (shipped studies: {known})')
    return named


def load_study(spec, runs=None, extra_set=None):
    """A checked Study from a study file (name of a shipped study, or path) or a mapping.
    `runs` replaces the file's run count (a smaller study); `extra_set` adds fixed overrides."""
    if isinstance(spec, dict):
        data, path, study_dir, default_name = spec, '<mapping>', None, 'study'
    else:
        file = resolve_study_path(spec)
        data, path, study_dir, default_name = load_yaml_mapping(file), str(file), file.parent, file.stem
    data = dict(data)
    if runs is not None:
        # The kind's count key; an unknown kind is refused below, with its own error.
        kind = data.get('kind')
        data[STUDY_KINDS[kind].count_key if isinstance(kind, str) and kind in STUDY_KINDS else 'runs'] = runs
    try:
        return _read(data, path, study_dir, default_name, extra_set or {})
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


def _read(data, path, study_dir, default_name, extra_set):
    top = Section(data, '')
    kind = kind_named(top.choice('kind', tuple(STUDY_KINDS)))
    name = top.string('name', default_name)
    description = top.string('description', '')
    scenario_name = resolve_relative(top.string('scenario', 'paper'), study_dir)
    seed = top.integer('seed', 0, minimum=0)
    fixed_raw = top.raw('set', {}) or {}
    if not isinstance(fixed_raw, dict):
        raise ConfigError(f"key 'set': expected a mapping of key paths to values, got {fixed_raw!r}")
    fixed = {**fixed_raw, **extra_set}
    for key in fixed:
        check_path(key, 'set')
    scenario_file = resolve_scenario_path(scenario_name)
    base_source = load_yaml_mapping(scenario_file)
    try:
        base = scenario_from_mapping(apply_overrides(base_source, fixed), default_name=scenario_file.stem)
    except SCENARIO_ERRORS as exc:
        raise ConfigError(f"scenario {scenario_name!r} with 'set' {fixed!r}: {exc}") from None
    pin = top.raw('pin_d', True)
    if not isinstance(pin, bool):
        raise ConfigError(f"key 'pin_d': expected true or false, got {pin!r}")
    d_raw = apply_overrides(base_source, fixed).get('controller', {}) or {}
    if pin and d_raw.get('d', 'auto') == 'auto' and base.variant != 'd_identity':
        fixed = {**fixed, 'controller.d': [float(v) for v in base.gains.d]}
    base_data = apply_overrides(base_source, fixed)
    base_data.setdefault('name', scenario_file.stem)

    study = Study(kind=kind.name, name=name, path=path, scenario=scenario_name, seed=seed, fixed=fixed,
                  base_data=base_data, description=description)
    success = top.section('success', {})
    study.success_rms_deg = success.number('max_rms_e1_deg', 1.0, minimum=0.0, strict_minimum=True)
    success.finish()
    chunk = top.raw('chunk', None)
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ConfigError(f"key 'chunk': expected an integer >= 1 (runs per task), got {chunk!r}")
    study.chunk = chunk

    kind.read(top, study, study_dir)
    top.finish()
    for key in study.draws:
        if key in study.grid:
            raise ConfigError(f"key 'draws.{key}': also a grid key; a key is either drawn or swept")
    return study


def plan_runs(study):
    """The list of RunPlan of a study whose kind plans its runs before running them, in table order."""
    plans = kind_named(study.kind).plan(study)
    if plans is None:
        raise ValueError(f'plan_runs: a {study.kind} study plans its runs itself')
    return plans
