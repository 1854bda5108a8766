"""The generalised super-twisting law on the servo inputs, the readable reference (README.md here). No ROS.

    e1 = eta_r - eta,   e2 = e1_dot + e1
    delta = D (k1 |e2|^(1/2) sgn(e2) + k3 e2 + v),   v_dot = k2 sgn(e2) + k4 e2,   per axis

Discrete form at the control period Tc (forward Euler, the RISE law's sampling), at tick k:

    delta_k = D (k1 |e2_k|^(1/2) sgn(e2_k) + k3 e2_k + v_k);   v_(k+1) = v_k + (k2 sgn(e2_k) + k4 e2_k) Tc

Anti-windup (gain `windup_limit` L, per axis, 0: off, the default): on an axis with L > 0 where |v_k| > L
and v_k e2_k > 0 (v's part of the command, D v, already asks for more than the servo's travel and its
update would ask for more still), v holds: v_(k+1) = v_k (conditional integration).

At t0 (the first tick after a reset) v is chosen so that the command equals the one in force at the servos,
`hold` of `reset(hold)` (zero, servo centre, by default): the law starts bumpless, as the RISE law does
with Pi(t0) = D hold. After `set_gains` v is chosen at the next tick so that the new gains give the
command the old ones give (bumpless too). D is the sign matrix of the SDU decomposition of the input gain, as for RISE.
"""

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from heli_runtime.param_schema import declared, load_declarations

from heli_control.laws.law import GainError, checked_gain

GAIN_NAMES = ('k1', 'k2', 'k3', 'k4', 'windup_limit')
PARAMETERS = Path(__file__).resolve().parent / 'parameters.yaml'


@cache
def declarations():
    """The law's gain declarations (parameters.yaml beside this file)."""
    return load_declarations(PARAMETERS, 'heli_control')


@cache
def gain_rules():
    """k1..k4 from this law's file; D from the controller node's `d`, shared by every law."""
    rules = {name: declarations()[name] for name in GAIN_NAMES}
    rules['d'] = declared('heli_control', 'rise_controller')['d']
    return rules


def _checked(name, value):
    """`value` as a read-only array of 3 floats obeying the gain's rule; GainError otherwise."""
    return checked_gain(gain_rules(), name, value)


@dataclass(frozen=True)
class SuperTwistingGains:
    """Per-axis gains k1..k4, the sign matrix D (diagonal entries) and the anti-windup travel limit
    (`windup_limit`, 0: off), each obeying its rule."""

    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    d: np.ndarray
    windup_limit: np.ndarray = None

    @classmethod
    def create(cls, k1, k2, k3, k4, d, windup_limit=None):
        """`windup_limit` None: the declared default (off)."""
        if windup_limit is None:
            windup_limit = gain_rules()['windup_limit'].default
        return cls(k1=_checked('k1', k1), k2=_checked('k2', k2), k3=_checked('k3', k3), k4=_checked('k4', k4),
                   d=_checked('d', d), windup_limit=_checked('windup_limit', windup_limit))

    @property
    def anti_windup(self):
        """True when anti-windup is on for some axis (windup_limit > 0)."""
        return bool(np.any(self.windup_limit > 0.0))

    @classmethod
    def declared_defaults(cls, d=None):
        """The declared default of every gain (parameters.yaml; D: the controller node's default)."""
        g = {name: rule.default for name, rule in gain_rules().items()}
        return cls.create(**{**g, **({} if d is None else {'d': d})})

    def replace(self, **changes):
        return SuperTwistingGains.create(**{**self.describe(), **changes})

    def describe(self):
        return {name: getattr(self, name).tolist() for name in (*GAIN_NAMES, 'd')}


def twisting_term(gains, e2):
    """k1 |e2|^(1/2) sgn(e2) + k3 e2: the part of the command that acts on e2 directly."""
    return gains.k1 * (np.sqrt(np.abs(e2)) * np.sign(e2)) + gains.k3 * e2


@dataclass
class SuperTwistingStep:
    """What one control tick computed."""

    tick: int
    t: float
    t0: float
    e1: np.ndarray
    e2: np.ndarray
    v: np.ndarray             # v_k, used in this tick's output
    delta: np.ndarray
    gains: SuperTwistingGains


class SuperTwistingController:
    """Discrete super-twisting law; `step` once per control tick with fresh measurements."""

    INTERNALS = ('e1', 'e2', 'v', 'delta')

    def __init__(self, gains: SuperTwistingGains, period: float):
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise GainError(f'control period: must be a positive finite number of seconds, got '
                                         f'{period!r}')
        self.period = float(period)
        self.gains = gains
        self._next_gains = None
        self._last = None
        self.reset()

    def set_gains(self, gains: SuperTwistingGains):
        """New gains from the next tick on, without a step of the command at that tick."""
        self._next_gains = gains

    def reset(self, hold=None):
        """t0 at the next tick, whose command will equal `hold` (servo units; None: zero)."""
        if self._next_gains is not None:
            self.gains, self._next_gains = self._next_gains, None
        hold = np.zeros(3) if hold is None else np.asarray(hold, dtype=float).reshape(3)
        if not np.all(np.isfinite(hold)):
            raise ValueError(f'reset hold command: expected 3 finite servo values, got {hold.tolist()!r}')
        self._hold = hold
        self.tick = 0
        self.t0 = None
        self._v = np.zeros(3)

    @property
    def active_since(self):
        return self.t0

    def step(self, t, eta, eta_dot, eta_r, eta_r_dot) -> SuperTwistingStep:
        g = self.gains
        e1 = np.asarray(eta_r, float) - np.asarray(eta, float)
        e2 = (np.asarray(eta_r_dot, float) - np.asarray(eta_dot, float)) + e1
        if self.t0 is None:
            self.t0 = float(t)
            self._v = g.d * self._hold - twisting_term(g, e2)
        if self._next_gains is not None:
            held = g.d * (twisting_term(g, e2) + self._v)
            g, self._next_gains = self._next_gains, None
            self.gains = g
            self._v = g.d * held - twisting_term(g, e2)
        v = self._v
        delta = g.d * (twisting_term(g, e2) + v)
        out = SuperTwistingStep(tick=self.tick, t=float(t), t0=self.t0, e1=e1, e2=e2, v=v, delta=delta, gains=g)
        self._v = v + (g.k2 * np.sign(e2) + g.k4 * e2) * self.period
        if g.anti_windup:
            # Conditional integration: hold v where its part of the command is beyond the travel and its
            # update would drive it further out.
            limit = g.windup_limit
            self._v = np.where((limit > 0.0) & (np.abs(v) > limit) & (v * e2 > 0.0), v, self._v)
        self.tick += 1
        return out

    def advance(self, t, eta, eta_dot, eta_r, eta_r_dot):
        """One tick, as `step`, returning the command only (3 floats); its values through `internals()`."""
        self._last = self.step(t, eta, eta_dot, eta_r, eta_r_dot)
        return tuple(self._last.delta.tolist())

    def internals(self):
        """{name: array of 3} of the newest tick (INTERNALS)."""
        s = self._last
        return {'e1': s.e1, 'e2': s.e2, 'v': s.v, 'delta': s.delta}
