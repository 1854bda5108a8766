"""The failsafe's servo command (`neutral_mode` of the controller). No ROS import.

The law assumes no model, and so does its default failsafe:

- `hold_filtered` (default): a first-order low-pass of the recent active commands, time constant
  `time_constant` seconds: what the servos held on average just before the failure, without the
  high-frequency part the law spent on noise and the disturbance's oscillation. For a helicopter that
  flew trimmed until then, that is its trim, learned from flight. Before any active command it is the
  explicit `trim` values.
- `centre`: servo centre (zeros). For this model not a trim: it turns the helicopter over within about
  half a second.
- `trim`: the explicit values `trim` (for a model whose trim is known, e.g.
  heli_sim.models.paper.model.HelicopterModel.trim_command()).
"""

import math

import numpy as np

MODES = ('hold_filtered', 'centre', 'trim')


class NeutralCommand:
    def __init__(self, mode='hold_filtered', trim=(0.0, 0.0, 0.0), time_constant=0.5):
        if mode not in MODES:
            raise ValueError(f'neutral_mode: expected one of {", ".join(MODES)}, got {mode!r}')
        if not (isinstance(time_constant, (int, float)) and math.isfinite(time_constant) and time_constant > 0):
            raise ValueError(f'neutral_time_constant: expected a positive number of seconds, got {time_constant!r}')
        trim = np.asarray(trim, dtype=float).reshape(-1)
        if trim.shape != (3,) or not np.all(np.isfinite(trim)):
            raise ValueError(f'neutral_command: expected 3 finite servo values, got {trim.tolist()!r}')
        self.mode = mode
        self.trim = trim
        self.time_constant = float(time_constant)
        self.filtered = None
        self._gain_of = (None, None, None)  # (dt, time_constant, 1 - exp(-dt / time_constant))

    def observe(self, command, dt):
        """Feed one active command (3 numbers) that was held `dt` seconds (the control period). Exact
        discretisation of the first-order low-pass: y += (1 - exp(-dt / tau)) (u - y); the first command
        starts it. Once per control tick: element by element on floats, the gain kept while dt and tau stay."""
        f = self.filtered
        if f is None:
            self.filtered = np.array(command, dtype=float).reshape(3)
            return
        last_dt, last_tau, a = self._gain_of
        if dt != last_dt or self.time_constant != last_tau:
            a = 1.0 - math.exp(-dt / self.time_constant)
            self._gain_of = (dt, self.time_constant, a)
        u0, u1, u2 = command
        f0, f1, f2 = f.tolist()
        f[0], f[1], f[2] = f0 + a * (u0 - f0), f1 + a * (u1 - f1), f2 + a * (u2 - f2)

    def value(self):
        """The neutral command now, servo units [delta_lon, delta_lat, delta_ped]."""
        if self.mode == 'centre':
            return np.zeros(3)
        if self.mode == 'trim' or self.filtered is None:
            return self.trim.copy()
        return self.filtered.copy()
