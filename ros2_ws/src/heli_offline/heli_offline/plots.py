"""The paper's figures 1-3 from a Trajectory: tracking, tracking error e1, servo inputs. No ROS import."""

import matplotlib

matplotlib.use('Agg')  # files only: no display on robots, CI or containers
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

AXIS_LABELS = (r'$\phi$ (roll)', r'$\theta$ (pitch)', r'$\psi$ (yaw)')
SERVO_LABELS = (r'$\delta_{lon}$', r'$\delta_{lat}$', r'$\delta_{ped}$')
FIGURES = ('fig1_tracking.png', 'fig2_error.png', 'fig3_servo.png')


def write_figures(traj, out_dir, units='deg', title=None):
    """Write the three PNGs into out_dir; returns their paths. units: 'deg' or 'rad'."""
    if units not in ('deg', 'rad'):
        raise ValueError(f"units: expected 'deg' or 'rad', got {units!r}")
    scale = 180.0 / np.pi if units == 'deg' else 1.0
    suffix = f' [{units}]'
    paths = []
    tag = f' - {title}' if title else ''

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for i, ax in enumerate(axes):
        ax.plot(traj.t, traj.eta_r[:, i] * scale, 'k--', lw=1.2, label='reference')
        ax.plot(traj.t, traj.eta[:, i] * scale, 'C0', lw=1.0, label='actual')
        ax.set_ylabel(AXIS_LABELS[i] + suffix)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='upper right')
    axes[0].set_title('Fig. 1: tracking' + tag)
    paths.append(_finish(fig, axes, out_dir, FIGURES[0], traj))

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for i, ax in enumerate(axes):
        ax.plot(traj.t, traj.e1[:, i] * scale, 'C3', lw=1.0)
        ax.set_ylabel(r'$e_1$ ' + AXIS_LABELS[i] + suffix)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(r'Fig. 2: tracking error $e_1 = \eta_r - \eta$' + tag)
    paths.append(_finish(fig, axes, out_dir, FIGURES[1], traj))

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for i, ax in enumerate(axes):
        ax.plot(traj.t, traj.delta[:, i], 'C2', lw=1.0)
        ax.set_ylabel(SERVO_LABELS[i] + ' [servo units]')
        ax.grid(True, alpha=0.3)
    axes[0].set_title(r'Fig. 3: actual control input $\delta$' + tag)
    paths.append(_finish(fig, axes, out_dir, FIGURES[2], traj))
    return paths


def _finish(fig, axes, out_dir, name, traj):
    axes[-1].set_xlabel('t [s]')
    if traj.divergence_time is not None:
        for ax in axes:
            ax.axvline(traj.divergence_time, color='r', lw=0.8, ls=':')
        axes[-1].annotate(f'diverged at {traj.divergence_time:.3f} s', xy=(0.01, 0.05),
                          xycoords='axes fraction', color='r')
    fig.tight_layout()
    path = f'{out_dir}/{name}'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
