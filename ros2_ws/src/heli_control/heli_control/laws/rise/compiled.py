"""The RISE law's tick compiled with numba: `RiseController.step`'s operations, element by element in the
same order, so the same commands and internals to the last bit (test_compiled_rise.py). No ROS import.

`CompiledRiseController` is a `RiseController` whose `advance` (the controller node's call, once per
tick) runs `_rise_tick` on arrays it owns instead of building about twenty numpy temporaries and a
RiseStep per tick; `step` returns the same RiseStep as the reference class. The rare paths, a pending
bumpless gain change and the reset, run the reference class's code on the same state. The machine code
is cached (heli_runtime.jit).
"""

import numpy as np

from heli_runtime.jit import numba_for

from heli_control.laws.rise.law import RiseController, RiseStep

njit = numba_for(__file__).njit

# Rows of the state array: the newest tick's values (as in its RiseStep), then I_(k+1) and Pi_(k+1).
E1, E2, E2_INITIAL, INTEGRAL, PI, DELTA, NEXT_INTEGRAL, NEXT_PI = range(8)
# Rows of the gain array.
K, BETA, ALPHA, D, WINDUP_LIMIT = range(5)
GAIN_ROWS = 5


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
def rise_axis(e2, e2_initial, integral, pi, k, beta, alpha, d, limit, period):
    """The law on one axis at one tick (RiseController.step's operations, in its order): the command
    delta = D (K (e2 - e2(t0) + alpha I) + Pi) from I and Pi of this tick, and I, Pi of the next tick,
    held where anti-windup is on (limit > 0), the command's part that does not follow this tick's e2,
    D (K (alpha I - e2(t0)) + Pi), is beyond the limit and their update would drive it further out.
    Returns (delta, next I, next Pi). The compiled controller and the offline compiled core
    (heli_offline.fast_simulation) both step the law through this one function."""
    delta = d * (k * (e2 - e2_initial + alpha * integral)) + d * pi
    if limit > 0.0:
        held = d * (k * (alpha * integral - e2_initial)) + d * pi
        if abs(held) > limit and held * d * e2 > 0.0:
            return delta, integral, pi
    return delta, integral + e2 * period, pi + beta * sign(e2) * period


@njit(cache=True, nogil=True, inline='always')
def kernel_axis(e2, first, s, g, i, period):
    """The law on axis `i` at one tick for the offline compiled core: state rows e2(t0), I, Pi; gain rows
    K, beta, alpha, D; `first`: the tick is t0 (e2(t0) taken now; Pi(t0) = 0, the command in force being
    zero). Returns delta."""
    if first:
        s[0, i] = e2
    delta, s[1, i], s[2, i] = rise_axis(e2, s[0, i], s[1, i], s[2, i], g[K, i], g[BETA, i], g[ALPHA, i], g[D, i],
                                        g[WINDUP_LIMIT, i], period)
    return delta


def kernel_gains(gains):
    """The (5, 3) gain array (rows K, beta, alpha, D, windup limit) the compiled functions read."""
    return np.array([gains.k, gains.beta, gains.alpha, gains.d, gains.windup_limit], dtype=float)


@njit(cache=True, nogil=True)
def _rise_tick(eta, eta_dot, eta_r, eta_r_dot, g, period, first, s):
    """One tick of the law on state `s` (rows above) with gains `g`; `first`: the tick is t0 (e2(t0) taken
    now). Returns delta as three floats."""
    for i in range(3):
        e1 = eta_r[i] - eta[i]
        e2 = (eta_r_dot[i] - eta_dot[i]) + e1
        if first:
            s[E2_INITIAL, i] = e2
        integral = s[NEXT_INTEGRAL, i]
        pi = s[NEXT_PI, i]
        delta, next_integral, next_pi = rise_axis(e2, s[E2_INITIAL, i], integral, pi, g[K, i], g[BETA, i],
                                                  g[ALPHA, i], g[D, i], g[WINDUP_LIMIT, i], period)
        s[E1, i] = e1
        s[E2, i] = e2
        s[INTEGRAL, i] = integral
        s[PI, i] = pi
        s[DELTA, i] = delta
        s[NEXT_INTEGRAL, i] = next_integral
        s[NEXT_PI, i] = next_pi
    return s[DELTA, 0], s[DELTA, 1], s[DELTA, 2]


def _vector(value):
    """A C-contiguous float64 array of 3, the one type `_rise_tick` is compiled for (no copy if it is)."""
    return np.ascontiguousarray(value, dtype=np.float64).reshape(3)


class CompiledRiseController(RiseController):
    """A RiseController whose tick is the compiled `_rise_tick` (same values, bit for bit).

    The state the reference class keeps in `_e2_initial`, `_integral` and `_pi` lives in one (8, 3)
    array here; those names read a copy of their row and write into it, so the reference class's own
    `reset` and bumpless gain change run unchanged on it."""

    def __init__(self, gains, period):
        self._s = np.zeros((8, 3))
        self._g = np.zeros((GAIN_ROWS, 3))
        super().__init__(gains, period)
        # Compiled (or loaded from the cache) now, on scratch arrays, not at the first tick.
        z = np.zeros(3)
        _rise_tick(z, z, z, z, self._g.copy(), self.period, True, np.zeros((8, 3)))

    @property
    def gains(self):
        return self._gains

    @gains.setter
    def gains(self, gains):
        self._gains = gains
        self._g[:] = kernel_gains(gains)

    def _row(index):
        def get(self):
            return self._s[index].copy()

        def set_(self, value):
            self._s[index] = value
        return property(get, set_)

    _e2_initial = _row(E2_INITIAL)
    _integral = _row(NEXT_INTEGRAL)
    _pi = _row(NEXT_PI)
    del _row

    def advance(self, t, eta, eta_dot, eta_r, eta_r_dot):
        if self._next_gains is not None:
            # The bumpless gain change: the reference class's tick, then its values into the state rows.
            step = RiseController.step(self, t, eta, eta_dot, eta_r, eta_r_dot)
            s = self._s
            s[E1], s[E2], s[INTEGRAL], s[PI], s[DELTA] = step.e1, step.e2, step.integral_e2, step.pi, step.delta
            return tuple(step.delta.tolist())
        first = self.t0 is None
        if first:
            self.t0 = float(t)
        delta = _rise_tick(eta, eta_dot, eta_r, eta_r_dot, self._g, self.period, first, self._s)
        self.tick += 1
        return delta

    def step(self, t, eta, eta_dot, eta_r, eta_r_dot) -> RiseStep:
        self.advance(t, _vector(eta), _vector(eta_dot), _vector(eta_r), _vector(eta_r_dot))
        s = self._s
        e1, e2, e2_initial, integral, pi, delta = (s[row].copy() for row in (E1, E2, E2_INITIAL, INTEGRAL, PI, DELTA))
        return RiseStep(tick=self.tick - 1, t=float(t), t0=self.t0, e1=e1, e2=e2, e2_initial=e2_initial,
                        integral_e2=integral, pi=pi, delta=delta, gains=self.gains)

    def internals(self):
        """{name: array of 3} of the newest tick (views of the state rows: read before the next tick)."""
        s = self._s
        return {'e1': s[E1], 'e2': s[E2], 'e2_initial': s[E2_INITIAL], 'integral_e2': s[INTEGRAL], 'pi': s[PI],
                'delta': s[DELTA]}
