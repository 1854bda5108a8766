"""Study files: read strictly, checked in full before any run, and planned into runs. No ROS import.

A study names a base scenario, fixed overrides, the keys it varies and how, and a seed. Every run of a
study has its own seed, derived from the study seed and the run's index with numpy's SeedSequence
(spawn key (index,)), and draws its values from a generator of that seed: the runs, their values and
so their results do not depend on which process computes them or in which order.

    kind: monte_carlo | sweep | compare | tune | sensitivity
    name: <text>                 (default: the file's stem)
    scenario: paper              a scenario name or a YAML path (relative paths: from the study file)
    seed: 1                      the study seed (an integer >= 0)
    set: {duration: 20, ...}     fixed key paths for every run
    draws: {key: distribution}   monte_carlo, compare, sweep, tune: keys drawn per run
    runs: N                      monte_carlo and compare: draws; sweep: replicates per grid point; tune: the
                                 Monte Carlo batch of one cost evaluation
    grid: {key: values}          sweep: one to three keys
    variants: {name: {...}}      compare: key paths per variant, or {gains: <gains file>}
    search, cost, optimizer, validation_runs      tune (see tune.py)
    parameters, samples          sensitivity (see sensitivity.py)
    success: {max_rms_e1_deg: 1.0}   a run succeeds when it does not diverge and every axis' RMS |e1| is
                                 at most this
    chunk: runs per engine task (default: about 8 tasks per worker)
    pin_d: true                  with controller.d auto, every run uses the D of the base scenario's
                                 nominal model (the controller knows the sign matrix, not the true model)

`model.*: <distribution>` draws every model constant that enters an equation (all but the rotor speed
and the printed-but-unused A_lat, B_lon) unless the key is also given on its own line.
"""

import itertools
from pathlib import Path

import numpy as np

from heli_offline.key_paths import load_gains_file
from heli_offline.scenario import apply_overrides, resolve_scenario_path, scenario_from_mapping
from heli_runtime.config_schema import ConfigError, Section, load_yaml_mapping

from heli_studies import sensitivity, tune
from heli_studies.distributions import grid_values
from heli_studies.plans import (  # noqa: F401  (RunPlan, check_value, draw_values, read_draws: this module's API too)
    SCENARIO_ERRORS,
    RunPlan,
    Study,
    _check_path,
    check_value,
    draw_values,
    read_draws,
    run_seed_sequence,
)

# The options each kind reads beside the common keys.
OPTION_READERS = {'tune': tune.read_tune_options, 'sensitivity': sensitivity.read_sensitivity_options}

KINDS = ('monte_carlo', 'sweep', 'compare', 'tune', 'sensitivity')
STUDIES_DIR = Path(__file__).resolve().parent / 'studies'


def resolve_relative(path_text, study_dir):
    """A path as given, or relative to the study file's folder when it exists there."""
    candidate = Path(path_text)
    if not candidate.is_absolute() and study_dir is not None and (Path(study_dir) / candidate).exists():
        return str(Path(study_dir) / candidate)
    return path_text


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
        data['runs' if data.get('kind') != 'sensitivity' else 'samples'] = runs
    try:
        return _read(data, path, study_dir, default_name, extra_set or {})
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


def _read(data, path, study_dir, default_name, extra_set):
    top = Section(data, '')
    kind = top.choice('kind', KINDS)
    name = top.string('name', default_name)
    description = top.string('description', '')
    scenario_name = resolve_relative(top.string('scenario', 'paper'), study_dir)
    seed = top.integer('seed', 0, minimum=0)
    fixed_raw = top.raw('set', {}) or {}
    if not isinstance(fixed_raw, dict):
        raise ConfigError(f"key 'set': expected a mapping of key paths to values, got {fixed_raw!r}")
    fixed = {**fixed_raw, **extra_set}
    for key in fixed:
        _check_path(key, 'set')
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

    study = Study(kind=kind, name=name, path=path, scenario=scenario_name, seed=seed, fixed=fixed,
                  base_data=base_data, description=description)
    success = top.section('success', {})
    study.success_rms_deg = success.number('max_rms_e1_deg', 1.0, minimum=0.0, strict_minimum=True)
    success.finish()
    chunk = top.raw('chunk', None)
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ConfigError(f"key 'chunk': expected an integer >= 1 (runs per task), got {chunk!r}")
    study.chunk = chunk

    if kind in ('monte_carlo', 'compare', 'sweep', 'tune'):
        study.draws = read_draws(top.raw('draws', {}) or {}, 'draws', base_data)
        study.runs = _count(top, 'runs', 1 if kind == 'sweep' else ...)
    if kind == 'sweep':
        study.grid = _read_grid(top.raw('grid'), base_data)
    if kind == 'compare':
        study.variants = _read_variants(top.raw('variants'), base_data, study_dir)
    if kind in OPTION_READERS:
        study.options = OPTION_READERS[kind](top, base_data)
    top.finish()
    for key in study.draws:
        if key in study.grid:
            raise ConfigError(f"key 'draws.{key}': also a grid key; a key is either drawn or swept")
    return study


def _count(top, key, default):
    value = top.raw(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"key '{key}': expected an integer >= 1, got {value!r}")
    if value < 1:
        raise ConfigError(f"key '{key}': must be >= 1, got {value!r}")
    return value


def _read_grid(raw, base_data):
    if not isinstance(raw, dict) or not 1 <= len(raw) <= 3:
        raise ConfigError(f"key 'grid': expected a mapping of one to three key paths to their values, got {raw!r}")
    grid = {}
    for key, spec in raw.items():
        _check_path(key, 'grid')
        values = grid_values(spec, f"key 'grid.{key}'")
        for value in values:
            check_value(base_data, key, value, f'grid.{key}', 'the grid value')
        grid[key] = values
    return grid


def _read_variants(raw, base_data, study_dir):
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"key 'variants': expected a mapping of variant names to key paths, got {raw!r}")
    variants = {}
    for name, spec in raw.items():
        spec = {} if spec is None else spec
        if not isinstance(spec, dict):
            raise ConfigError(f"key 'variants.{name}': expected a mapping of key paths (or gains: FILE), got {spec!r}")
        overrides = {}
        for key, value in spec.items():
            if key == 'gains':
                overrides.update(load_gains_file(resolve_relative(value, study_dir)))
            else:
                _check_path(key, f'variants.{name}')
                overrides[key] = value
        try:
            scenario_from_mapping(apply_overrides(base_data, overrides))
        except SCENARIO_ERRORS as exc:
            raise ConfigError(f"key 'variants.{name}': {overrides!r} is refused by the scenario: {exc}") from None
        variants[str(name)] = overrides
    return variants


def plan_runs(study):
    """The list of RunPlan of a monte_carlo, sweep, compare or sensitivity study, in table order."""
    plans = []
    if study.kind == 'monte_carlo':
        for i in range(study.runs):
            seed, values = draw_values(study.draws, study.seed, i)
            plans.append(RunPlan(index=i, seed=seed, values=values, overrides=dict(values)))
    elif study.kind == 'compare':
        for d in range(study.runs):
            seed, values = draw_values(study.draws, study.seed, d)
            for name, variant in study.variants.items():
                plans.append(RunPlan(index=len(plans), seed=seed, values=dict(values),
                                     overrides={**values, **variant}, variant=name, group=d))
    elif study.kind == 'sweep':
        # Common random numbers: replicate r draws the same values at every grid point.
        keys = list(study.grid)
        for g, point in enumerate(itertools.product(*study.grid.values())):
            for r in range(study.runs):
                seed, values = draw_values(study.draws, study.seed, r)
                grid_point = dict(zip(keys, point))
                plans.append(RunPlan(index=len(plans), seed=seed, values={**grid_point, **values},
                                     overrides={**grid_point, **values}, group=g))
    elif study.kind == 'sensitivity':
        keys = list(study.options['parameters'])
        for i, row in enumerate(sensitivity.sample_matrix(study)):
            seed = int(run_seed_sequence(study.seed, i).generate_state(1, dtype=np.uint32)[0])
            values = {k: float(v) for k, v in zip(keys, row)}
            plans.append(RunPlan(index=i, seed=seed, values=values, overrides=dict(values)))
    else:
        raise ValueError(f'plan_runs: a {study.kind} study plans its runs itself')
    return plans

