"""The pose's rotation is the model's: R(eta) of heli_runtime.attitude_pose is the rotation whose rates the
model's eq. (4) describes, i.e. its body angular velocity (R^T dR/dt, body to world) is
S_h^-1(eta) eta_dot with heli_sim.models.paper.model's S_h^-1 (docs/model.md, "Plant")."""

import random

import numpy as np

from heli_runtime.attitude_pose import euler_to_quaternion, rotation_matrix

from heli_sim.models.paper.model import HelicopterModel


def _r(eta):
    return np.array(rotation_matrix(euler_to_quaternion(eta)))


def test_body_rates_of_the_pose_rotation_are_the_models():
    rng = random.Random(3)
    h = 1e-6
    for _ in range(200):
        eta = np.array([rng.uniform(-3.0, 3.0), rng.uniform(-1.4, 1.4), rng.uniform(-3.0, 3.0)])
        eta_dot = np.array([rng.uniform(-2.0, 2.0) for _ in range(3)])
        r_dot = (_r(eta + h * eta_dot) - _r(eta - h * eta_dot)) / (2.0 * h)   # central difference along eta(t)
        omega_hat = _r(eta).T @ r_dot
        np.testing.assert_allclose(omega_hat, -omega_hat.T, atol=1e-8)        # skew-symmetric
        omega = np.array([omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0]])
        np.testing.assert_allclose(omega, HelicopterModel.s_h_inverse(eta) @ eta_dot, rtol=0, atol=1e-8,
                                   err_msg=str((eta, eta_dot)))
