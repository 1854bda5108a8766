"""Gain tuning: differential evolution over a law's gains against a Monte Carlo cost. No ROS import.

    kind: tune
    runs: 8                          the Monte Carlo batch of one cost evaluation (spawn keys (0, i))
    validation_runs: 32              held-out draws (spawn keys (1, i)) on which nominal and tuned gains are compared
    draws: {...}                     what varies between the batch's runs (model, noise, disturbance seeds)
    search:                          the gains searched and their bounds: controller.<gain>[i], a gain of the
      controller.k[2]: [1.0, 12.0]   base scenario's law (controller.law; RISE: k, beta, alpha)
    cost: {weights: [1, 1, 1], effort: 0.0, divergence_penalty: 100.0}
    optimizer: {maxiter: 10, popsize: 6, tol: 0.01, mutation: [0.5, 1.0], recombination: 0.7}

Cost of one run: sum_i w_i RMS|e1|_i [deg] + effort * (RMS of the servo channels) ; a diverged run
costs divergence_penalty * (2 - t_div / duration) (an earlier divergence is worse). The cost of a gain
set is the mean over the batch. Each bound is checked against the gain's declared rule before the search
(RISE: K > 0, beta >= 0, alpha >= 1/2, condition (44) of the paper), so the optimiser never proposes a
gain the controller refuses. scipy's differential_evolution evaluates a generation through the engine
(`workers`: one task per candidate), with `updating='deferred'`, no gradient polish, and the study seed.

The table holds the held-out validation runs (variants nominal and tuned on each draw); the summary's
`tune` entry the search, the gains, the costs and the history. Figures beside the common ones: box
plots of RMS |e1| per axis for nominal and tuned gains, and the best cost per generation.
"""

import json
import math
import re

import numpy as np
import yaml

from heli_control.laws.registry import DEFAULT_LAW
from heli_offline.key_paths import nominal_value
from heli_offline.metrics import AXES
from heli_offline.scenario import apply_overrides, scenario_from_mapping
from heli_runtime.config_schema import ConfigError, check_number, check_vector

from heli_studies import runner
from heli_studies.batch import execute
from heli_studies.engine import Progress
from heli_studies.figures import fig_boxes, plt, save_figure
from heli_studies.html_parts import escape
from heli_studies.plans import RunPlan, check_value, drawn_plans
from heli_studies.study_kind import StudyKind, read_drawn_runs
from heli_studies.summary import group_summary

SEARCH_KEY = re.compile(r'controller\.(\w+)\[([0-2])\]$')


class TuneKind(StudyKind):
    name = 'tune'

    def read(self, top, study, study_dir):
        read_drawn_runs(top, study)
        study.options = read_tune_options(top, study.base_data)

    def plan(self, study):
        return None    # the optimiser chooses the runs as it goes: run_tune plans them

    def run(self, study, plans, engine, out_dir, progress, store=None):
        # No store: the optimiser's runs depend on its state, which is not kept (a tune study is not resumable).
        return run_tune(study, engine, out_dir, progress=progress)

    def console_lines(self, summary):
        t = summary['tune']
        train = t['training_cost']
        gains = t['tuned_gains']
        return ['  tuned gains: ' + ', '.join(f'{name} {_vector(gains[name])}' for name in gains if name != 'd'),
                f"  cost: training {train['tuned']:.4g} (nominal {train['nominal']:.4g}), "
                f"held-out {t['validation_cost']['tuned']:.4g} (nominal {t['validation_cost']['nominal']:.4g})"]

    def report_groups(self, study, table, summary):
        return {name: group_summary(table[table['variant'] == name], study.success_rms_deg)
                for name in ('nominal', 'tuned')}

    def report_results(self, study, summary):
        t = summary['tune']
        return ['<h2>Tuned gains</h2><pre>' + escape(json.dumps(t['tuned_gains'], indent=1)) + '</pre>'
                f'<p>Training cost {t["training_cost"]["tuned"]:.5g} '
                f'(nominal {t["training_cost"]["nominal"]:.5g}); held-out validation cost '
                f'{t["validation_cost"]["tuned"]:.5g} (nominal {t["validation_cost"]["nominal"]:.5g}). '
                'Files: tuned_gains.yaml, rise_controller.params.yaml.</p>']

    def figures(self, study, table, summary, out_dir):
        boxes = fig_boxes(table, out_dir, list(study.variants)) if len(table) else []
        return boxes + fig_tune_history(summary, out_dir)


KIND = TuneKind()


def read_tune_options(top, base_data):
    raw = top.raw('search')
    law = scenario_from_mapping(base_data).law
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"key 'search': expected a mapping of gains (controller.k[0], ...) to [low, high], "
                          f'got {raw!r}')
    search = {}
    for key, bounds in raw.items():
        match = SEARCH_KEY.match(key) if isinstance(key, str) else None
        if match is None or match.group(1) not in law.gain_names:
            raise ConfigError(f"key 'search.{key}': only gains of law {law.name} are tuned: "
                              + ', '.join(f'controller.{name}[i]' for name in law.gain_names) + ' (i = 0, 1, 2)')
        low, high = check_vector(bounds, f'search.{key}', length=2)
        if not low < high:
            raise ConfigError(f"key 'search.{key}': low must be < high, got {bounds!r}")
        for value, what in ((low, 'the lower bound'), (high, 'the upper bound')):
            check_value(base_data, key, value, f'search.{key}', what)
        search[key] = (low, high)
    cost = top.section('cost', {})
    weights = cost.vector('weights', [1.0, 1.0, 1.0], minimum=0.0)
    effort = cost.number('effort', 0.0, minimum=0.0)
    penalty = cost.number('divergence_penalty', 100.0, minimum=0.0)
    cost.finish()
    opt = top.section('optimizer', {})
    options = {'maxiter': opt.integer('maxiter', 10, minimum=1), 'popsize': opt.integer('popsize', 6, minimum=1),
               'tol': opt.number('tol', 0.01, minimum=0.0),
               'mutation': tuple(opt.vector('mutation', [0.5, 1.0], length=2, minimum=0.0, maximum=2.0)),
               'recombination': opt.number('recombination', 0.7, minimum=0.0, maximum=1.0)}
    opt.finish()
    validation = top.raw('validation_runs', 32)
    if isinstance(validation, bool) or not isinstance(validation, int) or validation < 1:
        raise ConfigError(f"key 'validation_runs': must be an integer >= 1, got {validation!r}")
    check_number(penalty, 'cost.divergence_penalty')
    return {'search': search, 'weights': weights, 'effort': effort, 'penalty': penalty,
            'optimizer': options, 'validation_runs': validation}


def run_cost(row, options, duration):
    """The cost of one table row (see the module doc)."""
    if row['diverged']:
        t = row['divergence_time_s']
        return options['penalty'] * (2.0 - (t / duration if math.isfinite(t) else 0.0))
    rms = sum(w * row[f'rms_e1_deg_{a}'] for w, a in zip(options['weights'], AXES))
    return rms + options['effort'] * row['effort']


class BatchCost:
    """Mean cost of a gain vector over the Monte Carlo batch (picklable: one engine task per candidate)."""

    def __init__(self, base_data, plans, keys, options, duration, success_rms_deg):
        self.base_data, self.plans, self.keys = base_data, plans, keys
        self.options, self.duration, self.success = options, duration, success_rms_deg

    def __call__(self, x):
        gains = dict(zip(self.keys, (float(v) for v in x)))
        total = 0.0
        for plan in self.plans:
            tuned = RunPlan(index=plan.index, seed=plan.seed, values=plan.values,
                            overrides={**plan.overrides, **gains})
            total += run_cost(runner.run_one(self.base_data, tuned, self.success), self.options, self.duration)
        return total / len(self.plans)


def gain_vectors(base_data, gains):
    """Every gain of the base scenario's law as a full vector ({name: list}, `d` last): the base scenario's
    with the tuned entries replaced."""
    scenario = scenario_from_mapping(apply_overrides(base_data, gains))
    described = scenario.gains.describe()
    return {name: described[name] for name in scenario.law.parameter_names}


def write_gains_files(out_dir, vectors, note, law=DEFAULT_LAW):
    """tuned_gains.yaml (for --gains and compare variants) and rise_controller.params.yaml (ROS) of `law`'s
    gains `vectors` (gain_vectors)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    header = ''.join(f'# {line}\n' for line in note.splitlines())
    own = {k: v for k, v in vectors.items() if k != 'd'}
    fragment = {'controller': own if law == DEFAULT_LAW else {'law': law, **own}}
    (out_dir / 'tuned_gains.yaml').write_text(
        header + '# Load with: ./heli offline --gains tuned_gains.yaml  (or ./heli run --gains ...)\n'
        + yaml.safe_dump(fragment, sort_keys=False, default_flow_style=None), encoding='utf-8')
    # Keyed /**/rise_controller: the controller of any vehicle's namespace takes it (docs/vehicles.md).
    ros = {'/**/rise_controller': {'ros__parameters': {'law': law, **vectors}}}
    (out_dir / 'rise_controller.params.yaml').write_text(
        header + '# ROS 2 parameter file: heli_control rise_controller --ros-args --params-file <this file>\n'
        + yaml.safe_dump(ros, sort_keys=False, default_flow_style=None), encoding='utf-8')


def run_tune(study, engine, out_dir, progress=None):
    """Optimise, validate on held-out draws; returns (validation rows, summary additions)."""
    from scipy.optimize import differential_evolution

    opts = study.options
    keys = list(opts['search'])
    bounds = [opts['search'][k] for k in keys]
    duration = scenario_from_mapping(study.base_data).duration
    train = drawn_plans(study, study.runs, 0)
    cost = BatchCost(study.base_data, train, keys, opts, duration, study.success_rms_deg)
    nominal = [float(nominal_value(study.base_data, k)) for k in keys]
    x0 = nominal if all(lo <= v <= hi for v, (lo, hi) in zip(nominal, bounds)) else None
    o = opts['optimizer']
    population = o['popsize'] * len(keys)
    bar = Progress((o['maxiter'] + 1) * population * study.runs, f'{study.name} (tune)', enabled=progress)
    history = []

    def workers(func, candidates):
        candidates = list(candidates)
        return engine.map(func, candidates, sizes=[study.runs] * len(candidates), on_done=bar)

    def record(intermediate_result):
        history.append({'generation': len(history) + 1, 'best_cost': float(intermediate_result.fun),
                        'best': dict(zip(keys, map(float, intermediate_result.x)))})

    try:
        result = differential_evolution(cost, bounds, maxiter=o['maxiter'], popsize=o['popsize'], tol=o['tol'],
                                        mutation=o['mutation'], recombination=o['recombination'],
                                        seed=study.seed, polish=False, updating='deferred', workers=workers,
                                        x0=x0, callback=record)
    finally:
        bar.close()
    tuned = dict(zip(keys, map(float, result.x)))
    nominal_cost = cost(nominal)
    vectors = gain_vectors(study.base_data, tuned)
    nominal_vectors = gain_vectors(study.base_data, {})

    # Held-out validation: nominal and tuned gains on the same new draws.
    held = drawn_plans(study, opts['validation_runs'], 1)
    plans = []
    for plan in held:
        for name, gains in (('nominal', {}), ('tuned', tuned)):
            plans.append(RunPlan(index=len(plans), seed=plan.seed, values=dict(plan.values),
                                 overrides={**plan.overrides, **gains}, variant=name, group=plan.index))
    vbar = Progress(len(plans), f'{study.name} (validation)', enabled=progress)
    try:
        rows = execute(study, plans, engine, progress=vbar)
    finally:
        vbar.close()
    costs = {name: float(np.mean([run_cost(r, opts, duration) for r in rows if r['variant'] == name]))
             for name in ('nominal', 'tuned')}
    note = (f'Gains tuned by study {study.name!r} (seed {study.seed}): training cost {result.fun:.6g} '
            f'(nominal {nominal_cost:.6g}) over {study.runs} runs;\nheld-out validation cost {costs["tuned"]:.6g} '
            f'(nominal {costs["nominal"]:.6g}) over {opts["validation_runs"]} runs.')
    write_gains_files(out_dir, vectors, note, scenario_from_mapping(study.base_data).law.name)
    extra = {'tune': {
        'search': {k: list(b) for k, b in opts['search'].items()}, 'cost': {
            'weights': list(opts['weights']), 'effort': opts['effort'], 'divergence_penalty': opts['penalty']},
        'optimizer': {**o, 'mutation': list(o['mutation']), 'evaluations': int(result.nfev),
                      'generations': int(result.nit), 'message': str(result.message)},
        'tuned': tuned, 'nominal': dict(zip(keys, nominal)),
        'tuned_gains': vectors, 'nominal_gains': nominal_vectors,
        'training_cost': {'tuned': float(result.fun), 'nominal': float(nominal_cost)},
        'validation_cost': costs, 'history': history,
        'files': ['tuned_gains.yaml', 'rise_controller.params.yaml']}}
    study.variants = {'nominal': {}, 'tuned': tuned}
    return rows, extra


def fig_tune_history(summary, out_dir):
    history = summary['tune']['history']
    if not history:
        return []
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot([h['generation'] for h in history], [h['best_cost'] for h in history], 'o-')
    ax.axhline(summary['tune']['training_cost']['nominal'], color='k', ls='--', label='nominal gains')
    ax.set_xlabel('generation')
    ax.set_ylabel('best mean cost (training batch)')
    ax.set_title('differential evolution')
    ax.grid(True, alpha=0.3)
    ax.legend()
    return [save_figure(fig, out_dir, 'tune_history.png')]


def _vector(values):
    return '[' + ', '.join(f'{v:.4g}' for v in values) + ']'
