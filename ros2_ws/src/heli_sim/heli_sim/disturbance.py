"""External disturbance torque f_d(t) of the paper's eq. (51), in N m (docs/model.md, "Plant").

    f_d(t) = [d11 + d12 sin(10 t), d21 + d22 sin(10 t), d31 + d32 sin(10 t)]

The six coefficients are drawn uniformly from (0, 1] with a recorded seed, or given explicitly.
No ROS import.
"""

import math

import numpy as np


class Disturbance:
    def __init__(self, coefficients, frequency=10.0, seed=None):
        coefficients = np.asarray(coefficients, dtype=float)
        if coefficients.shape != (3, 2):
            raise ValueError(f'disturbance coefficients: expected a 3x2 array, got shape {coefficients.shape}')
        if not np.all(np.isfinite(coefficients)):
            raise ValueError(f'disturbance coefficients: non-finite value in {coefficients.tolist()}')
        self.coefficients = coefficients
        self.frequency = float(frequency)
        self.seed = seed
        self._c = [tuple(map(float, row)) for row in coefficients]

    @classmethod
    def from_seed(cls, seed, frequency=10.0):
        rng = np.random.default_rng(seed)
        # Generator.random() draws from [0, 1); 1 - x lies in (0, 1], the interval the paper gives.
        return cls(1.0 - rng.random((3, 2)), frequency=frequency, seed=seed)

    @classmethod
    def none(cls):
        return cls(np.zeros((3, 2)))

    def __call__(self, t):
        s = math.sin(self.frequency * t)
        c = self._c
        return (c[0][0] + c[0][1] * s, c[1][0] + c[1][1] * s, c[2][0] + c[2][1] * s)

    def describe(self):
        return {'seed': self.seed, 'frequency': self.frequency, 'coefficients': self.coefficients.tolist()}


def disturbance_from_parameters(coefficients, seed, frequency):
    """The disturbance of plant_simulator's parameters: six `coefficients` (d11, d12, d21, ... row by row)
    rule, and `seed` names them only when they are its draw; one coefficient (`[0.0]`) means the draw of
    `seed`, or none when `seed` < 0. The one builder of the disturbance, for the node and for a scenario."""
    coefficients = list(coefficients)
    if len(coefficients) == 6:
        drawn = seed >= 0 and Disturbance.from_seed(seed).coefficients.reshape(-1).tolist() == coefficients
        return Disturbance([coefficients[0:2], coefficients[2:4], coefficients[4:6]], frequency,
                           seed=seed if drawn else None)
    if len(coefficients) == 1 and seed >= 0:
        return Disturbance.from_seed(seed, frequency)
    if len(coefficients) == 1:
        return Disturbance.none()
    raise ValueError(f'parameter disturbance_coefficients: expected 6 values (or [0.0]), got {coefficients!r}')
