"""The paper's three figures plot the trajectory they are given: the data of every line is checked against
the trajectory's arrays (in the units asked for), not only that a PNG file exists."""

import matplotlib.figure
import numpy as np
import pytest

from heli_offline.plots import FIGURES, write_figures
from heli_offline.trajectory import Trajectory


def _trajectory(diverged=None):
    rng = np.random.default_rng(5)
    t = np.arange(50) * 0.002
    return Trajectory(t=t, eta=rng.normal(size=(50, 3)) * 0.1, eta_dot=rng.normal(size=(50, 3)),
                      eta_r=rng.normal(size=(50, 3)) * 0.1, delta=rng.normal(size=(50, 3)), divergence_time=diverged)


@pytest.fixture
def drawn(monkeypatch):
    """{file name: [(x, y) of each line, per axes]} of the figures as they are saved."""
    seen = {}

    def capture(fig, path, **kwargs):
        seen[str(path).rsplit('/', 1)[-1]] = [[(line.get_xdata(), line.get_ydata()) for line in ax.get_lines()]
                                              for ax in fig.axes]
    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', capture)
    return seen


@pytest.mark.parametrize('units,scale', [('deg', 180.0 / np.pi), ('rad', 1.0)])
def test_each_figure_plots_the_trajectory(drawn, tmp_path, units, scale):
    traj = _trajectory()
    paths = write_figures(traj, tmp_path, units=units)
    assert [p.rsplit('/', 1)[-1] for p in paths] == list(FIGURES) == sorted(drawn)
    tracking, error, servo = (drawn[name] for name in FIGURES)
    for i in range(3):
        (xr, yr), (xa, ya) = tracking[i]
        np.testing.assert_array_equal(xr, traj.t)
        np.testing.assert_array_equal(yr, traj.eta_r[:, i] * scale)
        np.testing.assert_array_equal(ya, traj.eta[:, i] * scale)
        ((xe, ye),) = error[i]
        np.testing.assert_array_equal(ye, (traj.eta_r[:, i] - traj.eta[:, i]) * scale)
        ((xs, ys),) = servo[i]
        np.testing.assert_array_equal(ys, traj.delta[:, i])     # servo units whatever the angle unit


def test_a_divergence_is_marked_on_every_axes(drawn, tmp_path):
    write_figures(_trajectory(diverged=0.05), tmp_path)
    for name in FIGURES:
        for lines in drawn[name]:
            marker = lines[-1]      # axvline: x = (t_div, t_div)
            assert list(marker[0]) == [0.05, 0.05], name


def test_an_unknown_unit_is_refused(tmp_path):
    with pytest.raises(ValueError, match="units: expected 'deg' or 'rad', got 'grad'"):
        write_figures(_trajectory(), tmp_path, units='grad')
