"""Fixed-step integration of the helicopter model with a zero-order-held servo input. No ROS import.

The state is x = [phi, theta, psi, phi_dot, theta_dot, psi_dot]. One `step` advances it by h with
classical RK4; the servo command is held constant over the step (what a servo does between two control
ticks), the disturbance f_d(t) is evaluated at each stage time.

With `actuators` (a heli_sim.actuators.ActuatorSpec) the command passes through the servo model first: once
per step the servos are updated with it, and the step is integrated with their positions held
(heli_sim.actuators). Without (None, the default) the command itself is held: the operations of the plant
without servo dynamics, unchanged.
"""

import math

import numpy as np

from heli_sim.actuators import Actuators


class Plant:
    def __init__(self, model, disturbance, physics_rate=1000.0, initial_state=None, actuators=None):
        if not (math.isfinite(physics_rate) and physics_rate > 0):
            raise ValueError(f'physics_rate: expected a positive finite rate in Hz, got {physics_rate!r}')
        self.model = model
        self.disturbance = disturbance
        self.physics_rate = float(physics_rate)
        self.h = 1.0 / self.physics_rate
        self.initial_state = tuple(np.zeros(6) if initial_state is None else
                                   np.asarray(initial_state, dtype=float).reshape(6))
        # The servo model (None: ideal actuators, the command applied as it is).
        self.servos = None if actuators is None else Actuators(actuators, self.h)
        self.reset()

    def reset(self):
        self.x = tuple(float(v) for v in self.initial_state)
        self.tick = 0
        if self.servos is not None:
            self.servos.reset()

    @property
    def t(self):
        # Time from the tick count, not by summing h: no drift over long runs.
        return self.tick * self.h

    @property
    def eta(self):
        return np.array(self.x[:3])

    @property
    def eta_dot(self):
        return np.array(self.x[3:])

    def _f(self, x, t, d):
        fd = self.disturbance(t)
        a = self.model.acceleration(x[0], x[1], x[2], x[3], x[4], x[5], d[0], d[1], d[2], fd[0], fd[1], fd[2])
        return (x[3], x[4], x[5], a[0], a[1], a[2])

    def step(self, delta):
        """Advance one physics step of h seconds with the servo command `delta` held."""
        d = (float(delta[0]), float(delta[1]), float(delta[2]))
        if self.servos is not None:
            d = self.servos.update(d)
        h = self.h
        t = self.t
        x = self.x
        k1 = self._f(x, t, d)
        k2 = self._f(tuple(x[i] + 0.5 * h * k1[i] for i in range(6)), t + 0.5 * h, d)
        k3 = self._f(tuple(x[i] + 0.5 * h * k2[i] for i in range(6)), t + 0.5 * h, d)
        k4 = self._f(tuple(x[i] + h * k3[i] for i in range(6)), t + h, d)
        self.x = tuple(x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(6))
        self.tick += 1
        return self.x

    def advance(self, delta, steps, attitude_limit):
        """`steps` physics steps with `delta` held, stopping after the first one whose state has an angle
        not within +-attitude_limit or a rate that is not finite (a NaN angle fails the comparison). True
        if every step stayed within; the state and time are then those of the last step taken."""
        isfinite = math.isfinite
        for _ in range(steps):
            x = self.step(delta)
            if not (abs(x[0]) < attitude_limit and abs(x[1]) < attitude_limit and abs(x[2]) < attitude_limit
                    and isfinite(x[3]) and isfinite(x[4]) and isfinite(x[5])):
                return False
        return True

    def is_finite(self):
        return all(math.isfinite(v) for v in self.x)
