"""The compiled simulation core (fast_simulation.py) against the pure-Python reference loop.

Which configurations are sensitive to rounding, measured with the compiled core (a run against the same
run with the noise sigma scaled by 1 + 2^-50, a rounding-sized change at every tick):
- not sensitive (the two stay within 2e-16 rad over 100 s): the paper scenario at 100, 200, 250, 500 Hz
  and 1 kHz control; rotor speed 20-60 rad/s at 500 Hz and 1 kHz; other gains, disturbance coefficients
  and frequency, a non-zero initial state, M22 = c1 + c2 cos(c3 psi), PID, the smooth step, no noise.
  These are compared trajectory against trajectory to 1e-9 rad.
- sensitive (parted by 1e-4 to 3e-3 rad within 5 s): the configurations at the edge of the ZOH loop's
  stability, rotor speed 50 rad/s at 200 Hz, 60 rad/s at 250 Hz, 80 rad/s at 500 Hz (one step slower
  diverges: 60 at 200 Hz, 80 at 250 Hz). There the RISE term's sign chatter turns a rounding
  difference into a different sequence of switches; two correct implementations part after a few
  seconds, so they are compared statistically (metrics within stated tolerances over noise seeds).
- runs that diverge are compared by their divergence time, which must be the same.
"""

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from heli_control.reference import DEG, ConstantReference, SineReference, SmoothStepReference
from heli_runtime.jit import choose_cache_dir
from heli_sim import compiled_plant
from heli_sim.disturbance import Disturbance
from heli_sim.models.paper import compiled as paper_compiled
from heli_sim.models.paper.model import HelicopterModel, every_choice
from heli_sim.models.registry import load_model, resolve_model_path
from heli_sim.noise import SensorNoise

from heli_offline import fast_simulation as fs
from heli_offline.metrics import compute_metrics
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline

FIELDS = ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured')
AXES = ('roll', 'pitch', 'yaw')
SERVOS = ('delta_lon', 'delta_lat', 'delta_ped')


def _model_file(tmp_path_factory, **changes):
    """A model YAML: the default model with `changes`."""
    data = yaml.safe_load(resolve_model_path('default').read_text(encoding='utf-8'))
    data.update(changes)
    data['name'] = 'default_' + '_'.join(f'{k}_{v}' for k, v in changes.items())
    path = tmp_path_factory.mktemp('models') / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return str(path)


def _assert_same_run(fast, reference, atol=1e-9):
    assert len(fast.t) == len(reference.t)
    for name in FIELDS:
        np.testing.assert_allclose(getattr(fast, name), getattr(reference, name), rtol=0, atol=atol, err_msg=name)
    assert fast.divergence_time == reference.divergence_time


def _rounding_perturbed(scenario):
    """The same scenario with the noise sigma scaled by 1 + 2^-50: a change of rounding size at every tick."""
    scenario.noise.sigma = scenario.noise.sigma * (1.0 + 2.0 ** -50)
    return scenario


# ----- the pieces the core takes from the project's one implementation -----

def test_bulk_noise_draw_equals_successive_draws():
    one = SensorNoise(np.array([1.0, 2.0, 3.0]) * 1e-3, np.array([4.0, 5.0, 6.0]) * 1e-4, seed=42)
    bulk = SensorNoise(one.sigma[:3], one.sigma[3:], seed=42)
    rows = np.array([one.sample() for _ in range(1000)])
    drawn = np.concatenate([bulk.sample_many(1), bulk.sample_many(0), bulk.sample_many(599), bulk.sample_many(400)])
    np.testing.assert_array_equal(drawn, rows)
    # The stream goes on where the bulk draw left it.
    np.testing.assert_array_equal(bulk.sample(), one.sample())
    bulk.reset()
    np.testing.assert_array_equal(bulk.sample_many(3)[0], SensorNoise(one.sigma[:3], one.sigma[3:], 42).sample())
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match=f'noise sample count: expected an integer >= 0, got {bad!r}'):
            bulk.sample_many(bad)


@pytest.mark.parametrize('reference', [
    SineReference(),
    SineReference(amplitude=(0.1, -0.2, 0.3), frequency=2.5, phase=0.7, offset=(0.01, 0.0, -0.02)),
    SmoothStepReference(),
    SmoothStepReference(final=(0.1, -0.1, 0.2), start=0.0, duration=0.5, initial=(0.05, 0.0, 0.0)),
    ConstantReference((1 * DEG, -2 * DEG, 3 * DEG)),
], ids=['paper_sine', 'sine', 'smooth_step', 'fast_step', 'constant'])
def test_reference_evaluate_many_equals_evaluate(reference):
    """Bit for bit, at the plant times the core uses (ticks of 2 ms over 100 s, and the step's joins)."""
    times = np.concatenate([(np.arange(50_000, dtype=np.int64) * 2) * 1e-3, [0.0, 1.0, 5.0, 0.5, -1.0]])
    many = reference.evaluate_many(times)
    assert all(q.shape == (len(times), 3) for q in many)
    for k in list(range(0, len(times), 997)) + list(range(len(times) - 5, len(times))):
        for q, value in enumerate(reference.evaluate(float(times[k]))):
            np.testing.assert_array_equal(many[q][k], value, err_msg=f'time {times[k]}, derivative {q}')


def test_a_reference_with_only_evaluate_gives_the_same_run():
    class OneAtATime:
        def __init__(self, reference):
            self.evaluate = reference.evaluate

    scenario = load_scenario('paper', {'duration': 2.0})
    expected = fs.run_fast(scenario)
    scenario.reference = OneAtATime(scenario.reference)
    got = fs.run_fast(scenario)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(got, name), getattr(expected, name), err_msg=name)


def _model_variants():
    base = dataclasses.replace(load_model('default').p, rotor_speed=45.0)
    return [HelicopterModel(p) for p in every_choice(base)]


@pytest.mark.parametrize('model', _model_variants(),
                         ids=lambda m: f'{m.p.rotor_speed_source}-{m.p.a33}-{m.p.m22}-{m.p.c_delta}')
def test_compiled_right_hand_side_equals_the_model(model):
    """The compiled right-hand side (the paper model's compiled rhs, inlined in the kernel's RK4 steps) against
    HelicopterModel.acceleration plus Disturbance, bit for bit, for every model choice."""
    disturbance = Disturbance([[0.3, 0.9], [0.1, 0.5], [0.7, 0.2]], frequency=3.0)
    rng = np.random.default_rng(3)
    mp, flags = fs.model_arguments(model)
    dist = disturbance.coefficients.reshape(6).copy()
    for _ in range(200):
        x = rng.uniform(-1.0, 1.0, 6) * [0.5, 0.5, 3.0, 2.0, 2.0, 40.0]
        d = rng.uniform(-5.0, 5.0, 3)
        t = float(rng.uniform(0.0, 100.0))
        got = paper_compiled.rhs(*x, math.sin(3.0 * t), *d, mp, *(bool(f) for f in flags), dist)
        fd = disturbance(t)
        want = model.acceleration(*x, *d, *fd)
        assert got[:3] == tuple(x[3:])
        assert got[3:] == want, (x, d, t)


def test_loop_reads_every_model_choice(tmp_path_factory):
    model = _model_file(tmp_path_factory, rotor_speed=45.0, rotor_speed_source='yaw_rate',
                        a33='c15_rotor_speed_squared', m22='cos', c_delta='printed')
    loop = fs._Loop(load_scenario('paper', {'model': model, 'controller.d': [1, -1, -1]}))
    np.testing.assert_array_equal(loop.flags, [1, 1, 1])
    assert loop.mp[paper_compiled.ROTOR_SPEED] == 45.0
    printed = load_scenario('paper', {'model': model, 'controller.d': [1, -1, -1]}).model.c_delta
    assert loop.mp[paper_compiled.CD10] == printed[1, 0] and loop.mp[paper_compiled.CD11] == printed[1, 1]
    np.testing.assert_array_equal(fs._Loop(load_scenario('paper')).flags, [0, 0, 0])


def test_the_kernel_steps_the_compiled_laws_and_plant_of_the_nodes():
    """One compiled copy of each: the kernel calls each registered law's kernel (rise's through the
    controller's rise_axis) and the plant's advance_steps, and its cache folder is named after the sources
    of all of them."""
    from heli_control.laws.registry import LAWS
    from heli_control.laws.rise import compiled as compiled_rise
    from heli_control.laws.super_twisting import compiled as compiled_super_twisting
    from heli_runtime.jit import kernel_cache_dirs
    assert list(fs.RUN_CHUNK) == list(LAWS) and fs.advance_steps is compiled_plant.advance_steps
    assert fs.RUN_CHUNK['rise'].py_func.__globals__['law_axis'] is compiled_rise.kernel_axis
    assert fs.RUN_CHUNK['super_twisting'].py_func.__globals__['law_axis'] is compiled_super_twisting.kernel_axis
    assert {kernel._cache._cache_path for kernel in fs.RUN_CHUNK.values()} == {fs.KERNEL_CACHE}
    assert fs.KERNEL_CACHE in kernel_cache_dirs(fs.__file__, (compiled_plant.__file__, paper_compiled.__file__,
                                                              compiled_rise.__file__,
                                                              compiled_super_twisting.__file__))
    assert compiled_plant._rhs is paper_compiled.rhs


def test_sign_is_numpy_sign():
    from heli_control.laws.rise.compiled import sign
    values = [-2.5, -1e-300, -0.0, 0.0, 1e-300, 3.0, np.inf, -np.inf]
    assert [sign(v) for v in values] == [float(np.sign(v)) for v in values]
    assert np.isnan(sign(np.nan))


# ----- trajectories: the non-sensitive configurations, to 1e-9 rad over EQUALITY_S -----

# The paper's scenario is held over its whole 100 s (test_offline_closed_loop.py); these configurations
# over their first 30 s (the start-up transient and three periods of the 0.1 Hz sine reference), at a third
# of the time 100 s would take.
EQUALITY_S = 30.0

@pytest.fixture(scope='module')
def other_configurations(tmp_path_factory):
    return {
        # Rotor speed 45 rad/s, gains other than the published ones.
        'rotor_speed_and_gains': {'model': _model_file(tmp_path_factory, rotor_speed=45.0),
                                  'controller.k': [4.0, 2.0, 6.0], 'controller.beta': [2.0, 1.0, 3.0],
                                  'controller.alpha': [0.8, 1.5, 1.2]},
        # Given disturbance coefficients and frequency, a non-zero initial state, 200 Hz control.
        'disturbance_and_initial_state': {
            'disturbance': {'coefficients': [[0.5, 1.0], [0.2, 0.9], [1.0, 0.3]], 'frequency': 3.0},
            'initial_state': [0.1, -0.05, 0.2, 0.0, 0.1, -0.1], 'control_rate': 200.0},
        # The paper's printed M22 form, rotor speed 20 rad/s, the smooth step, noise of 40 dB, seeds 3 / 4.
        'model_choice_and_reference': {'model': _model_file(tmp_path_factory, rotor_speed=20.0, m22='cos'),
                                       'reference': {'shape': 'smooth_step'}, 'noise.snr_db': 40.0,
                                       'noise.seed': 3, 'disturbance.seed': 4},
    }


@pytest.mark.parametrize('name', ['rotor_speed_and_gains', 'disturbance_and_initial_state',
                                  'model_choice_and_reference'])
def test_compiled_core_equals_the_python_loop(name, other_configurations):
    scenario = load_scenario('paper', {**other_configurations[name], 'duration': EQUALITY_S})
    reference = run_offline(scenario)
    assert reference.divergence_time is None
    fast = fs.run_fast(scenario)
    _assert_same_run(fast, reference)
    assert fs.run_metrics(scenario) == compute_metrics(fast, scenario.metrics_window)


def test_paper_scenario_is_not_sensitive_to_rounding():
    """The premise of the 1e-9 comparison: a rounding-sized change at every tick stays rounding-sized."""
    first = fs.run_fast(load_scenario('paper'))
    second = fs.run_fast(_rounding_perturbed(load_scenario('paper')))
    assert np.max(np.abs(second.eta - first.eta)) < 1e-14


# ----- the sensitive configuration, statistically -----

@pytest.fixture(scope='module')
def edge_of_stability(tmp_path_factory):
    return {'model': _model_file(tmp_path_factory, rotor_speed=60.0), 'control_rate': 250.0, 'duration': 30.0}


def test_rotor_speed_60_at_250_hz_is_sensitive_to_rounding(edge_of_stability):
    first = fs.run_fast(load_scenario('paper', edge_of_stability))
    second = fs.run_fast(_rounding_perturbed(load_scenario('paper', edge_of_stability)))
    assert first.divergence_time is None and second.divergence_time is None
    assert np.max(np.abs(second.eta[:1250] - first.eta[:1250])) > 1e-6   # parted within 5 s


def _metric_table(runs):
    return {'rms': np.array([[m['axes'][a]['rms_e1_deg'] for a in AXES] for m in runs]),
            'max': np.array([[m['axes'][a]['max_abs_e1_deg'] for a in AXES] for m in runs]),
            'servo_rms': np.array([[m['servos'][s]['rms'] for s in SERVOS] for m in runs]),
            'peak': np.array([[m['servos'][s]['peak_abs'] for s in SERVOS] for m in runs])}


def _assert_statistically_equal(a, b):
    """Tolerances from the spread a 2^-50 change gives over seeds 1-6 (measured: RMS |e1| of one run
    -41 % to +66 %, servo RMS within 0.7 %): the mean RMS |e1| over the seeds per axis within 35 %, each
    run's within a factor 2.5, the servo RMS within 2 % and the peak |delta| within 25 % per run."""
    ta, tb = _metric_table(a), _metric_table(b)
    np.testing.assert_allclose(tb['rms'].mean(axis=0), ta['rms'].mean(axis=0), rtol=0.35)
    ratio = tb['rms'] / ta['rms']
    assert np.all((ratio > 1 / 2.5) & (ratio < 2.5)), ratio
    ratio = tb['max'] / ta['max']
    assert np.all((ratio > 1 / 3) & (ratio < 3)), ratio
    np.testing.assert_allclose(tb['servo_rms'], ta['servo_rms'], rtol=0.02)
    np.testing.assert_allclose(tb['peak'], ta['peak'], rtol=0.25)


def test_sensitive_configuration_agrees_statistically(edge_of_stability):
    """Rotor speed 60 rad/s, 250 Hz control, noise seeds 1-4, 30 s (metrics over the last 20 s): the
    compiled core against the Python loop, and against itself under a rounding-sized change, with the
    tolerances of `_assert_statistically_equal`."""
    seeds = (1, 2, 3, 4)
    scenarios = [load_scenario('paper', {**edge_of_stability, 'noise.seed': s}) for s in seeds]
    python = [compute_metrics(run_offline(s), s.metrics_window) for s in scenarios]
    fast = [fs.run_metrics(s) for s in scenarios]
    assert not any(m['diverged'] for m in python + fast)
    _assert_statistically_equal(python, fast)
    perturbed = [fs.run_metrics(_rounding_perturbed(load_scenario('paper', {**edge_of_stability, 'noise.seed': s})))
                 for s in seeds]
    _assert_statistically_equal(fast, perturbed)


# ----- divergence -----

@pytest.mark.parametrize('overrides', [
    {'controller.variant': 'd_identity'},
    {'model.a33': 'c15_rotor_speed_squared'},
    {'model.c_delta': 'printed'},
    {'model.rotor_speed_source': 'yaw_rate', 'controller.d': [1, -1, -1]},
], ids=['d_identity', 'a33_printed', 'c_delta_printed', 'yaw_rate'])
def test_divergence_time_equals_the_python_loop(overrides, tmp_path_factory):
    changes = {k.split('.', 1)[1]: v for k, v in overrides.items() if k.startswith('model.')}
    overrides = {k: v for k, v in overrides.items() if not k.startswith('model.')}
    if changes:
        overrides['model'] = _model_file(tmp_path_factory, **changes)
    scenario = load_scenario('paper', {**overrides, 'duration': 5.0})
    reference = run_offline(scenario)
    assert reference.divergence_time is not None and reference.divergence_time < 5.0
    fast = fs.run_fast(scenario)
    _assert_same_run(fast, reference)
    metrics = fs.run_metrics(scenario)
    assert metrics == compute_metrics(fast, scenario.metrics_window)
    assert metrics['diverged'] is True and metrics['divergence_time_s'] == reference.divergence_time


# ----- run_metrics: the metrics without the trajectory -----

@pytest.mark.parametrize('overrides,chunk', [
    ({}, fs.METRICS_CHUNK_TICKS),
    ({'duration': 3.0, 'metrics.window': 1.0}, 7),        # the window starts inside a chunk
    ({'duration': 2.0, 'metrics.window': 5.0}, 64),       # a window longer than the run
    ({'duration': 2.0, 'controller.variant': 'd_identity'}, 5),
    ({'duration': 1.0, 'control_rate': 1000.0, 'metrics.window': 0.25}, 1),
])
def test_run_metrics_equals_compute_metrics_of_run_fast(overrides, chunk):
    scenario = load_scenario('paper', overrides)
    assert fs.run_metrics(scenario, chunk_ticks=chunk) == compute_metrics(fs.run_fast(scenario),
                                                                          scenario.metrics_window)


# Traced in a process of its own: tracemalloc counts the allocations of every thread of the process, and a
# pytest worker may hold what other tests left running (one CI run's worker traced a 3.53 MB peak where a
# process of its own traces 3.46 MB).
_TRACED_PEAKS = """
import json, tracemalloc
from heli_offline.scenario import load_scenario
import heli_offline.fast_simulation as fs
scenario = load_scenario('paper', {'control_rate': 1000.0})
fs.run_metrics(scenario)   # compiled and loaded before tracing
tracemalloc.start()
fs.run_metrics(scenario)
metrics_peak = tracemalloc.get_traced_memory()[1]
tracemalloc.reset_peak()
traj = fs.run_fast(scenario)
fast_peak = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
print(json.dumps([len(traj.t), metrics_peak, fast_peak]))
"""


def test_run_metrics_keeps_no_trajectory():
    """Traced allocations while the 100 s run at 1 kHz control goes: run_fast holds its arrays (five of
    100 000 x 3 floats, 12 MB), run_metrics the chunks of the 20 s window (about 20 000 x 6 floats)."""
    done = subprocess.run([sys.executable, '-c', _TRACED_PEAKS], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    ticks, metrics_peak, fast_peak = json.loads(done.stdout.strip().splitlines()[-1])
    assert ticks == 100_000
    assert fast_peak > 12e6
    assert metrics_peak < 3.5e6, metrics_peak


def test_run_metrics_refuses_a_bad_chunk_size():
    with pytest.raises(ValueError, match='chunk_ticks: expected a positive integer, got 0'):
        fs.run_metrics(load_scenario('paper', {'duration': 0.1}), chunk_ticks=0)


def test_run_metrics_of_an_empty_run_is_refused_as_compute_metrics_does():
    with pytest.raises(ValueError, match='no samples'):
        fs.run_metrics(load_scenario('paper', {'duration': 0.0001}))


# ----- the JIT cache -----

def test_cache_dir_choice(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    unwritable = str(blocker / 'sub')     # a folder cannot be made under a file, even by root
    assert choose_cache_dir(str(tmp_path), unwritable, {}) is None
    assert choose_cache_dir(unwritable, str(tmp_path / 'user'), {}) is None
    chosen = choose_cache_dir(unwritable, unwritable, {})
    assert chosen is not None and chosen.startswith(os.path.realpath(__import__('tempfile').gettempdir()))
    assert choose_cache_dir(unwritable, unwritable, {'NUMBA_CACHE_DIR': '/x'}) is None


def test_a_fresh_process_loads_the_kernel_from_the_cache():
    fs.warm_up()   # writes the cache if this process compiled it
    code = 'from heli_offline.fast_simulation import warm_up; print(warm_up())'
    env = dict(os.environ, NUMBA_DEBUG_CACHE='1')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    log = done.stdout
    assert 'data loaded' in log and '_run_chunk_rise' in log, log
    assert 'data saved' not in log, log
    assert float(log.strip().splitlines()[-1]) > 0.0


def test_a_delayed_scenario_takes_the_python_loop():
    """The kernel has no transport delay line: a delayed scenario must not run on it without its delay.
    run_fast and run_metrics hand it to run_offline, and the delay changes the run."""
    scenario = load_scenario('paper', {'duration': 2.0, 'transport_delay_ticks': 2})
    fast = fs.run_fast(scenario)
    assert fast.meta['engine'] == 'python'
    reference = run_offline(scenario)
    np.testing.assert_array_equal(fast.eta, reference.eta)
    assert fs.run_metrics(scenario) == compute_metrics(reference, scenario.metrics_window)
    undelayed = fs.run_fast(load_scenario('paper', {'duration': 2.0}))
    assert undelayed.meta['engine'] == 'numba'
    assert np.max(np.abs(undelayed.eta - reference.eta)) > 1e-9


def test_reference_chunks_are_cached_by_value_and_read_only():
    """A chunk's reference is evaluated once per reference parameters and timing: a second run reuses it,
    a changed amplitude is a new entry, and the cached array cannot be written."""
    from heli_control.reference import SineReference
    reference = SineReference()
    first = fs._reference_chunk(reference, 7, 100, 2, 0.001)
    assert fs._reference_chunk(SineReference(), 7, 100, 2, 0.001) is first
    assert not first.flags.writeable
    times = (np.arange(7, 107, dtype=np.int64) * 2) * 0.001
    eta_r, eta_r_dot = reference.evaluate_many(times)[:2]
    np.testing.assert_array_equal(first, np.concatenate([eta_r, eta_r_dot], axis=1))
    reference.amplitude = reference.amplitude * 2.0
    changed = fs._reference_chunk(reference, 7, 100, 2, 0.001)
    assert changed is not first
    np.testing.assert_array_equal(changed[:, :3] - reference.offset, 2.0 * (first[:, :3] - reference.offset))
    assert fs._reference_key(object()) is None
    with_callable = SineReference()
    with_callable.shape_function = np.sin
    assert fs._reference_key(with_callable) is None
