"""The offline closed loop: the figures the default configuration must show (docs/model.md, "What the
default configuration shows"), the comparisons (D = I, PID, 1 kHz), generality over seeds, determinism,
the wiring of one tick, and the heli_offline command line. Each 100 s scenario is simulated once
(module-scoped fixtures).

The rows of the figures table are pinned on the compiled core (heli_offline.fast_simulation), the engine
`./heli offline` runs and the table names; the pure-Python loop (`--engine python`) flies the paper's
scenario at 500 Hz (100 s) and 1 kHz (its first 20 s) here, and gives the compiled core's trajectory to 1e-9 rad
(test_compiled_core_equals_the_python_loop_on_the_paper_scenario; other configurations:
test_fast_simulation.py), so the Python loop is held to the same pinned figures through that equality
at a fifth of the time the Python loop would take for every row."""

import json

import numpy as np
import pytest

from heli_control.laws.rise.law import RiseController
from heli_sim.noise import SensorNoise
from heli_sim.plant import Plant
from heli_testing import reference_figures

from heli_offline import offline
from heli_offline.fast_simulation import run_fast
from heli_offline.metrics import compute_metrics
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline

# The specification expects about 0.003 / 0.009 / 0.04 deg at 500 Hz (docs/model.md, "What the default
# configuration shows"); these are the acceptance bounds.
BOUNDS_500HZ = {'roll': 0.005, 'pitch': 0.015, 'yaw': 0.06}
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _run(overrides=None, engine='numba'):
    """(scenario, trajectory, metrics) of the paper's scenario with `overrides`, on the compiled core
    (`engine` 'numba', as `./heli offline`) or the pure-Python loop ('python')."""
    scenario = load_scenario('paper', overrides)
    traj = run_fast(scenario) if engine == 'numba' else run_offline(scenario)
    return scenario, traj, compute_metrics(traj, scenario.metrics_window)


_row_runs = {}


def _row_run(name, engine='numba'):
    """(scenario, trajectory, metrics) of the row `name` of config/reference_figures.yaml on `engine`, run
    once."""
    if (name, engine) not in _row_runs:
        _row_runs[name, engine] = _run(reference_figures.row(name)['overrides'], engine)
    return _row_runs[name, engine]


TRAJECTORY_FIELDS = ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured')


def assert_same_run(fast, reference, atol=1e-9):
    """The compiled core's run against the pure-Python one: every logged array to `atol` (rad, rad/s,
    servo units) over the whole run, the same length and divergence time."""
    assert len(fast.t) == len(reference.t)
    for name in TRAJECTORY_FIELDS:
        np.testing.assert_allclose(getattr(fast, name), getattr(reference, name), rtol=0, atol=atol, err_msg=name)
    assert fast.divergence_time == reference.divergence_time


@pytest.fixture(scope='module')
def paper_500():
    """The paper's scenario at 500 Hz on the pure-Python loop."""
    return _row_run('rise_500hz', 'python')


PYTHON_1KHZ_S = 20.0


@pytest.fixture(scope='module')
def paper_1k():
    """The first PYTHON_1KHZ_S of the same at 1 kHz control, pure Python: the 100 s row is pinned on the
    compiled core, which this run holds to the Python loop at 1 kHz (the 100 s Python run at 1 kHz would
    cost 11-15 s of the suite)."""
    return _run({**reference_figures.row('rise_1khz')['overrides'], 'duration': PYTHON_1KHZ_S}, 'python')


@pytest.fixture(scope='module')
def pid():
    return _row_run('pid')


# ----- every row of the figures table, pinned -----

@pytest.mark.parametrize('name', [r['name'] for r in reference_figures.load_figures()])
def test_offline_run_gives_the_pinned_figures(name):
    """Each configuration of the figures table (docs/figures.md), run as `./heli offline` runs it (the
    compiled core), gives the figures of config/reference_figures.yaml: RMS and max |e1| per axis, peak
    |delta| per servo, relative 1e-6; the divergence time to 1e-9 s."""
    row = reference_figures.row(name)
    _, _, metrics = _row_run(name)
    problems = reference_figures.differences(reference_figures.figures_of(metrics), row['metrics'])
    assert not problems, f'{name}: ' + '; '.join(problems)


def _rms(metrics):
    return {axis: metrics['axes'][axis]['rms_e1_deg'] for axis in ('roll', 'pitch', 'yaw')}


def _check_500hz_figures(metrics, duration=100.0):
    assert metrics['diverged'] is False
    assert metrics['simulated_s'] == pytest.approx(duration - 0.002, abs=1e-9)
    for axis, bound in BOUNDS_500HZ.items():
        assert metrics['axes'][axis]['rms_e1_deg'] <= bound, (axis, metrics['axes'][axis])
    assert 4.0 <= metrics['servos']['delta_ped']['peak_abs'] <= 8.0


def test_paper_scenario_at_500_hz(paper_500):
    scenario, traj, metrics = paper_500
    assert len(traj.t) == 50_000
    assert traj.divergence_time is None
    _check_500hz_figures(metrics)
    # Tracking, not just small errors: the reference moves by tens of degrees.
    assert np.degrees(np.max(np.abs(traj.eta[:, 2]))) > 19.0


def test_one_khz_is_better_than_500_hz(paper_500):
    rms_500 = _rms(paper_500[2])
    metrics_1k = _row_run('rise_1khz')[2]
    rms_1k = _rms(metrics_1k)
    assert metrics_1k['diverged'] is False
    for axis in rms_500:
        assert rms_1k[axis] < rms_500[axis], axis
        # docs/model.md: "about half that at 1 kHz".
        assert rms_1k[axis] < 0.7 * rms_500[axis], axis


def test_d_identity_diverges_within_a_tenth_of_a_second():
    scenario, traj, metrics = _row_run('d_identity')
    assert traj.divergence_time is not None
    # The pinned 0.091 s (config/reference_figures.yaml) and what README says of it: "t = 0.09 s".
    assert traj.divergence_time == pytest.approx(reference_figures.row('d_identity')['metrics']['divergence_time_s'],
                                                 abs=1e-9)
    assert 0.085 <= traj.divergence_time <= 0.095
    assert metrics['diverged'] is True and metrics['divergence_time_s'] == traj.divergence_time
    # The run stops at the divergence.
    assert len(traj.t) < scenario.control_ticks
    assert traj.t[-1] <= traj.divergence_time


def test_pid_leaves_degrees_on_yaw(paper_500, pid):
    rise_yaw = _rms(paper_500[2])['yaw']
    pid_yaw = _rms(pid[2])['yaw']
    assert pid[2]['diverged'] is False
    assert pid_yaw >= 10.0 * rise_yaw
    assert pid_yaw >= 1.0


def test_other_noise_and_disturbance_seeds_meet_the_bounds():
    scenario, traj, metrics = _run({'noise.seed': 5, 'disturbance.seed': 11})
    assert scenario.noise.seed == 5 and scenario.disturbance.seed == 11
    _check_500hz_figures(metrics)


def test_smooth_step_is_tracked():
    scenario, traj, metrics = _run({'reference': {'shape': 'smooth_step'}})
    assert metrics['diverged'] is False
    # Measured (seed 1 / 7): RMS 0.0027 / 0.0057 / 0.0039 deg and max 0.008 / 0.013 / 0.014 deg over
    # the last 20 s; bounds with a margin of about 3.
    rms = _rms(metrics)
    assert rms['roll'] <= 0.01 and rms['pitch'] <= 0.02 and rms['yaw'] <= 0.015
    assert metrics['axes']['roll']['max_abs_e1_deg'] <= 0.025
    assert metrics['axes']['pitch']['max_abs_e1_deg'] <= 0.04
    assert metrics['axes']['yaw']['max_abs_e1_deg'] <= 0.045
    # The step (5, 5, 10 deg) was actually made.
    np.testing.assert_allclose(np.degrees(traj.eta[-1]), [5.0, 5.0, 10.0], atol=0.05)


@pytest.mark.parametrize('fixture', ['paper_500', 'paper_1k'])
def test_compiled_core_equals_the_python_loop_on_the_paper_scenario(fixture, request):
    """The paper scenario at 500 Hz (100 s) and 1 kHz control (its first PYTHON_1KHZ_S): not sensitive to
    rounding (a 2^-50 relative change of the noise leaves the trajectory within 1e-15 rad;
    test_fast_simulation.py), so the two implementations must agree to 1e-9 rad; the metrics are those of
    the Python run."""
    from heli_offline.fast_simulation import run_metrics
    scenario, traj, metrics = request.getfixturevalue(fixture)
    fast = run_fast(scenario)
    assert fast.meta['engine'] == 'numba' and traj.meta['engine'] == 'python'
    assert set(fast.meta) == set(traj.meta)
    assert_same_run(fast, traj)
    fast_metrics = run_metrics(scenario)
    for axis in ('roll', 'pitch', 'yaw'):
        for key in ('rms_e1_deg', 'max_abs_e1_deg'):
            assert fast_metrics['axes'][axis][key] == pytest.approx(metrics['axes'][axis][key], rel=1e-6)
    assert fast_metrics['samples'] == metrics['samples'] and fast_metrics['diverged'] is False


DETERMINISM_S = 10.0


def test_offline_run_is_deterministic(paper_500):
    """A second Python run of the same scenario repeats the first bit for bit. Over its first DETERMINISM_S:
    a run of that duration makes the same draws in the same order as the first 10 s of the 100 s one (every
    draw is per tick), and the compiled core, which the pinned figures hold over the whole 100 s, equals
    the Python loop to 1e-9 rad there."""
    _, first, _ = paper_500
    _, second, _ = _run({'duration': DETERMINISM_S}, 'python')
    n = len(second.t)
    assert n == int(DETERMINISM_S * 500)
    for name in ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured'):
        np.testing.assert_array_equal(getattr(second, name), getattr(first, name)[:n], err_msg=name)
    assert second.divergence_time is None and first.divergence_time is None


def test_one_tick_wiring(paper_500):
    """Replay the logged run: the controller saw the noisy measurement and the reference at t_k, and the
    plant held delta_k for its substeps."""
    scenario, traj, _ = paper_500
    n = 500
    np.testing.assert_array_equal(traj.t[:5], np.arange(5) / 500.0)
    np.testing.assert_array_equal(traj.eta[0], np.zeros(3))
    np.testing.assert_array_equal(traj.delta[0], np.zeros(3))  # delta_0 = D K (e2_0 - e2_0) + D Pi_0 = 0
    # Noise: the same seed and draw order as SensorNoise.
    noise = SensorNoise(scenario.noise.sigma[:3], scenario.noise.sigma[3:], scenario.noise.seed)
    controller = RiseController(scenario.gains, scenario.control_period)
    plant = Plant(scenario.model, scenario.disturbance, scenario.physics_rate, scenario.initial_state)
    for k in range(n):
        np.testing.assert_array_equal(plant.eta, traj.eta[k])
        np.testing.assert_array_equal(plant.eta_dot, traj.eta_dot[k])
        eta_m, eta_dot_m = noise.apply(plant.eta, plant.eta_dot)
        np.testing.assert_array_equal(eta_m, traj.eta_measured[k])
        np.testing.assert_array_equal(eta_dot_m, traj.eta_dot_measured[k])
        # The loop's clock is the plant's (tick * h); the logged t_k = k / control_rate equals it to rounding.
        t = plant.t
        assert t == pytest.approx(traj.t[k], rel=1e-14, abs=1e-15)
        eta_r, eta_r_dot = scenario.reference.evaluate(t)[:2]
        np.testing.assert_array_equal(eta_r, traj.eta_r[k])
        delta = controller.step(t, eta_m, eta_dot_m, eta_r, eta_r_dot).delta
        np.testing.assert_array_equal(delta, traj.delta[k])
        for _ in range(scenario.substeps):
            plant.step(delta)


# ----- heli_offline -----

def test_offline_main_writes_metrics(tmp_path, capsys):
    code = offline.main(['--out', str(tmp_path), '--duration', '5', '--no-figures'])
    assert code == 0
    doc = json.loads((tmp_path / 'metrics.json').read_text(encoding='utf-8'))
    assert set(doc) == {'metrics', 'scenario', 'run'}
    m = doc['metrics']
    assert set(m) == {'window_s', 'window_start_s', 'samples', 'simulated_s', 'diverged', 'divergence_time_s',
                      'axes', 'servos'}
    assert set(m['axes']) == {'roll', 'pitch', 'yaw'}
    assert set(m['axes']['roll']) == {'rms_e1_deg', 'max_abs_e1_deg'}
    assert set(m['servos']) == {'delta_lon', 'delta_lat', 'delta_ped'}
    assert set(m['servos']['delta_ped']) == {'peak_abs', 'rms'}
    assert m['samples'] == 2500 and m['diverged'] is False
    assert doc['scenario']['duration'] == 5.0 and doc['scenario']['noise']['seed'] == 1
    assert doc['run']['source'] == 'offline' and doc['run']['engine'] == 'numba'
    assert (tmp_path / 'trajectory.npz').exists()
    assert not list(tmp_path.glob('*.png'))
    assert 'offline run (numba):' in capsys.readouterr().out


def test_offline_main_engine_python_writes_the_same_metrics(tmp_path, capsys):
    fast_dir, python_dir = tmp_path / 'numba', tmp_path / 'python'
    assert offline.main(['--out', str(fast_dir), '--duration', '5', '--no-figures']) == 0
    assert offline.main(['--out', str(python_dir), '--duration', '5', '--no-figures', '--engine', 'python']) == 0
    fast = json.loads((fast_dir / 'metrics.json').read_text(encoding='utf-8'))
    python = json.loads((python_dir / 'metrics.json').read_text(encoding='utf-8'))
    assert python['run']['engine'] == 'python'
    assert python['metrics'].keys() == fast['metrics'].keys()
    for group, names in (('axes', ('roll', 'pitch', 'yaw')), ('servos', ('delta_lon', 'delta_lat', 'delta_ped'))):
        for name in names:
            for key, value in python['metrics'][group][name].items():
                assert fast['metrics'][group][name][key] == pytest.approx(value, rel=1e-6), (group, name, key)
    assert 'offline run (python):' in capsys.readouterr().out


def test_offline_main_prints_its_report_to_sys_stdout(tmp_path, capsys):
    # Everything the command prints should follow sys.stdout (capsys, contextlib.redirect_stdout). The
    # summary is written by run_outputs.report, whose `stream=sys.stdout` default is bound at import.
    assert offline.main(['--out', str(tmp_path), '--duration', '1', '--no-figures']) == 0
    out = capsys.readouterr().out
    assert 'offline run (numba):' in out
    assert 'RMS |e1|' in out and 'peak |delta|' in out


def test_offline_main_bad_override_exits_2_with_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        offline.main(['--out', str(tmp_path), '--control-rate', '-5', '--no-figures'])
    assert info.value.code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith('error: ')
    assert 'control_rate' in lines[0] and '-5' in lines[0]
    assert 'Traceback' not in err
    assert not (tmp_path / 'metrics.json').exists()


def test_offline_main_bad_argument_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        offline.main(['--out', str(tmp_path), '--variant', 'lqr'])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1].startswith('error: ')
    assert 'lqr' in err


def test_offline_main_writes_the_three_figures(tmp_path):
    assert offline.main(['--out', str(tmp_path), '--duration', '5']) == 0
    for name in ('fig1_tracking.png', 'fig2_error.png', 'fig3_servo.png'):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 10_000, name


def test_output_folders_name_the_law_or_the_rise_variant():
    from heli_offline.run_outputs import default_out_dir
    assert default_out_dir('offline', load_scenario('paper')).name == 'offline-paper-rise-500Hz'
    assert default_out_dir('offline', load_scenario('paper', {'controller.variant': 'pid'})).name == \
        'offline-paper-pid-500Hz'
    assert default_out_dir('ros2-lockstep', load_scenario('paper', {'controller.law': 'super_twisting'})).name == \
        'ros2-lockstep-paper-super_twisting-500Hz'
