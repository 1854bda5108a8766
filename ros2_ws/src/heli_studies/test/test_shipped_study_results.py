"""The results docs/studies.md states in "Shipped studies and their results", checked on the shipped study
files themselves (heli_studies/studies/*.yaml, read by spec.load_study), on the serial engine with the
compiled core.

Every run's seed and values come from the study seed and the run's spawn key only (plans.py: draw d of
a monte_carlo or compare study from spawn key (d,), tuning batch (0, i), held-out draws (1, i)), so the
first N runs of a study (`--runs N`, run_study's `runs`) are exactly the first N runs of the full study,
and a figure of the full study is reproduced exactly when all its runs are flown. Where a study is
affordable here in full (both sweeps; the compare study's d_identity and rise_tuned variants; the
tuning study's cost of the shipped gains) the documented figures are pinned to the digits the docs
give; elsewhere (robustness: 100 of 1000 runs; compare rise_sdu and pid: 50 of 200 draws) the
qualitative claim is checked on the subset, with margin.

Not checked here: the Sobol indices of the sensitivity study (the claims hold only at the file's
N = 64: 1600 runs of 100 s, about 45 s serial alone; a smaller N is a different Saltelli sample, not a
subset); the tuning search itself (14 976 runs: only the cost of its result, the shipped gains, is
re-evaluated); wall times and the load of the machine.
"""

import re

import numpy as np
import pandas as pd
import pytest

from heli_offline.key_paths import load_gains_file, nominal_value
from heli_offline.metrics import AXES
from heli_offline.scenario import scenario_from_mapping

from heli_studies.batch import execute
from heli_studies.engine import make_engine
from heli_studies.kinds import kind_named
from heli_studies.plans import RunPlan, drawn_plans
from heli_studies.spec import STUDIES_DIR, load_study
from heli_studies.study import run_study
from heli_studies.summary import group_summary
from heli_studies.tune import SEARCH_KEY, BatchCost, gain_vectors, run_cost

GAINS_FILE = STUDIES_DIR / 'gains' / 'tuned_gains.yaml'
RMS = [f'rms_e1_deg_{a}' for a in AXES]


def rounds_to(value, documented):
    """`value` printed with the decimals of `documented` (a string as the docs print it) gives it."""
    decimals = len(documented.split('.')[1]) if '.' in documented else 0
    return abs(float(value) - float(documented)) <= 0.5 * 10.0 ** -decimals * (1 + 1e-9)


_ENGINE = []   # one Dask cluster of two workers for the module's runs (the suite's time), closed at its end


@pytest.fixture(scope='module', autouse=True)
def _study_engine():
    yield
    while _ENGINE:
        _ENGINE.pop().close()


def fly(study, plans):
    """The table rows of `plans` of `study`, as the study runs them (batch.execute), on two Dask workers
    (the rows do not depend on the engine: test_engines.py)."""
    if not _ENGINE:
        _ENGINE.append(make_engine('dask', workers=2))
    return pd.DataFrame(execute(study, plans, _ENGINE[0]))


def p50(table, axis):
    return group_summary(table, 1.0)['axes'][axis]['rms_e1_deg']['p50']


def shipped(name, tmp_path_factory, **kwargs):
    return run_study(name, engine='serial', out=tmp_path_factory.mktemp(name), report=False, progress=False,
                     **kwargs)


@pytest.fixture(scope='module')
def compare_200():
    """The compare study's d_identity and rise_tuned variants on all 200 draws (the rows of the full study)."""
    study = load_study('compare')
    plans = [p for p in kind_named('compare').plan(study) if p.variant in ('d_identity', 'rise_tuned')]
    return study, fly(study, plans)


@pytest.fixture(scope='module')
def compare_first_50():
    """The compare study's rise_sdu and pid variants on its first 50 draws (`--runs 50`)."""
    study = load_study('compare', runs=50)
    plans = [p for p in kind_named('compare').plan(study) if p.variant in ('rise_sdu', 'pid')]
    return study, fly(study, plans)


@pytest.fixture(scope='module')
def gain_sweep(tmp_path_factory):
    return shipped('gain_sweep', tmp_path_factory).table


@pytest.fixture(scope='module')
def rate_sweep(tmp_path_factory):
    return shipped('rate_sweep', tmp_path_factory).table


def test_shipped_files_are_the_documented_studies():
    """docs/studies.md, the settings the results are stated for (no run): "All runs: the paper scenario
    (100 s of the sine reference, ... 1 kHz), published gains unless stated, the nominal model's
    D = diag(1, -1, -1), success = ... RMS |e1| <= 1 deg"; robustness: "Every model constant +-20 %
    uniform (21 constants), rotor speed 20-60 rad/s, SNR 40-60 dB, ... 500 Hz control", 1000 runs;
    compare: "200 draws from the robustness study's distributions (study seed 2027), four variants";
    gain sweep "11 x 8 grid", rate sweep "6 x 8 grid"; tuning: the search bounds, "32 runs of 20 s per
    cost, 13 generations of 36", "468 evaluations (14 976 runs of 20 s)", 100 held-out draws; sensitivity
    "N = 64, 23 parameters: 1600 runs of 100 s"."""
    studies = {name: load_study(name) for name in
               ('robustness', 'compare', 'gain_sweep', 'rate_sweep', 'tune', 'sensitivity')}
    for name, study in studies.items():
        scenario = scenario_from_mapping(study.base_data)
        assert study.scenario == 'paper' and scenario.physics_rate == 1000.0, name
        assert scenario.duration == (20.0 if name == 'tune' else 100.0), name
        assert type(scenario.reference).__name__ == 'SineReference', name
        assert study.fixed['controller.d'] == [1.0, -1.0, -1.0] and study.success_rms_deg == 1.0, name
        assert list(scenario.gains.k) == [2.8, 1.3, 4.75] and list(scenario.gains.beta) == [3.6, 1.5, 4.2], name
    rob = studies['robustness']
    assert rob.runs == 1000 and scenario_from_mapping(rob.base_data).control_rate == 500.0
    model = [k for k in rob.draws if k.startswith('model.') and k != 'model.rotor_speed']
    assert len(model) == 21 and all(rob.draws[k].describe().startswith('+-20 % of ') for k in model)
    assert rob.draws['model.rotor_speed'].describe() == 'uniform [20, 60]'
    assert rob.draws['noise.snr_db'].describe() == 'uniform [40, 60]'
    cmp = studies['compare']
    assert cmp.runs == 200 and cmp.seed == 2027 and list(cmp.variants) == ['rise_sdu', 'd_identity', 'pid',
                                                                          'rise_tuned', 'super_twisting']
    assert {k: d.describe() for k, d in cmp.draws.items()} == {k: d.describe() for k, d in rob.draws.items()}
    assert [len(v) for v in studies['gain_sweep'].grid.values()] == [11, 8]
    assert [len(v) for v in studies['rate_sweep'].grid.values()] == [6, 8]
    tune = studies['tune']
    opts = tune.options
    assert opts['search'] == {
        'controller.k[0]': (0.5, 10.0), 'controller.k[1]': (0.5, 10.0), 'controller.k[2]': (0.5, 6.0),
        'controller.beta[0]': (0.0, 10.0), 'controller.beta[1]': (0.0, 10.0), 'controller.beta[2]': (0.0, 15.0),
        'controller.alpha[0]': (0.5, 3.0), 'controller.alpha[1]': (0.5, 3.0), 'controller.alpha[2]': (0.5, 3.0)}
    assert list(opts['weights']) == [1.0, 1.0, 1.0] and opts['effort'] == 0.01 and opts['penalty'] == 100.0
    generation = opts['optimizer']['popsize'] * len(opts['search'])
    generations = opts['optimizer']['maxiter'] + 1
    assert (tune.runs, generation, generations, opts['validation_runs']) == (32, 36, 13, 100)
    assert generation * generations == 468 and generation * generations * tune.runs == 14976
    sens = studies['sensitivity']
    # Saltelli's scheme without second order: N (P + 2) runs (sensitivity.py; its plan takes 2 s to draw).
    assert len(sens.options['parameters']) == 23 and sens.options['samples'] == 64
    assert sens.options['samples'] * (len(sens.options['parameters']) + 2) == 1600


def test_robustness_first_100_runs_all_succeed(tmp_path_factory):
    """docs/studies.md, Robustness: "1000 of 1000 succeed, 0 diverge" (and "Where the law fails": within
    the paper's uncertainty "1000 of 1000 runs succeeded, 0 diverged"), on the first 100 runs of the
    shipped study (`--runs 100`: the same runs as the first 100 of 1000). The RMS table (p50, p95, max
    p95, over the 1000 runs) is checked for consistency only: the 100-run p50 within 10 % and p95 within
    25 % of the documented figure. "pitch and yaw RMS |e1| fall with the rotor speed ... roll and pitch
    fall with the SNR": rank correlation < -0.4 for pitch and yaw with the rotor speed, < -0.2 for roll
    and pitch with the SNR (the documented correlations of roll with the rotor speed, +0.19, of yaw with
    the SNR, +0.04, and of yaw with K_ped, -0.34, are of the 1000 runs)."""
    full = kind_named('monte_carlo').plan(load_study('robustness'))
    result = shipped('robustness', tmp_path_factory, runs=100)
    t = result.table
    assert [(p.seed, p.values) for p in kind_named('monte_carlo').plan(result.study)] == [
        (p.seed, p.values) for p in full[:100]]
    overall = result.summary['overall']
    assert (overall['runs'], overall['successes'], overall['diverged']) == (100, 100, 0)
    documented = {'roll': (0.0037, 0.0073, 0.0194), 'pitch': (0.0058, 0.0159, 0.0502),
                  'yaw': (0.0374, 0.0751, 0.2133)}
    for axis, (rms_p50, rms_p95, max_p95) in documented.items():
        figures = overall['axes'][axis]
        assert figures['rms_e1_deg']['p50'] == pytest.approx(rms_p50, rel=0.10), axis
        assert figures['rms_e1_deg']['p95'] == pytest.approx(rms_p95, rel=0.25), axis
        assert figures['max_abs_e1_deg']['p95'] == pytest.approx(max_p95, rel=0.25), axis
    rank = t[['model.rotor_speed', 'noise.snr_db'] + RMS].rank()
    for axis in ('pitch', 'yaw'):
        assert rank['model.rotor_speed'].corr(rank[f'rms_e1_deg_{axis}']) < -0.4, axis
    for axis in ('roll', 'pitch'):
        assert rank['noise.snr_db'].corr(rank[f'rms_e1_deg_{axis}']) < -0.2, axis


def test_compare_d_identity_diverges_on_every_draw(compare_200):
    """docs/studies.md, Controller comparison, row d_identity: "0/200, 200 (t_div p50 0.076 s)", and
    "D = I ... diverges on every draw (median divergence time 0.076 s)", as "Where the law fails" says;
    all 200 draws."""
    study, t = compare_200
    summary = group_summary(t[t['variant'] == 'd_identity'], study.success_rms_deg)
    assert (summary['runs'], summary['successes'], summary['diverged']) == (200, 0, 200)
    assert summary['divergence_time_s']['p50'] == pytest.approx(0.076, rel=1e-12)


def test_compare_tuned_gains_diverge_on_three_fast_rotor_draws(compare_200):
    """docs/studies.md, Controller comparison, row rise_tuned: "197/200, 3 (t_div 9.4-14.4 s), RMS p50
    0.0018 / 0.0037 / 0.0162", "diverge on 3 of the 200 draws, all with the rotor at the top of the
    envelope (57.2, 58.7 and 59.3 rad/s)" (and "Where the law fails": 3 of 200 draws at 57-59 rad/s);
    all 200 draws, figures pinned to the digits the docs print."""
    study, t = compare_200
    tuned = t[t['variant'] == 'rise_tuned']
    summary = group_summary(tuned, study.success_rms_deg)
    assert (summary['runs'], summary['successes'], summary['diverged']) == (200, 197, 3)
    diverged = tuned[tuned['diverged']]
    assert [f'{v:.1f}' for v in sorted(diverged['model.rotor_speed'])] == ['57.2', '58.7', '59.3']
    assert rounds_to(diverged['divergence_time_s'].min(), '9.4')
    assert rounds_to(diverged['divergence_time_s'].max(), '14.4')
    for axis, documented in zip(AXES, ('0.0018', '0.0037', '0.0162')):
        assert rounds_to(summary['axes'][axis]['rms_e1_deg']['p50'], documented), axis


def test_compare_rise_and_pid_on_the_first_50_draws(compare_first_50, compare_200):
    """docs/studies.md, Controller comparison, rows rise_sdu ("200/200, 0 diverged") and pid ("0/200,
    0 diverged"), "PID (beta = 0) stays bounded but tracks 9-80 times worse (yaw RMS about 3 deg)", and
    the tuned gains improving the median on every axis; the first 50 draws (`--runs 50`). The
    documented 200-draw p50s are checked for consistency only (50-draw p50 within 25 %); the p50 ratio
    PID / RISE in [5, 120] on every axis, PID's yaw p50 in [2, 4] deg; rise_tuned's p50 below 0.75 times
    rise_sdu's on every axis (the documented 0.49x, 0.64x, 0.45x are of the 200 draws)."""
    study, t = compare_first_50
    rise, pid = t[t['variant'] == 'rise_sdu'], t[t['variant'] == 'pid']
    s_rise, s_pid = group_summary(rise, study.success_rms_deg), group_summary(pid, study.success_rms_deg)
    assert (s_rise['runs'], s_rise['successes'], s_rise['diverged']) == (50, 50, 0)
    assert (s_pid['runs'], s_pid['successes'], s_pid['diverged']) == (50, 0, 0)
    documented = {'rise_sdu': (0.0037, 0.0058, 0.0357), 'pid': (0.0338, 0.2611, 2.8795)}
    for name, rows in (('rise_sdu', rise), ('pid', pid)):
        for axis, value in zip(AXES, documented[name]):
            assert p50(rows, axis) == pytest.approx(value, rel=0.25), (name, axis)
    for axis in AXES:
        assert 5.0 <= p50(pid, axis) / p50(rise, axis) <= 120.0, axis
    assert 2.0 <= p50(pid, 'yaw') <= 4.0
    _, t200 = compare_200
    tuned = t200[(t200['variant'] == 'rise_tuned') & (t200['group'] < 50)]
    assert sorted(tuned['group']) == sorted(rise['group'])
    for axis in AXES:
        assert p50(tuned, axis) < 0.75 * p50(rise, axis), axis


def test_compare_super_twisting_on_all_200_draws():
    """docs/studies.md, Controller comparison, row super_twisting: "200/200, 0, RMS p50 0.0050 / 0.0060 /
    0.0136", "at the 95th percentile 0.0074, 0.0118 and 0.0309 deg", "its worst draw reaches 0.307 deg RMS
    in yaw"; all 200 draws of 100 s at the law's declared defaults."""
    study = load_study('compare')
    t = fly(study, [p for p in kind_named('compare').plan(study) if p.variant == 'super_twisting'])
    summary = group_summary(t, study.success_rms_deg)
    assert (summary['runs'], summary['successes'], summary['diverged']) == (200, 200, 0)
    for axis, p50, p95 in zip(AXES, ('0.0050', '0.0060', '0.0136'), ('0.0074', '0.0118', '0.0309')):
        assert rounds_to(summary['axes'][axis]['rms_e1_deg']['p50'], p50), axis
        assert rounds_to(float(t[f'rms_e1_deg_{axis}'].quantile(0.95)), p95), axis
    assert rounds_to(float(t['rms_e1_deg_yaw'].max()), '0.307')


def test_servo_sweep_divergence_sets_of_both_laws():
    """docs/studies.md, Servo bandwidth x travel: the diverged grid points of each law (the table), the
    RISE law's worst-axis RMS "0.17 deg at tau 0.005, 1.26 deg at 0.04" (travel >= 0.6 / 6) and
    super-twisting's tracking points' "0.09-4.6 deg"; all 112 runs of 100 s."""
    study = load_study('servo_sweep')
    t = fly(study, kind_named('sweep').plan(study))
    assert len(t) == 112
    taus = [v[0] for v in study.grid['actuators.time_constant']]
    travels = [v[0] for v in study.grid['actuators.travel']]
    point = {(law, tau[0], travel[0]): row for law, tau, travel, row in
             zip(t['controller.law'], t['actuators.time_constant'], t['actuators.travel'], t.to_dict('records'))}
    diverged = {law: {(tau, travel) for tau in taus for travel in travels if point[(law, tau, travel)]['diverged']}
                for law in ('rise', 'super_twisting')}
    short = {(tau, travel) for tau in taus for travel in travels if travel <= 0.5}
    slow = {(0.06, f) for f in (0.8, 1.0, 2.0)} | {(0.08, f) for f in (0.7, 0.8, 1.0, 2.0)}
    assert diverged['rise'] == short | slow | {(0.12, f) for f in travels}
    assert diverged['super_twisting'] == short | {(tau, f) for tau in taus if tau >= 0.02 for f in travels} | {
        (0.005, 2.0), (0.01, 2.0)}
    worst = {key: max(row[f'rms_e1_deg_{a}'] for a in AXES) for key, row in point.items() if not row['diverged']}
    assert rounds_to(max(worst[('rise', 0.005, f)] for f in travels if f >= 0.6), '0.17')
    assert rounds_to(max(worst[('rise', 0.04, f)] for f in travels if f >= 0.6), '1.26')
    tracking = [w for (law, _, _), w in worst.items() if law == 'super_twisting']
    assert rounds_to(min(tracking), '0.09') and rounds_to(max(tracking), '4.6')


def test_gain_sweep_divergence_boundary(gain_sweep):
    """docs/studies.md, Gain sweep (and "Where the law fails": "K_yaw <= 0.56 together with beta_yaw below
    0.5-4.2"): the yaw loop diverges exactly where "beta_yaw <= 4.2 ... at K_yaw <= 0.18, <= 2.0 at 0.32,
    <= 0.5 at 0.56, 16 of 88 points"; "K_yaw >= 1 never diverges"; "with beta_yaw = 0 (PID) the yaw RMS
    is 0.5-14 deg"; the RISE term's "0.069-0.39 deg at beta_yaw 0.5-1 and 0.006-0.094 deg from beta_yaw 2
    on (0.022-0.073 at the published 4.2)"; "K_yaw = 31.6, beta_yaw = 32: worst-axis RMS 0.009 deg", the best of
    the grid. The full 11 x 8 grid, one 100 s run per point."""
    t = gain_sweep
    assert len(t) == 88
    k, beta = t['controller.k[2]'].round(2), t['controller.beta[2]']

    def limit(k_yaw):
        return 4.2 if k_yaw <= 0.18 else 2.0 if k_yaw <= 0.32 else 0.5 if k_yaw <= 0.56 else -1.0

    expected = beta <= k.map(limit)
    assert list(t['diverged']) == list(expected) and int(expected.sum()) == 16
    steady = t[k >= 1.0]
    assert not steady['diverged'].any()
    pid_yaw = steady.loc[steady['controller.beta[2]'] == 0.0, 'rms_e1_deg_yaw']
    assert len(pid_yaw) == 7 and rounds_to(pid_yaw.min(), '0.5') and rounds_to(pid_yaw.max(), '14')
    rise_yaw = steady.loc[steady['controller.beta[2]'] == 4.2, 'rms_e1_deg_yaw']
    assert len(rise_yaw) == 7 and rounds_to(rise_yaw.min(), '0.022') and rounds_to(rise_yaw.max(), '0.073')
    low_beta = steady.loc[steady['controller.beta[2]'].isin([0.5, 1.0]), 'rms_e1_deg_yaw']
    high_beta = steady.loc[steady['controller.beta[2]'] >= 2.0, 'rms_e1_deg_yaw']
    assert rounds_to(low_beta.min(), '0.069') and rounds_to(low_beta.max(), '0.39')
    assert rounds_to(high_beta.min(), '0.006') and rounds_to(high_beta.max(), '0.094')
    worst = t[RMS].max(axis=1)
    best = t.loc[worst.idxmin()]
    assert best['controller.k[2]'] == pytest.approx(10 ** 1.5) and best['controller.beta[2]'] == 32.0
    assert rounds_to(worst.min(), '0.009')


def test_rate_sweep_diverging_points(rate_sweep):
    """docs/studies.md, Control rate x rotor speed: the table of diverging grid points ("of 48: 16";
    100 Hz: 10, 40-80; 125 Hz: 10, 50-80; 200 Hz: 60-80; 250 Hz: 70-80; 500 Hz, 1 kHz: none), the same
    in "Where the law fails"; "At 10 rad/s ... the published gains track poorly (RMS about 1.3 deg) even
    at 1 kHz" and "it does not diverge at 200 Hz and above but tracks at about 1.3 deg RMS" (worst axis).
    The full 6 x 8 grid, one 100 s run per point."""
    t = rate_sweep
    assert len(t) == 48
    documented = {100.0: {10, 40, 50, 60, 70, 80}, 125.0: {10, 50, 60, 70, 80}, 200.0: {60, 70, 80},
                  250.0: {70, 80}, 500.0: set(), 1000.0: set()}
    measured = {rate: {int(w) for w in group.loc[group['diverged'], 'model.rotor_speed']}
                for rate, group in t.groupby('control_rate')}
    assert measured == documented and int(t['diverged'].sum()) == 16
    slow = t[(t['model.rotor_speed'] == 10.0) & (t['control_rate'] >= 200.0)]
    assert len(slow) == 4 and not slow['diverged'].any()
    for worst in slow[RMS].max(axis=1):
        assert rounds_to(worst, '1.3')


def test_tuned_gains_costs_as_documented():
    """docs/studies.md, Tuning: "Result: K [3.43, 2.42, 5.50], beta [1.45, 1.56, 5.39], alpha [1.30, 1.80,
    1.25] (published: K [2.8, 1.3, 4.75], beta [3.6, 1.5, 4.2], alpha [1, 1, 1]); training cost 0.0241
    against 0.0392 for the published gains, and on the 100 held-out draws 0.0236 against 0.0396, no
    divergence". The shipped gains file (tuned_gains.yaml) re-evaluated with the study's own cost
    (tune.BatchCost on its 32 training draws, 20 s) and validation (the 100 held-out draws, both gain
    sets): exactly the costs of the file's header (6 digits) and of the docs (3 digits); 264 runs of 20 s."""
    study = load_study('tune')
    opts = study.options
    keys = list(opts['search'])
    duration = scenario_from_mapping(study.base_data).duration
    gains = load_gains_file(GAINS_FILE)
    tuned = {}
    for key in keys:
        name, i = SEARCH_KEY.match(key).groups()
        tuned[key] = gains[f'controller.{name}'][int(i)]
    vectors = gain_vectors(study.base_data, tuned)
    for name, documented in (('k', ('3.43', '2.42', '5.50')), ('beta', ('1.45', '1.56', '5.39')),
                             ('alpha', ('1.30', '1.80', '1.25'))):
        assert all(rounds_to(v, d) for v, d in zip(vectors[name], documented)), name
    published = gain_vectors(study.base_data, {})
    assert (published['k'], published['beta'], published['alpha']) == ([2.8, 1.3, 4.75], [3.6, 1.5, 4.2],
                                                                        [1.0, 1.0, 1.0])
    cost = BatchCost(study.base_data, drawn_plans(study, study.runs, 0), keys, opts, duration,
                     study.success_rms_deg)
    training = {'tuned': cost([tuned[k] for k in keys]),
                'nominal': cost([float(nominal_value(study.base_data, k)) for k in keys])}
    plans = []
    for plan in drawn_plans(study, opts['validation_runs'], 1):
        for name, overrides in (('nominal', {}), ('tuned', tuned)):
            plans.append(RunPlan(index=len(plans), seed=plan.seed, values=dict(plan.values),
                                 overrides={**plan.overrides, **overrides}, variant=name, group=plan.index))
    rows = fly(study, plans)
    assert len(rows) == 200 and not rows['diverged'].any()
    validation = {name: float(np.mean([run_cost(r, opts, duration) for r in rows.to_dict('records')
                                       if r['variant'] == name])) for name in ('nominal', 'tuned')}
    header = re.search(r'training cost (\S+) \(nominal (\S+)\) over 32 runs;\n# held-out validation cost (\S+) '
                       r'\(nominal (\S+)\) over 100 runs', GAINS_FILE.read_text())
    assert header is not None
    measured = (training['tuned'], training['nominal'], validation['tuned'], validation['nominal'])
    assert [f'{v:.6g}' for v in measured] == list(header.groups())
    assert all(rounds_to(v, d) for v, d in zip(measured, ('0.0241', '0.0392', '0.0236', '0.0396')))


def test_super_twisting_defaults_are_the_shipped_tuning_result():
    """heli_control/laws/super_twisting/README.md: the law's declared defaults are the result of
    `./heli study tune_super_twisting`, rounded to four digits; "training cost 0.0315 and held-out cost
    0.0411". The shipped result (gains/tuned_super_twisting.yaml) rounded equals the declared defaults, and
    re-evaluated with the study's own cost (its 32 training draws) and validation (the 100 held-out draws)
    gives exactly the costs of its header (6 digits) and of the README (3 digits); 132 runs of 20 s."""
    from heli_control.laws.super_twisting.law import SuperTwistingGains
    study = load_study('tune_super_twisting')
    opts = study.options
    keys = list(opts['search'])
    duration = scenario_from_mapping(study.base_data).duration
    shipped = STUDIES_DIR / 'gains' / 'tuned_super_twisting.yaml'
    gains = load_gains_file(shipped)
    defaults = SuperTwistingGains.declared_defaults()
    for name in ('k1', 'k2', 'k3', 'k4'):
        assert [float(f'{v:.4g}') for v in gains[f'controller.{name}']] == getattr(defaults, name).tolist(), name
    tuned = {key: gains[f'controller.{m.group(1)}'][int(m.group(2))] for key in keys
             for m in [SEARCH_KEY.match(key)]}
    training = BatchCost(study.base_data, drawn_plans(study, study.runs, 0), keys, opts, duration,
                         study.success_rms_deg)([tuned[k] for k in keys])
    plans = [RunPlan(index=i, seed=plan.seed, values=dict(plan.values), overrides={**plan.overrides, **tuned},
                     variant='tuned', group=plan.index)
             for i, plan in enumerate(drawn_plans(study, opts['validation_runs'], 1))]
    rows = fly(study, plans)
    assert len(rows) == 100 and not rows['diverged'].any()
    validation = float(np.mean([run_cost(r, opts, duration) for r in rows.to_dict('records')]))
    header = re.search(r'training cost (\S+) \(nominal \S+\) over 32 runs;\n# held-out validation cost (\S+) ',
                       shipped.read_text())
    assert header is not None and [f'{training:.6g}', f'{validation:.6g}'] == list(header.groups())
    assert rounds_to(training, '0.0315') and rounds_to(validation, '0.0411')


def test_k_yaw_raised_alone_on_the_fast_rotor_held_out_draw():
    """docs/studies.md, Tuning: "the published gains with K_yaw alone raised to any of 5.5-13 fly that
    draw (held-out draw 34, 56.88 rad/s)". The tuning study's held-out draws (spawn keys (1, i)): the one
    draw whose rotor speed prints 56.9 with controller.k[2] at each of seven values, 20 s as the study
    flies them; 7 runs, none diverges."""
    study = load_study('tune')
    fast = [p for p in drawn_plans(study, study.options['validation_runs'], 1)
            if f"{p.values['model.rotor_speed']:.1f}" == '56.9']
    if len(fast) != 1:
        pytest.fail(f'expected one held-out draw at 56.9 rad/s, found {len(fast)}')
    draw = fast[0]
    k_yaw = (5.5, 6.0, 6.5, 7.0, 8.0, 10.0, 13.0)
    plans = [RunPlan(index=i, seed=draw.seed, values=dict(draw.values),
                     overrides={**draw.overrides, 'controller.k[2]': k}) for i, k in enumerate(k_yaw)]
    rows = fly(study, plans)
    assert [k for k, d in zip(k_yaw, rows['diverged']) if d] == []
