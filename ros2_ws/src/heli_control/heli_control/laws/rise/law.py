"""The RISE-type attitude law on the actual servo inputs (paper eqs. 14-17, 24, 25; docs/model.md, "Controller").

    e1 = eta_r - eta,   e2 = e1_dot + e1
    delta = D K [ e2(t) - e2(t0) + alpha int_t0^t e2 ] + D Pi,   Pi_dot = beta Sgn(e2),  Pi(t0) = 0

Discrete form at control period Tc (forward Euler), evaluated once per control tick k:

    delta_k = D K (e2_k - e2_0 + alpha I_k) + D Pi_k;   I_(k+1) = I_k + e2_k Tc;   Pi_(k+1) = Pi_k + beta sgn(e2_k) Tc

Anti-windup (gain `windup_limit` L, per axis, 0: off, the default): with w_k = D (K (alpha I_k - e2_0) + Pi_k),
the integrators' part of the command (delta_k = D K e2_k + w_k), on an axis with L > 0 where |w_k| > L and
w_k D e2_k > 0 (the integrators already ask for more than the servo's travel and their update would ask for
more still), I and Pi hold: I_(k+1) = I_k, Pi_(k+1) = Pi_k (conditional integration).

The law needs the measured eta, eta_dot and the reference eta_r, eta_r_dot only; D (the sign matrix of the
SDU decomposition of the input gain) is its only model knowledge. No ROS import: nodes and the offline
simulation feed this class.
"""

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from heli_runtime.param_schema import declared, load_declarations

from heli_control.laws.law import GainError, checked_gain

AXES = ('roll', 'pitch', 'yaw')
GAIN_NAMES = ('k', 'beta', 'alpha', 'd', 'windup_limit')


PARAMETERS = Path(__file__).resolve().parent / 'parameters.yaml'


@cache
def declarations():
    """The law's gain declarations (parameters.yaml beside this file)."""
    return load_declarations(PARAMETERS, 'heli_control')


@cache
def gain_rules():
    """The rule of each gain: K_i > 0; beta_i >= 0 (0 switches the RISE term off: the PID of the same linear
    gains, kept for comparison); alpha_i >= 1/2 (condition (44) of the paper), from the law's declarations
    (laws/rise/parameters.yaml); windup_limit_i >= 0 (the anti-windup travel, 0: off); D_i +1 or -1, the
    controller node's `d`, shared by every law. Written there only: the node's parameters, a scenario's
    controller section and the gains built in code are all checked by them."""
    rules = {name: declarations()[name] for name in GAIN_NAMES if name != 'd'}
    rules['d'] = declared('heli_control', 'rise_controller')['d']
    return rules


def _checked(name, value):
    """`value` as a read-only array of 3 floats obeying the gain's rule; GainError otherwise."""
    return checked_gain(gain_rules(), name, value)


@dataclass(frozen=True)
class RiseGains:
    """Diagonal gains K, beta, alpha, the sign matrix D (diagonal entries) and the anti-windup travel limit
    (`windup_limit`, 0: off), each obeying its rule (gain_rules)."""

    k: np.ndarray
    beta: np.ndarray
    alpha: np.ndarray
    d: np.ndarray
    windup_limit: np.ndarray = None

    @classmethod
    def create(cls, k, beta, alpha, d, windup_limit=None):
        """`windup_limit` None: the declared default (off)."""
        if windup_limit is None:
            windup_limit = gain_rules()['windup_limit'].default
        return cls(k=_checked('k', k), beta=_checked('beta', beta), alpha=_checked('alpha', alpha),
                   d=_checked('d', d), windup_limit=_checked('windup_limit', windup_limit))

    @classmethod
    def published(cls, d=None):
        """The paper's gains, alpha = I, K = diag(2.8, 1.3, 4.75), beta = diag(3.6, 1.5, 4.2), and
        D = diag(1, -1, -1): the rise_controller node's declared defaults
        (config/parameters/rise_controller.yaml), written there only."""
        g = {name: rule.default for name, rule in gain_rules().items()}
        return cls.create(k=g['k'], beta=g['beta'], alpha=g['alpha'], d=g['d'] if d is None else d,
                          windup_limit=g['windup_limit'])

    @property
    def anti_windup(self):
        """True when anti-windup is on for some axis (windup_limit > 0)."""
        return self.windup_limit is not None and bool(np.any(self.windup_limit > 0.0))

    def replace(self, **changes):
        values = {'k': self.k, 'beta': self.beta, 'alpha': self.alpha, 'd': self.d, 'windup_limit': self.windup_limit}
        values.update(changes)
        return RiseGains.create(**values)

    def describe(self):
        return {'k': self.k.tolist(), 'beta': self.beta.tolist(), 'alpha': self.alpha.tolist(),
                'd': self.d.tolist(), 'windup_limit': self.windup_limit.tolist()}


@dataclass
class RiseStep:
    """What one control tick computed (the controller's internal state after that tick's output)."""

    tick: int
    t: float
    t0: float
    e1: np.ndarray
    e2: np.ndarray
    e2_initial: np.ndarray
    integral_e2: np.ndarray   # I_k, the integral used in this tick's output
    pi: np.ndarray            # Pi_k, used in this tick's output
    delta: np.ndarray
    gains: RiseGains


class RiseController:
    """Discrete RISE/SDU law. `step` is called once per control tick with fresh measurements.

    Bumpless transfer: the law never steps the servos by itself.

    - `set_gains(gains)`: the new gains take effect together at the next tick. At that tick the command
      the old gains give is computed first, and Pi is re-initialised so that the new gains give the same
      command: `Pi' = D' delta_old - K' (e2 - e2(t0) + alpha' I)` (D' = D'^-1, its entries being +-1).
      From there on the new gains act on the error as usual (the integrators keep their meaning).
    - `reset(hold)`: the next tick is the new t0; e2(t0) and the integral of e2 restart from there and
      `Pi(t0) = D hold`, so that the first command equals `hold` (the command in force at the servos:
      the failsafe's, the last active one, ...). `hold` zero (the default) is the paper's Pi(t0) = 0.
    """

    def __init__(self, gains: RiseGains, period: float):
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise GainError(f'control period: must be a positive finite number of seconds, got {period!r}')
        self.period = float(period)
        self.gains = gains
        self._next_gains = None
        self._last = None               # the newest tick's RiseStep, for internals()
        self.reset()

    def set_gains(self, gains: RiseGains):
        """New gains from the next tick on, without a step of the command at that tick."""
        self._next_gains = gains

    def reset(self, hold=None):
        """t0 at the next tick, whose command will equal `hold` (servo units; None: zero)."""
        if self._next_gains is not None:
            self.gains, self._next_gains = self._next_gains, None
        hold = np.zeros(3) if hold is None else np.asarray(hold, dtype=float).reshape(3)
        if not np.all(np.isfinite(hold)):
            raise ValueError(f'reset hold command: expected 3 finite servo values, got {hold.tolist()!r}')
        self.tick = 0
        self.t0 = None
        self._e2_initial = np.zeros(3)
        self._integral = np.zeros(3)
        self._pi = self.gains.d * hold

    @property
    def active_since(self):
        return self.t0

    def step(self, t, eta, eta_dot, eta_r, eta_r_dot) -> RiseStep:
        g = self.gains
        e1 = np.asarray(eta_r, float) - np.asarray(eta, float)
        e2 = (np.asarray(eta_r_dot, float) - np.asarray(eta_dot, float)) + e1
        if self.t0 is None:
            self.t0 = float(t)
            self._e2_initial = e2.copy()
        integral = self._integral
        if self._next_gains is not None:
            # Bumpless gain change: Pi takes the value for which the new gains give this tick the
            # command the old ones give.
            held = g.d * (g.k * (e2 - self._e2_initial + g.alpha * integral)) + g.d * self._pi
            g, self._next_gains = self._next_gains, None
            self.gains = g
            self._pi = g.d * held - g.k * (e2 - self._e2_initial + g.alpha * integral)
        pi = self._pi
        delta = g.d * (g.k * (e2 - self._e2_initial + g.alpha * integral)) + g.d * pi
        out = RiseStep(tick=self.tick, t=float(t), t0=self.t0, e1=e1, e2=e2, e2_initial=self._e2_initial,
                       integral_e2=integral, pi=pi, delta=delta, gains=g)
        # Forward Euler updates for the next tick (new arrays: `out` keeps this tick's values).
        self._integral = integral + e2 * self.period
        self._pi = pi + g.beta * np.sign(e2) * self.period
        if g.anti_windup:
            # Conditional integration: hold both integrators where their part of the command is beyond the
            # travel and their update would drive it further out.
            limit = g.windup_limit
            part = g.d * (g.k * (g.alpha * integral - self._e2_initial)) + g.d * pi
            held = (limit > 0.0) & (np.abs(part) > limit) & (part * g.d * e2 > 0.0)
            self._integral = np.where(held, integral, self._integral)
            self._pi = np.where(held, pi, self._pi)
        self.tick += 1
        return out

    def advance(self, t, eta, eta_dot, eta_r, eta_r_dot):
        """One tick, as `step`, for a caller that needs the command only (the controller node, once per
        tick): returns delta as a tuple of 3 floats. The tick's other values are read with `internals()`."""
        self._last = self.step(t, eta, eta_dot, eta_r, eta_r_dot)
        return tuple(self._last.delta.tolist())

    def internals(self):
        """{name: array of 3} of the newest tick (e1, e2, e2_initial, integral_e2, pi, delta), as in its
        RiseStep: arrays that a later tick may overwrite (copy what is kept)."""
        s = self._last
        return {'e1': s.e1, 'e2': s.e2, 'e2_initial': s.e2_initial, 'integral_e2': s.integral_e2, 'pi': s.pi,
                'delta': s.delta}
