"""The paper's attitude dynamics, the Python reference (paper eqs. 1, 3, 6, 8; docs/model.md, "Plant").

    eta_ddot = M(eta)^-1 [ S_h(eta)^-T (A C_delta delta + B) - C(eta, eta_dot) eta_dot - G(eta) - f_d(t) ]

`HelicopterModel` holds the constants and the modelling choices of one constant set (a YAML file of this
folder: default.yaml, paper_literal.yaml, or a user's file given by path). It offers the matrices as numpy
arrays (for analysis and tests) and a scalar fast path `acceleration()` used by the integrator, which runs
4000 times per simulated second and so avoids numpy's per-call overhead. Its compiled twin is `rhs` in
compiled.py beside this file. Constant sets are found and read by heli_sim.models.registry (`load_model`).
No ROS import.
"""

import dataclasses
import itertools
import math
from dataclasses import dataclass, fields

import numpy as np

from heli_runtime.config_schema import ConfigError, Section

# Modelling choices (docs/model.md, "Errata of the paper and the project's choices"); the first value is the
# project's reading, the others the paper's print.
ROTOR_SPEED_SOURCES = ('constant', 'yaw_rate')
A33_FORMS = ('c15', 'c15_rotor_speed_squared')
M22_FORMS = ('cos_squared', 'cos')
C_DELTA_FORMS = ('derived', 'printed')


@dataclass(frozen=True)
class ModelParameters:
    c0: float
    c1: float
    c2: float
    c3: float
    c4: float
    c5: float
    c6: float
    c7: float
    c8: float
    c9: float
    c10: float
    c11: float
    c12: float
    c13: float
    c14: float
    c15: float
    A_lon: float
    A_b: float
    B_a: float
    B_lat: float
    K_ped: float
    # Printed by the paper but entering no equation; kept so that a model file can carry them.
    A_lat: float
    B_lon: float
    # Main-rotor speed W, rad/s (the symbol the paper prints as psi_dot inside A and B).
    rotor_speed: float
    rotor_speed_source: str
    a33: str
    m22: str
    c_delta: str
    name: str = 'unnamed'


_NUMERIC = [f.name for f in fields(ModelParameters)
            if f.name not in ('rotor_speed_source', 'a33', 'm22', 'c_delta', 'name')]


def parameters_from_mapping(data, where='model'):
    """Validate a model mapping (as read from YAML); every key is required, unknown keys refused.

    Errors are prefixed with `where` (the model file), so that a bad model named by a scenario sends the
    user to the model file, not to the scenario.
    """
    try:
        return _parameters(Section(data, ''))
    except ConfigError as exc:
        raise ConfigError(f'{where}: {exc}') from None


def _parameters(section):
    values = {key: section.number(key) for key in _NUMERIC}
    if values['rotor_speed'] < 0.0:
        raise ConfigError(f"key 'rotor_speed': must be >= 0, got {values['rotor_speed']!r}")
    values['rotor_speed_source'] = section.choice('rotor_speed_source', ROTOR_SPEED_SOURCES)
    values['a33'] = section.choice('a33', A33_FORMS)
    values['m22'] = section.choice('m22', M22_FORMS)
    values['c_delta'] = section.choice('c_delta', C_DELTA_FORMS)
    values['name'] = section.string('name', 'unnamed')
    section.finish()
    return ModelParameters(**values)


def every_choice(parameters):
    """`parameters` (ModelParameters) once for each combination of the four modelling choices above, in a
    fixed order: 16 variants that differ only where the paper's print and the project's reading differ."""
    for source, a33, m22, c_delta in itertools.product(ROTOR_SPEED_SOURCES, A33_FORMS, M22_FORMS, C_DELTA_FORMS):
        yield dataclasses.replace(parameters, rotor_speed_source=source, a33=a33, m22=m22, c_delta=c_delta)


MODEL_KEYS = tuple(f.name for f in fields(ModelParameters) if f.name != 'name')


class HelicopterModel:
    """The plant of docs/model.md ("Plant") for one set of parameters."""

    dynamics = 'paper'      # the registered model (heli_sim.models.registry) this class is the reference of

    def __init__(self, params: ModelParameters):
        self.p = params
        p = params
        den = 1.0 + p.A_b * p.B_a
        if p.c_delta == 'derived':
            # Solving eq. (5) for (a, b): the spec's reading of eq. (7).
            rows = [[-p.A_lon, p.A_b * p.B_lat, 0.0],
                    [p.B_a * p.A_lon, p.B_lat, 0.0],
                    [0.0, 0.0, p.K_ped * den]]
        else:
            # Eq. (7) as printed: row 2 swapped; the dropped entry of row 3 read as the zero it must be.
            rows = [[-p.A_lon, p.A_b * p.B_lat, 0.0],
                    [p.B_lat, p.B_a * p.A_lon, 0.0],
                    [0.0, 0.0, p.K_ped * den]]
        self.c_delta = np.array(rows) / den
        self._cd = [list(map(float, r)) for r in self.c_delta]

    @property
    def name(self):
        return self.p.name

    # ----- matrices (numpy), for analysis and tests -----

    def rotor_speed(self, eta_dot):
        return float(eta_dot[2]) if self.p.rotor_speed_source == 'yaw_rate' else self.p.rotor_speed

    def inertia(self, eta):
        p = self.p
        c = math.cos(p.c3 * eta[2])
        m22 = p.c1 + p.c2 * (c * c if p.m22 == 'cos_squared' else c)
        return np.array([[p.c0, 0.0, 0.0], [0.0, m22, p.c4], [0.0, p.c4, p.c5]])

    def coriolis(self, eta, eta_dot):
        p = self.p
        s = p.c6 * math.sin(2.0 * p.c3 * eta[2])
        return np.array([[0.0, 0.0, 0.0],
                         [0.0, s * eta_dot[2], s * eta_dot[1]],
                         [0.0, -s * eta_dot[1], 0.0]])

    def gravity(self, eta):
        return np.array([self.p.c7 * math.cos(eta[0]), 0.0, 0.0])

    @staticmethod
    def s_h_inverse(eta):
        """Inverse of the rate transformation of eq. (4)."""
        sp, cp = math.sin(eta[0]), math.cos(eta[0])
        st, ct = math.sin(eta[1]), math.cos(eta[1])
        return np.array([[1.0, 0.0, -st], [0.0, cp, sp * ct], [0.0, -sp, cp * ct]])

    def rotor_matrices(self, eta_dot):
        """A and B of eq. (3)/(6) at the rotor speed in use."""
        p = self.p
        w = self.rotor_speed(eta_dot)
        a33 = p.c15 if p.a33 == 'c15' else p.c15 * w * w
        a = np.array([[p.c8 * w * w, 0.0, 0.0],
                      [0.0, p.c11 * w * w, 0.0],
                      [p.c12 * w + p.c13, 0.0, a33]])
        b = np.array([p.c9 * w + p.c10, 0.0, p.c14 * w * w + p.c15])
        return a, b

    def input_gain(self, eta, eta_dot=(0.0, 0.0, 0.0)):
        """g = M^-1 S_h^-T A C_delta (eq. 10)."""
        a, _ = self.rotor_matrices(eta_dot)
        return np.linalg.solve(self.inertia(eta), self.s_h_inverse(eta).T @ a @ self.c_delta)

    def drift(self, eta, eta_dot, f_d):
        """h = M^-1 (S_h^-T B - C eta_dot - G - f_d) (eq. 9)."""
        _, b = self.rotor_matrices(eta_dot)
        eta_dot = np.asarray(eta_dot, dtype=float)
        rhs = self.s_h_inverse(eta).T @ b - self.coriolis(eta, eta_dot) @ eta_dot \
            - self.gravity(eta) - np.asarray(f_d, dtype=float)
        return np.linalg.solve(self.inertia(eta), rhs)

    def acceleration_np(self, eta, eta_dot, delta, f_d):
        """eta_ddot = h + g delta (eq. 8), with numpy; the reference for the scalar fast path."""
        return self.drift(eta, eta_dot, f_d) + self.input_gain(eta, eta_dot) @ np.asarray(delta, float)

    def trim_command(self, eta=(0.0, 0.0, 0.0), f_d=(0.0, 0.0, 0.0)):
        """The servo command that holds the attitude `eta` at rest against the constant torque `f_d`:
        S_h^-T (A C_delta delta + B) = G + f_d, so delta = (A C_delta)^-1 (S_h^T (G + f_d) - B).

        A failsafe that commands servo centre (zero) lets this model's constant torques (G, B) turn the
        helicopter over within a second; the trim is the servo position a user may give instead."""
        zero = (0.0, 0.0, 0.0)
        a, b = self.rotor_matrices(zero)
        s_h_inverse_t = self.s_h_inverse(eta).T
        torque = self.gravity(eta) + np.asarray(f_d, dtype=float)
        return np.linalg.solve(a @ self.c_delta, np.linalg.solve(s_h_inverse_t, torque) - b)

    # ----- scalar fast path -----

    def acceleration(self, phi, theta, psi, dphi, dtheta, dpsi, d_lon, d_lat, d_ped, f1, f2, f3):
        """eta_ddot as three floats; identical in value to `acceleration_np`."""
        p = self.p
        cd = self._cd
        w = dpsi if p.rotor_speed_source == 'yaw_rate' else p.rotor_speed
        w2 = w * w
        # Flapping angles and tail thrust, v_c = C_delta delta.
        v1 = cd[0][0] * d_lon + cd[0][1] * d_lat
        v2 = cd[1][0] * d_lon + cd[1][1] * d_lat
        v3 = cd[2][2] * d_ped
        a33 = p.c15 if p.a33 == 'c15' else p.c15 * w2
        # Body torques A v_c + B.
        u1 = p.c8 * w2 * v1 + p.c9 * w + p.c10
        u2 = p.c11 * w2 * v2
        u3 = (p.c12 * w + p.c13) * v1 + a33 * v3 + p.c14 * w2 + p.c15
        sp, cp = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        # S_h^-T u: the transpose of [[1, 0, -st], [0, cp, sp ct], [0, -sp, cp ct]].
        t1 = u1
        t2 = cp * u2 - sp * u3
        t3 = -st * u1 + sp * ct * u2 + cp * ct * u3
        c3psi = math.cos(p.c3 * psi)
        s = p.c6 * math.sin(2.0 * p.c3 * psi)
        m22 = p.c1 + p.c2 * (c3psi * c3psi if p.m22 == 'cos_squared' else c3psi)
        r1 = t1 - p.c7 * cp - f1
        r2 = t2 - (s * dpsi * dtheta + s * dtheta * dpsi) - f2
        r3 = t3 + s * dtheta * dtheta - f3
        # M = [[c0, 0, 0], [0, m22, c4], [0, c4, c5]]: the roll axis decouples; invert the 2x2 block.
        det = m22 * p.c5 - p.c4 * p.c4
        return (r1 / p.c0,
                (p.c5 * r2 - p.c4 * r3) / det,
                (m22 * r3 - p.c4 * r2) / det)
