"""Assertions on run trajectories (heli_offline.trajectory.Trajectory) shared by the lockstep tests."""

import numpy as np

TOL = 1e-9   # lockstep vs offline: attitude and rates (rad, rad/s) and servo command (servo units)


def assert_equals_offline(stack, offline, tol_rad=TOL, tol_delta=TOL):
    """A completed lockstep run equals the offline loop: same ticks, every channel within its tolerance."""
    assert stack.meta['completed'], f'the lockstep run did not complete: {stack.meta}'
    assert len(stack.t) == len(offline.t), (len(stack.t), len(offline.t))
    np.testing.assert_allclose(stack.t, offline.t, rtol=0, atol=1e-12)
    for name in ('eta', 'eta_dot', 'eta_r', 'eta_measured', 'eta_dot_measured'):
        diff = np.max(np.abs(getattr(stack, name) - getattr(offline, name)))
        assert diff <= tol_rad, f'{name}: max |lockstep - offline| = {diff:.3e} > {tol_rad:g}'
    diff = np.max(np.abs(stack.delta - offline.delta))
    assert diff <= tol_delta, f'delta: max |lockstep - offline| = {diff:.3e} > {tol_delta:g}'
