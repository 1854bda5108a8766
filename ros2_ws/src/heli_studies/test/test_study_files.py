"""Study files: seeds, draws, plans, and one clear error per bad file before any run."""

import numpy as np
import pytest
import yaml

from heli_runtime.config_schema import ConfigError

from heli_studies.plans import WILDCARD_MODEL_KEYS, draw_values
from heli_studies.spec import STUDIES_DIR, load_study, plan_runs
from heli_studies.study import run_study

BASE = {'kind': 'monte_carlo', 'seed': 5, 'runs': 4, 'set': {'duration': 1.0, 'metrics.window': 0.5}}


def study(**changes):
    return {**BASE, **changes}


def test_runs_draw_from_their_own_seed_sequence():
    s = load_study(study(draws={'model.c8': {'relative': 20}, 'noise.snr_db': {'uniform': [40, 60]},
                                'disturbance.seed': {'integer': [0, 9]}, 'noise.seed': 'run_seed',
                                'control_rate': {'choice': [250.0, 500.0]}}))
    plans = plan_runs(s)
    assert [p.index for p in plans] == [0, 1, 2, 3]
    for p in plans:
        seq = np.random.SeedSequence(5, spawn_key=(p.index,))
        assert p.seed == int(seq.generate_state(1, dtype=np.uint32)[0])
        rng = np.random.default_rng(seq)
        assert p.values['model.c8'] == rng.uniform(3.411 - 3.411 * 0.2, 3.411 + 3.411 * 0.2)
        assert p.values['noise.seed'] == p.seed
        assert 40 <= p.values['noise.snr_db'] <= 60 and p.values['disturbance.seed'] in range(10)
    # A run's values depend on the study seed and its index only.
    assert draw_values(s.draws, 5, 2) == (plans[2].seed, plans[2].values)
    assert len({p.seed for p in plans}) == 4


def test_model_wildcard_and_pinned_d():
    s = load_study(study(draws={'model.*': {'relative': 10}, 'model.c8': {'uniform': [3.0, 3.5]}}))
    assert list(s.draws)[:len(WILDCARD_MODEL_KEYS)] != []
    assert set(s.draws) == {f'model.{k}' for k in WILDCARD_MODEL_KEYS}
    assert s.draws['model.c8'].describe() == 'uniform [3, 3.5]'
    assert s.draws['model.c3'].low == pytest.approx(-4.143 * 1.1)
    assert s.draws['model.c3'].high == pytest.approx(-4.143 * 0.9)
    # The controller keeps the nominal model's sign matrix whatever the drawn model.
    assert s.fixed['controller.d'] == [1.0, -1.0, -1.0]


def test_sweep_and_compare_plans():
    sw = load_study(study(kind='sweep', runs=2, grid={'controller.k[2]': {'linspace': [2, 6, 3]},
                                                       'controller.beta[2]': [1.0, 4.0]},
                          draws={'noise.seed': 'run_seed'}))
    plans = plan_runs(sw)
    assert len(plans) == 3 * 2 * 2
    assert [p.values['controller.k[2]'] for p in plans[:4]] == [2.0, 2.0, 2.0, 2.0]
    # Common random numbers: replicate r has the same seed at every grid point.
    assert {p.seed for p in plans[0::2]} == {plans[0].seed} and plans[0].seed != plans[1].seed
    cmp = load_study(study(kind='compare', runs=2, draws={'noise.seed': 'run_seed'},
                           variants={'rise': {}, 'identity': {'controller.variant': 'd_identity'}}))
    plans = plan_runs(cmp)
    assert [(p.group, p.variant) for p in plans] == [(0, 'rise'), (0, 'identity'), (1, 'rise'), (1, 'identity')]
    assert plans[0].values == plans[1].values and plans[0].seed == plans[1].seed


BAD = [
    (study(draws={'controller.kk': {'uniform': [1, 2]}}),
     r"key 'draws\.controller\.kk': the edge of its support \(uniform \[1, 2\]\), 1\.0 is refused by the "
     r"scenario: unknown key in 'controller': 'controller\.kk' \(value 1\.0\)"),
    (study(draws={'controller.alpha[0]': {'uniform': [0.3, 1.0]}}),
     r"key 'draws\.controller\.alpha\[0\]'.*0\.3 is refused.*key 'controller\.alpha\[0\]': must be >= 0\.5, got 0\.3"),
    (study(draws={'controller.k[2]': {'normal': [4.75, 0.5]}}),
     r"key 'draws\.controller\.k\[2\]': the edge of its support \(normal\(mean 4\.75, sd 0\.5\)\).*"
     r"key 'controller\.k\[2\]': must be > 0, got -"),
    (study(draws={'model.rotor_speed': {'uniform': [-5, 60]}}),
     r"key 'draws\.model\.rotor_speed'.*-5\.0 is refused.*rotor_speed': must be >= 0, got -5\.0"),
    (study(draws={'noise.seed': {'uniform': [0, 10]}}),
     r"key 'draws\.noise\.seed'.*noise\.seed': expected an integer, got 0\.0"),
    (study(runs=0), r"key 'runs': must be >= 1, got 0"),
    (study(runs=-3), r"key 'runs': must be >= 1, got -3"),
    (study(kind='montecarlo'), r"key 'kind': expected one of monte_carlo, .*got 'montecarlo'"),
    (study(draws={'model.c8': {'uniformm': [1, 2]}}), r"key 'draws\.model\.c8': expected exactly one distribution"),
    (study(draws={'model.c8': {'uniform': [2, 1]}}), r"key 'draws\.model\.c8'\.uniform: low must be < high"),
    (study(kind='sweep', grid={'control_rate': [500.0, 300.0]}),
     r"key 'grid\.control_rate': the grid value 300\.0 is refused.*integer multiple"),
    (study(kind='tune', search={'controller.alpha[1]': [0.2, 2.0]}),
     r"key 'search\.controller\.alpha\[1\]': the lower bound 0\.2 is refused.*"
     r"key 'controller\.alpha\[1\]': must be >= 0\.5, got 0\.2"),
    (study(kind='tune', search={'controller.k[0]': [0.0, 2.0]}),
     r"key 'search\.controller\.k\[0\]': the lower bound 0\.0 is refused.*"
     r"key 'controller\.k\[0\]': must be > 0, got 0\.0"),
    (study(kind='tune', search={'model.c8': [1.0, 2.0]}), r"key 'search\.model\.c8': only gains"),
    (study(kind='sensitivity', runs=None, parameters={'disturbance.seed': {'integer': [0, 5]}}),
     r"key 'parameters\.disturbance\.seed': a integer distribution cannot be used here"),
    (study(kind='compare', variants={'x': {'controller.variant': 'lqr'}}),
     r"key 'variants\.x'.*controller\.variant': expected one of rise, d_identity, pid, got 'lqr'"),
    (study(set={'duration': -1}), r"scenario 'paper' with 'set'.*key 'duration': must be > 0, got -1\.0"),
    (study(extra=1), r"unknown key: 'extra' \(value 1\)"),
]


@pytest.mark.parametrize('data,message', BAD, ids=[f'bad{i}' for i in range(len(BAD))])
def test_bad_study_is_refused_with_the_field_and_value(data, message, tmp_path):
    data = {k: v for k, v in data.items() if v is not None}
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=message) as info:
        run_study(str(path), engine='serial', out=tmp_path / 'out')
    assert str(info.value).startswith(str(path))
    assert not (tmp_path / 'out').exists()


def test_unreachable_scheduler_is_refused_before_any_run(tmp_path):
    with pytest.raises(ConfigError, match=r"--scheduler 'tcp://127\.0\.0\.1:9': no Dask scheduler reachable"):
        run_study(study(), engine='dask', scheduler='tcp://127.0.0.1:9', out=tmp_path / 'out')
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('path', sorted(STUDIES_DIR.glob('*.yaml')), ids=lambda p: p.stem)
def test_shipped_studies_load(path):
    s = load_study(str(path))
    assert s.kind in ('monte_carlo', 'sweep', 'compare', 'tune', 'sensitivity')
