"""Each study kind end to end on small studies (serial engine): tables, summaries, gains files, Sobol
indices, figures and the self-contained HTML report; and the exact replay of a run with `--set`."""

import json
import re
import shlex

import numpy as np
import pytest
import yaml

from heli_control.laws.rise.law import RiseGains
from heli_offline import offline
from heli_offline.key_paths import load_gains_file
from heli_offline.scenario import load_scenario
from heli_runtime.config_schema import ConfigError

from heli_studies.cli import main as cli_main
from heli_studies.study import run_study

SHORT = {'duration': 2.0, 'metrics.window': 1.0}
DRAWS = {'model.c8': {'relative': 20}, 'model.rotor_speed': {'uniform': [20.0, 60.0]},
         'noise.snr_db': {'uniform': [40.0, 60.0]}, 'noise.seed': 'run_seed'}


def images_in(report):
    html = report.read_text()
    assert html.startswith('<!DOCTYPE html>')
    assert 'src="file' not in html and 'src="http' not in html   # nothing outside the file
    return re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,', html)


def test_monte_carlo_run_replays_exactly_with_set(tmp_path):
    result = run_study({'kind': 'monte_carlo', 'seed': 4, 'runs': 3, 'set': SHORT, 'draws': DRAWS},
                       engine='serial', out=tmp_path / 'mc')
    row = result.table.iloc[2]
    words = shlex.split(result.summary['worst_runs'][0]['replay'])
    assert words[:3] == ['./heli', 'offline', 'paper']
    argv = words[3:]
    worst = result.summary['worst_runs'][0]['index']
    row = result.table.iloc[worst]
    assert offline.main(argv + ['--no-figures', '--out', str(tmp_path / 'replay')]) == 0
    metrics = json.loads((tmp_path / 'replay' / 'metrics.json').read_text())['metrics']
    for axis in ('roll', 'pitch', 'yaw'):
        assert metrics['axes'][axis]['rms_e1_deg'] == row[f'rms_e1_deg_{axis}']
    assert sorted(images_in(result.out_dir / 'report.html')) == [
        'distributions.png', 'rms_vs_parameters.png', 'success_vs_parameters.png']
    summary = json.loads((result.out_dir / 'summary.json').read_text())
    assert summary['overall']['runs'] == 3 and set(summary['overall']['axes']['yaw']['rms_e1_deg']) == {
        'p5', 'p25', 'p50', 'p75', 'p95', 'p99'}


def test_compare_variants_on_identical_draws(tmp_path):
    result = run_study({'kind': 'compare', 'seed': 2, 'runs': 2, 'set': SHORT, 'draws': DRAWS,
                        'variants': {'rise_sdu': {}, 'd_identity': {'controller.variant': 'd_identity'},
                                     'pid': {'controller.variant': 'pid'}}},
                       engine='serial', out=tmp_path / 'cmp')
    t = result.table
    assert list(t['variant']) == ['rise_sdu', 'd_identity', 'pid'] * 2
    for _, group in t.groupby('group'):
        assert group['model.c8'].nunique() == 1 and group['seed'].nunique() == 1
    by = result.summary['by_variant']
    # D = I turns the loop over (README: diverges within a second); the SDU sign matrix does not.
    assert by['d_identity']['diverged'] == 2 and by['rise_sdu']['diverged'] == 0
    assert by['rise_sdu']['axes']['yaw']['rms_e1_deg']['p50'] < by['pid']['axes']['yaw']['rms_e1_deg']['p50']
    assert 'compare_boxes.png' in images_in(result.out_dir / 'report.html')


def test_sweep_heatmap_and_divergence(tmp_path):
    result = run_study({'kind': 'sweep', 'seed': 1, 'set': SHORT,
                        'grid': {'controller.k[2]': [0.1, 4.75], 'controller.beta[2]': [0.0, 4.2]}},
                       engine='serial', out=tmp_path / 'sw')
    t = result.table
    assert len(t) == 4 and list(t['controller.k[2]']) == [0.1, 0.1, 4.75, 4.75]
    # K_yaw = 0.1 without the RISE term loses the yaw axis within 2 s; the published gains hold it.
    assert bool(t.iloc[0]['diverged']) and not t.iloc[3]['diverged']
    assert 'sweep_heatmap.png' in images_in(result.out_dir / 'report.html')


def test_tune_writes_loadable_gains_files(tmp_path):
    study = {'kind': 'tune', 'seed': 3, 'runs': 1, 'validation_runs': 1, 'set': SHORT, 'draws': DRAWS,
             'search': {'controller.k[2]': [2.0, 8.0], 'controller.alpha[2]': [0.5, 2.0]},
             'optimizer': {'maxiter': 1, 'popsize': 2}}
    result = run_study(study, engine='serial', out=tmp_path / 'tune')
    tune = result.summary['tune']
    assert 2.0 <= tune['tuned']['controller.k[2]'] <= 8.0 and 0.5 <= tune['tuned']['controller.alpha[2]'] <= 2.0
    assert tune['training_cost']['tuned'] <= tune['training_cost']['nominal']
    assert tune['optimizer']['evaluations'] >= 4
    gains_file = result.out_dir / 'tuned_gains.yaml'
    overrides = load_gains_file(gains_file)
    assert overrides['controller.k'][2] == tune['tuned']['controller.k[2]']
    assert overrides['controller.k'][:2] == [2.8, 1.3]
    ros = yaml.safe_load((result.out_dir / 'rise_controller.params.yaml').read_text())
    params = ros['/**/rise_controller']['ros__parameters']
    RiseGains.create(params['k'], params['beta'], params['alpha'], params['d'])   # the node's own rules
    assert params['d'] == [1.0, -1.0, -1.0]
    # `--gains` loads it into any scenario.
    s = load_scenario('paper', overrides)
    assert s.gains.alpha[2] == tune['tuned']['controller.alpha[2]']
    assert list(result.table['variant']) == ['nominal', 'tuned']
    assert {'compare_boxes.png', 'tune_history.png'} <= set(images_in(result.out_dir / 'report.html'))


def test_tune_tunes_the_gains_of_the_scenarios_law(tmp_path):
    """A tune study of the super-twisting law searches its gains, and its files fly that law."""
    study = {'kind': 'tune', 'seed': 3, 'runs': 1, 'validation_runs': 1,
             'set': {**SHORT, 'controller.law': 'super_twisting'}, 'draws': DRAWS,
             'search': {'controller.k1[2]': [0.1, 5.0]}, 'optimizer': {'maxiter': 1, 'popsize': 2}}
    result = run_study(study, engine='serial', out=tmp_path / 'tune')
    tune = result.summary['tune']
    assert 0.1 <= tune['tuned']['controller.k1[2]'] <= 5.0   # the declared default 3.407 starts the search
    assert tune['training_cost']['tuned'] <= tune['training_cost']['nominal']
    assert list(tune['tuned_gains']) == ['k1', 'k2', 'k3', 'k4', 'windup_limit', 'd']
    overrides = load_gains_file(result.out_dir / 'tuned_gains.yaml')
    s = load_scenario('paper', overrides)
    assert s.law.name == 'super_twisting' and s.gains.k1[2] == tune['tuned']['controller.k1[2]']
    params = yaml.safe_load((result.out_dir / 'rise_controller.params.yaml').read_text())['/**/rise_controller'][
        'ros__parameters']
    assert params['law'] == 'super_twisting' and params['k1'] == s.gains.k1.tolist()
    # A gain of another law is no search key of this study.
    with pytest.raises(ConfigError, match=r": key 'search\.controller\.k\[2\]': only gains of law super_twisting "
                                          r'are tuned: controller\.k1\[i\], controller\.k2\[i\], '
                                          r'controller\.k3\[i\], controller\.k4\[i\], controller\.windup_limit\[i\] '
                                          r'\(i = 0, 1, 2\)$'):
        run_study({**study, 'search': {'controller.k[2]': [1.0, 2.0]}}, engine='serial', out=tmp_path / 'bad')


def test_sensitivity_sobol_indices(tmp_path):
    result = run_study({'kind': 'sensitivity', 'seed': 1, 'samples': 8, 'set': SHORT,
                        'parameters': {'model.rotor_speed': {'uniform': [20.0, 60.0]},
                                       'noise.snr_db': {'uniform': [40.0, 60.0]}}},
                       engine='serial', out=tmp_path / 'sens')
    assert len(result.table) == 8 * (2 + 2)
    sobol = result.summary['sobol']['indices']
    assert set(sobol) == {'roll', 'pitch', 'yaw'}
    for axis in sobol.values():
        assert set(axis) == {'model.rotor_speed', 'noise.snr_db'}
        assert all(np.isfinite(v['ST']) for v in axis.values())
    assert 'sobol.png' in images_in(result.out_dir / 'report.html')


def test_cli_prints_one_error_line_for_a_bad_file(tmp_path, capsys):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump({'kind': 'monte_carlo', 'runs': 0}))
    assert cli_main([str(path), '--engine', 'serial', '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {path}: key 'runs': must be >= 1, got 0"]


@pytest.mark.parametrize('name', ['robustness'])
def test_shipped_study_runs_small(name, tmp_path):
    result = run_study(name, engine='serial', runs=2, extra_set=SHORT, out=tmp_path / name, report=False)
    assert len(result.table) == 2 and result.summary['overall']['diverged'] == 0


def test_sobol_analysis_recovers_the_known_indices_of_test_functions():
    """The analysis the sensitivity kind runs (sensitivity.analyse on its own sample matrix), fed outputs
    with known Sobol indices instead of flights: roll the Ishigami function (a = 7, b = 0.1: S1 = 0.314,
    0.442, 0; ST = 0.558, 0.442, 0.244), pitch linear in the first input only (S1 = ST = 1, 0, 0), yaw
    the sum of the other two with equal variance (0, 0.5, 0.5). The inputs are mapped affinely onto
    [-pi, pi], which leaves the indices unchanged."""
    import pandas as pd

    from heli_studies import sensitivity
    from heli_studies.spec import load_study
    bounds = {'noise.snr_db': (40.0, 60.0), 'model.rotor_speed': (20.0, 60.0), 'disturbance.frequency': (5.0, 15.0)}
    study = load_study({'kind': 'sensitivity', 'seed': 3, 'samples': 4096,
                        'parameters': {k: {'uniform': list(b)} for k, b in bounds.items()}})
    rows = sensitivity.sample_matrix(study)
    x = np.column_stack([-np.pi + 2 * np.pi * (rows[:, j] - lo) / (hi - lo)
                         for j, (lo, hi) in enumerate(bounds.values())])
    ishigami = np.sin(x[:, 0]) + 7.0 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])
    table = pd.DataFrame({'rms_e1_deg_roll': ishigami, 'rms_e1_deg_pitch': x[:, 0],
                          'rms_e1_deg_yaw': x[:, 1] + x[:, 2], 'diverged': np.zeros(len(x), dtype=bool)})
    indices = sensitivity.analyse(study, table)['indices']
    names = list(bounds)
    expected = {'roll': ((0.3139, 0.4424, 0.0), (0.5576, 0.4424, 0.2437)),
                'pitch': ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
                'yaw': ((0.0, 0.5, 0.5), (0.0, 0.5, 0.5))}
    for axis, (s1, st) in expected.items():
        for name, want_s1, want_st in zip(names, s1, st):
            got = indices[axis][name]
            assert got['S1'] == pytest.approx(want_s1, abs=0.04), (axis, name, got)
            assert got['ST'] == pytest.approx(want_st, abs=0.04), (axis, name, got)
