"""Figures of merit of a run (metrics.py) and the Trajectory container they read (trajectory.py)."""

import json
import math

import numpy as np
import pytest

from heli_offline.metrics import compute_metrics, summary_lines, write_metrics
from heli_offline.trajectory import Trajectory


def _traj(n=101, rate=10.0, divergence_time=None):
    """t = 0 .. 10 s; e1 (rad) on roll = 0.01 before t = 5 and alternating +-0.02 after; pitch 0; yaw ramp."""
    t = np.arange(n) / rate
    eta_r = np.zeros((n, 3))
    eta = np.zeros((n, 3))
    e_roll = np.where(t < 5.0, 0.01, 0.02 * (-1.0) ** np.arange(n))
    eta_r[:, 0] = e_roll
    eta[:, 2] = -t * 0.001          # e1_yaw = 0.001 t
    delta = np.stack([np.sin(t), -2.0 * np.cos(t), 0.1 * t], axis=1)
    return Trajectory(t=t, eta=eta, eta_dot=np.zeros((n, 3)), eta_r=eta_r, delta=delta,
                      divergence_time=divergence_time)


def test_metrics_values():
    traj = _traj()
    m = compute_metrics(traj, window=4.0)
    assert m['window_s'] == 4.0 and m['window_start_s'] == 6.0
    assert m['samples'] == 101 and m['simulated_s'] == 10.0
    assert m['diverged'] is False and m['divergence_time_s'] is None
    # Window t in [6, 10]: 41 samples; roll e1 = +-0.02 rad.
    assert m['axes']['roll']['rms_e1_deg'] == pytest.approx(math.degrees(0.02), rel=1e-12)
    assert m['axes']['roll']['max_abs_e1_deg'] == pytest.approx(math.degrees(0.02), rel=1e-12)
    assert m['axes']['pitch'] == {'rms_e1_deg': 0.0, 'max_abs_e1_deg': 0.0}
    t = np.arange(60, 101) / 10.0
    assert m['axes']['yaw']['rms_e1_deg'] == pytest.approx(math.degrees(0.001) * math.sqrt(np.mean(t ** 2)),
                                                           rel=1e-12)
    assert m['axes']['yaw']['max_abs_e1_deg'] == pytest.approx(math.degrees(0.01), rel=1e-12)
    # Servo peaks over the whole run.
    all_t = np.arange(101) / 10.0
    assert m['servos']['delta_lon']['peak_abs'] == pytest.approx(np.max(np.abs(np.sin(all_t))), rel=1e-15)
    assert m['servos']['delta_lat']['peak_abs'] == pytest.approx(2.0, rel=1e-15)
    assert m['servos']['delta_ped']['peak_abs'] == pytest.approx(1.0, rel=1e-15)
    # Servo RMS over the window t in [6, 10].
    assert m['servos']['delta_lon']['rms'] == pytest.approx(math.sqrt(np.mean(np.sin(t) ** 2)), rel=1e-12)
    assert m['servos']['delta_lat']['rms'] == pytest.approx(2.0 * math.sqrt(np.mean(np.cos(t) ** 2)), rel=1e-12)
    assert m['servos']['delta_ped']['rms'] == pytest.approx(0.1 * math.sqrt(np.mean(t ** 2)), rel=1e-12)


def test_window_covers_the_whole_run_when_longer():
    traj = _traj()
    m = compute_metrics(traj, window=100.0)
    e_roll = np.degrees(traj.e1[:, 0])
    assert m['axes']['roll']['rms_e1_deg'] == pytest.approx(math.sqrt(np.mean(e_roll ** 2)), rel=1e-12)


def test_metrics_of_a_diverged_run_are_json_ready():
    traj = _traj(divergence_time=3.25)
    traj.eta[-1, 1] = np.nan
    traj.delta[-1, 2] = np.inf
    m = compute_metrics(traj, window=4.0)
    assert m['diverged'] is True and m['divergence_time_s'] == 3.25
    assert m['axes']['pitch']['rms_e1_deg'] is None
    assert m['axes']['pitch']['max_abs_e1_deg'] is None
    assert m['servos']['delta_ped']['peak_abs'] is None
    assert m['servos']['delta_ped']['rms'] is None
    assert m['servos']['delta_lon']['rms'] is not None
    json.dumps(m, allow_nan=False)
    lines = summary_lines(m)
    assert lines[0] == 'DIVERGED at t = 3.250 s'
    assert any('pitch' in line and 'n/a' in line for line in lines)
    assert 'delta_ped n/a' in lines[-1] and 'delta_ped n/a' in lines[-2]


def test_empty_trajectory_is_refused():
    empty = Trajectory(t=np.zeros(0), eta=np.zeros((0, 3)), eta_dot=np.zeros((0, 3)), eta_r=np.zeros((0, 3)),
                       delta=np.zeros((0, 3)))
    with pytest.raises(ValueError, match='no samples'):
        compute_metrics(empty)


def test_summary_lines():
    m = compute_metrics(_traj(), window=4.0)
    lines = summary_lines(m)
    assert lines[0] == 'steady state over the last 4 s of 10.000 s:'
    assert lines[1].split()[0] == 'roll' and f"{math.degrees(0.02):.5f}" in lines[1]
    assert lines[-1].startswith('  peak |delta|: delta_lon ')
    assert lines[-2].startswith('  RMS delta over the window: delta_lon ')


def test_write_metrics(tmp_path):
    m = compute_metrics(_traj(), window=4.0)
    path = tmp_path / 'metrics.json'
    doc = write_metrics(path, m, {'name': 'x', 'vector': np.array([1.0, 2.0]), 'n': np.int64(3),
                                  'f': np.float32(0.5)}, extra={'run': {'source': 'test'}})
    loaded = json.loads(path.read_text(encoding='utf-8'))
    assert loaded['metrics'] == m
    assert loaded['scenario'] == {'name': 'x', 'vector': [1.0, 2.0], 'n': 3, 'f': 0.5}
    assert loaded['run'] == {'source': 'test'}
    assert doc['metrics'] is m
    assert path.read_text(encoding='utf-8').endswith('\n')


def test_write_metrics_refuses_unknown_objects(tmp_path):
    with pytest.raises(TypeError, match='not JSON serialisable'):
        write_metrics(tmp_path / 'm.json', {'a': object()})


# ----- Trajectory -----

def test_trajectory_window_and_e1():
    traj = _traj()
    np.testing.assert_array_equal(traj.e1, traj.eta_r - traj.eta)
    part = traj.window(2.0, 3.0)
    np.testing.assert_allclose(part.t, [2.0, 2.1, 2.2, 2.3, 2.4, 2.5, 2.6, 2.7, 2.8, 2.9, 3.0], rtol=1e-15)
    assert part.eta.shape == (11, 3) and part.eta_measured is None
    assert len(traj.window(start=9.95).t) == 1
    assert len(traj.window(end=0.0).t) == 1
    assert len(traj.window().t) == 101


def test_trajectory_npz_round_trip(tmp_path):
    traj = _traj(divergence_time=1.5)
    traj.eta_measured = traj.eta + 1.0
    traj.eta_dot_measured = traj.eta_dot - 1.0
    path = tmp_path / 'traj.npz'
    traj.save_npz(path)
    back = Trajectory.load_npz(path)
    for name in ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured'):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    assert back.divergence_time == 1.5
    plain = _traj()
    plain.save_npz(tmp_path / 'plain.npz')
    back = Trajectory.load_npz(tmp_path / 'plain.npz')
    assert back.divergence_time is None and back.eta_measured is None
