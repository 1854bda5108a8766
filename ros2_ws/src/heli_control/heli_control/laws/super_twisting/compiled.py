"""The super-twisting tick compiled with numba: `SuperTwistingController.step`'s operations, element by
element in the same order, so the same commands and internals to the last bit. No ROS import.

`super_twisting_axis` is the law on one axis at one tick; the compiled controller (the controller node's
law) and the offline compiled core both step the law through it. The rare path, a pending bumpless gain
change, runs the reference class's code on the same state.
"""

import math

import numpy as np

from heli_runtime.jit import numba_for

from heli_control.laws.super_twisting.law import SuperTwistingController, SuperTwistingStep

njit = numba_for(__file__).njit

# Rows of the state array: the newest tick's values, then v_(k+1).
E1, E2, V, DELTA, NEXT_V = range(5)
# Rows of the gain array.
K1, K2, K3, K4, D, WINDUP_LIMIT = range(6)
STATE_ROWS, GAIN_ROWS = 5, 6


@njit(cache=True, nogil=True, inline='always')
def sign(x):
    """np.sign of a float in compiled code: 1, -1, 0 for either zero, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@njit(cache=True, nogil=True, inline='always')
def twisting_term(e2, k1, k3):
    """k1 |e2|^(1/2) sgn(e2) + k3 e2 (law.twisting_term's operations)."""
    return k1 * (math.sqrt(abs(e2)) * sign(e2)) + k3 * e2


@njit(cache=True, nogil=True, inline='always')
def super_twisting_axis(e2, v, k1, k2, k3, k4, d, limit, period):
    """The law on one axis at one tick: delta = D (k1 |e2|^(1/2) sgn(e2) + k3 e2 + v) from this tick's v,
    and v of the next tick, held where anti-windup is on (limit > 0), v's part of the command, D v, is beyond
    the limit and v's update would drive it further out (|v| > limit, v e2 > 0). Returns (delta, next v)."""
    delta = d * (twisting_term(e2, k1, k3) + v)
    if limit > 0.0 and abs(v) > limit and v * e2 > 0.0:
        return delta, v
    return delta, v + (k2 * sign(e2) + k4 * e2) * period


@njit(cache=True, nogil=True, inline='always')
def starting_v(e2, hold, k1, k3, d):
    """v(t0) for which the first command equals `hold`: D hold - (k1 |e2|^(1/2) sgn(e2) + k3 e2)."""
    return d * hold - twisting_term(e2, k1, k3)


@njit(cache=True, nogil=True, inline='always')
def kernel_axis(e2, first, s, g, i, period):
    """The law on axis `i` at one tick for the offline compiled core: state row v; gain rows K1..D;
    `first`: the tick is t0 (v from a command in force of zero). Returns delta."""
    if first:
        s[0, i] = starting_v(e2, 0.0, g[K1, i], g[K3, i], g[D, i])
    delta, s[0, i] = super_twisting_axis(e2, s[0, i], g[K1, i], g[K2, i], g[K3, i], g[K4, i], g[D, i],
                                         g[WINDUP_LIMIT, i], period)
    return delta


@njit(cache=True, nogil=True)
def _tick(eta, eta_dot, eta_r, eta_r_dot, g, period, first, hold, s):
    """One tick on state `s` (rows above) with gains `g`; `first`: the tick is t0 (v from `hold`)."""
    for i in range(3):
        e1 = eta_r[i] - eta[i]
        e2 = (eta_r_dot[i] - eta_dot[i]) + e1
        if first:
            s[NEXT_V, i] = starting_v(e2, hold[i], g[K1, i], g[K3, i], g[D, i])
        v = s[NEXT_V, i]
        delta, next_v = super_twisting_axis(e2, v, g[K1, i], g[K2, i], g[K3, i], g[K4, i], g[D, i],
                                            g[WINDUP_LIMIT, i], period)
        s[E1, i] = e1
        s[E2, i] = e2
        s[V, i] = v
        s[DELTA, i] = delta
        s[NEXT_V, i] = next_v
    return s[DELTA, 0], s[DELTA, 1], s[DELTA, 2]


def kernel_gains(gains):
    """The (6, 3) gain array the compiled functions read (rows K1..D, then the windup limit)."""
    return np.array([gains.k1, gains.k2, gains.k3, gains.k4, gains.d, gains.windup_limit], dtype=float)


def _vector(value):
    return np.ascontiguousarray(value, dtype=np.float64).reshape(3)


class CompiledSuperTwistingController(SuperTwistingController):
    """A SuperTwistingController whose tick is the compiled `_tick` (same values, bit for bit)."""

    def __init__(self, gains, period):
        self._s = np.zeros((STATE_ROWS, 3))
        self._g = np.zeros((GAIN_ROWS, 3))
        super().__init__(gains, period)
        z = np.zeros(3)
        _tick(z, z, z, z, self._g.copy(), self.period, True, z, np.zeros((STATE_ROWS, 3)))

    @property
    def gains(self):
        return self._gains

    @gains.setter
    def gains(self, gains):
        self._gains = gains
        self._g[:] = kernel_gains(gains)

    @property
    def _v(self):
        return self._s[NEXT_V].copy()

    @_v.setter
    def _v(self, value):
        self._s[NEXT_V] = value

    def advance(self, t, eta, eta_dot, eta_r, eta_r_dot):
        if self._next_gains is not None:
            # The bumpless gain change: the reference class's tick, then its values into the state rows.
            step = SuperTwistingController.step(self, t, eta, eta_dot, eta_r, eta_r_dot)
            s = self._s
            s[E1], s[E2], s[V], s[DELTA] = step.e1, step.e2, step.v, step.delta
            return tuple(step.delta.tolist())
        first = self.t0 is None
        if first:
            self.t0 = float(t)
        delta = _tick(eta, eta_dot, eta_r, eta_r_dot, self._g, self.period, first, self._hold, self._s)
        self.tick += 1
        return delta

    def step(self, t, eta, eta_dot, eta_r, eta_r_dot) -> SuperTwistingStep:
        self.advance(t, _vector(eta), _vector(eta_dot), _vector(eta_r), _vector(eta_r_dot))
        s = self._s
        return SuperTwistingStep(tick=self.tick - 1, t=float(t), t0=self.t0, e1=s[E1].copy(), e2=s[E2].copy(),
                                 v=s[V].copy(), delta=s[DELTA].copy(), gains=self.gains)

    def internals(self):
        s = self._s
        return {'e1': s[E1], 'e2': s[E2], 'v': s[V], 'delta': s[DELTA]}
