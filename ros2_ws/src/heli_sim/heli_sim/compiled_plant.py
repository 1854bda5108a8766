"""The plant's RK4 step compiled with numba: `Plant.step` with the model's compiled right-hand side
(heli_sim.models.paper.compiled.rhs, the twin of `HelicopterModel.acceleration`) and the disturbance,
operation for operation, so the same state to the last bit (test_compiled_plant.py), in a small fraction
of the Python step's time. No ROS import.

`CompiledPlant` is a `Plant` whose `step` runs the compiled function; the plant node uses it when numba
is installed (`make_plant`). `advance_steps` and `model_arguments` are also the plant of the offline
simulation's compiled loop (heli_offline.fast_simulation): one compiled copy of the model and of RK4.

With actuators (heli_sim.actuators) the servo model is compiled here too: `servo_update` is
`Actuators.update` and `advance_steps_actuated` is `advance_steps` with one servo update before each RK4
step (`Plant.step` with servos); without, the plant calls exactly the functions it calls without servos.

The kernels here are compiled for the dynamics of the registered model `paper` (heli_sim.models.registry):
`compilable` refuses a model of other dynamics, which then runs on the Python Plant.

The machine code is cached (`cache=True`) in a folder named after this file's content and the model's
compiled source, which the kernels inline (heli_runtime.jit.kernel_cache), beside this file (`__pycache__`)
or where heli_runtime.jit finds a writable folder.
"""

import math

import numpy as np

from heli_runtime.jit import kernel_cache, numba_for

from heli_sim.models.paper import compiled as paper_compiled
from heli_sim.models.paper.compiled import model_arguments
from heli_sim.plant import Plant

njit = numba_for(__file__).njit

# The registered model whose compiled right-hand side the kernels below inline.
DYNAMICS = 'paper'
_rhs = paper_compiled.rhs
# numba watches this file only; the kernels inline the model's `rhs`: cache them under both files' digest.
KERNEL_CACHE = kernel_cache(__file__, (paper_compiled.__file__,))

# heli_sim.actuators' constants, written here (numba's cache of this file's kernels watches this file only;
# test_actuators.py checks that the two agree): the rows of the servo parameter array and the mixer's.
DECAY, MAX_STEP, TRAVEL, DEAD_BAND = 0, 1, 2, 3
HALF_SQRT3 = math.sqrt(3.0) / 2.0
SQRT3 = math.sqrt(3.0)


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def rk4_step(x0, x1, x2, x3, x4, x5, t, h, d0, d1, d2, mp, flags, dist, freq):
    """One RK4 step of h from state x at time t with the command held: `Plant.step`'s operations."""
    yaw_rate, a33_w2, m22_cos = flags[0] != 0, flags[1] != 0, flags[2] != 0
    half = 0.5 * h
    s_start = math.sin(freq * t)
    s_mid = math.sin(freq * (t + half))
    s_end = math.sin(freq * (t + h))
    k1 = _rhs(x0, x1, x2, x3, x4, x5, s_start, d0, d1, d2, mp, yaw_rate, a33_w2, m22_cos, dist)
    k2 = _rhs(x0 + half * k1[0], x1 + half * k1[1], x2 + half * k1[2], x3 + half * k1[3], x4 + half * k1[4],
              x5 + half * k1[5], s_mid, d0, d1, d2, mp, yaw_rate, a33_w2, m22_cos, dist)
    k3 = _rhs(x0 + half * k2[0], x1 + half * k2[1], x2 + half * k2[2], x3 + half * k2[3], x4 + half * k2[4],
              x5 + half * k2[5], s_mid, d0, d1, d2, mp, yaw_rate, a33_w2, m22_cos, dist)
    k4 = _rhs(x0 + h * k3[0], x1 + h * k3[1], x2 + h * k3[2], x3 + h * k3[3], x4 + h * k3[4], x5 + h * k3[5],
              s_end, d0, d1, d2, mp, yaw_rate, a33_w2, m22_cos, dist)
    sixth = h / 6.0
    return (x0 + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x1 + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            x2 + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            x3 + sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            x4 + sixth * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
            x5 + sixth * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]))


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def within_limit(x0, x1, x2, x3, x4, x5, limit):
    """Every angle within the attitude limit and every rate finite (else the run diverged)."""
    return (abs(x0) < limit and abs(x1) < limit and abs(x2) < limit and math.isfinite(x3)
            and math.isfinite(x4) and math.isfinite(x5))


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def advance_steps(x0, x1, x2, x3, x4, x5, tick, steps, h, d0, d1, d2, limit, mp, flags, dist, freq):
    """Up to `steps` RK4 steps (`rk4_step` at t = tick h), stopping after the first whose state is beyond
    the attitude limit or has a rate that is not finite (`Plant.advance`). (state, steps taken, within)."""
    for n in range(steps):
        x0, x1, x2, x3, x4, x5 = rk4_step(x0, x1, x2, x3, x4, x5, (tick + n) * h, h, d0, d1, d2, mp, flags,
                                           dist, freq)
        if not within_limit(x0, x1, x2, x3, x4, x5, limit):
            return (x0, x1, x2, x3, x4, x5), n + 1, False
    return (x0, x1, x2, x3, x4, x5), steps, True


@njit(cache=True, nogil=True, inline='always')
def _servo(i, u, params, state):
    """One servo's update (`Actuators._servo`): dead band, lag, rate limit, travel; its new position."""
    r = state[0, i]
    if abs(u - r) > params[DEAD_BAND, i]:
        r = u
        state[0, i] = r
    p = state[1, i]
    q = r + (p - r) * params[DECAY, i]
    m = params[MAX_STEP, i]
    if q - p > m:
        q = p + m
    elif q - p < -m:
        q = p - m
    t = params[TRAVEL, i]
    if q > t:
        q = t
    elif q < -t:
        q = -t
    state[1, i] = q
    return q


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def servo_update(d0, d1, d2, params, state, mixed):
    """`Actuators.update`: the applied inputs after one servo update with command (d0, d1, d2); `state`
    (targets, positions) is updated in place. `mixed` != 0: the ccpm120 swashplate."""
    if mixed != 0:
        a = -0.5 * d0
        b = HALF_SQRT3 * d1
        s1 = _servo(0, d0, params, state)
        s2 = _servo(1, a + b, params, state)
        s3 = _servo(2, a - b, params, state)
        return (2.0 * s1 - s2 - s3) / 3.0, (s2 - s3) / SQRT3, _servo(3, d2, params, state)
    return _servo(0, d0, params, state), _servo(1, d1, params, state), _servo(2, d2, params, state)


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def advance_steps_actuated(x0, x1, x2, x3, x4, x5, tick, steps, h, d0, d1, d2, limit, mp, flags, dist, freq,
                           servo_params, servo_state, mixed):
    """`advance_steps` with the command through the servos: before each RK4 step one `servo_update`, the
    step integrated with the servo positions held (Plant.step with actuators)."""
    for n in range(steps):
        a0, a1, a2 = servo_update(d0, d1, d2, servo_params, servo_state, mixed)
        x0, x1, x2, x3, x4, x5 = rk4_step(x0, x1, x2, x3, x4, x5, (tick + n) * h, h, a0, a1, a2, mp, flags,
                                           dist, freq)
        if not within_limit(x0, x1, x2, x3, x4, x5, limit):
            return (x0, x1, x2, x3, x4, x5), n + 1, False
    return (x0, x1, x2, x3, x4, x5), steps, True


def compilable(model, disturbance):
    """Why `CompiledPlant` cannot integrate this model and disturbance (None if it can): it reads a
    HelicopterModel's constants and a Disturbance's coefficients and frequency."""
    if not (hasattr(model, 'p') and hasattr(model, 'c_delta')):
        return f'model {type(model).__name__}: not a HelicopterModel'
    if getattr(model, 'dynamics', DYNAMICS) != DYNAMICS:
        return f'model {type(model).__name__}: dynamics {model.dynamics!r}, the kernels are those of {DYNAMICS!r}'
    coefficients = getattr(disturbance, 'coefficients', None)
    if coefficients is None or np.shape(coefficients) != (3, 2) or not hasattr(disturbance, 'frequency'):
        return f'disturbance {type(disturbance).__name__}: not a Disturbance (3x2 coefficients, frequency)'
    return None


class CompiledPlant(Plant):
    """A Plant whose step is the compiled `rk4_step` (same state, bit for bit); with actuators, the servos'
    state is kept in the arrays of the compiled `servo_update` (`servo_state`: targets, positions)."""

    def __init__(self, model, disturbance, physics_rate=1000.0, initial_state=None, actuators=None):
        refusal = compilable(model, disturbance)
        if refusal:
            raise ValueError(f'CompiledPlant: {refusal}')
        super().__init__(model, disturbance, physics_rate, initial_state, actuators)
        self._mp, self._flags = model_arguments(model)
        # Fresh writable arrays: numba compiles a read-only or strided array as another type.
        self._dist = np.array(disturbance.coefficients, dtype=float).reshape(6)
        self._freq = float(disturbance.frequency)
        # Compile (or load from the cache) now, not at the first step: that takes from half a second to
        # tens of seconds, and a realtime plant would stop publishing for as long in the middle of a flight.
        x = self.x
        rk4_step(x[0], x[1], x[2], x[3], x[4], x[5], 0.0, self.h, 0.0, 0.0, 0.0, self._mp, self._flags,
                  self._dist, self._freq)
        advance_steps(x[0], x[1], x[2], x[3], x[4], x[5], 0, 1, self.h, 0.0, 0.0, 0.0, 1.0, self._mp, self._flags,
                 self._dist, self._freq)
        if self.servos is not None:
            self._servo_params, self.servo_state, self._mixed = self.servos.kernel_arguments()
            state = self.servo_state.copy()
            servo_update(0.0, 0.0, 0.0, self._servo_params, state, self._mixed)
            advance_steps_actuated(x[0], x[1], x[2], x[3], x[4], x[5], 0, 1, self.h, 0.0, 0.0, 0.0, 1.0, self._mp,
                                   self._flags, self._dist, self._freq, self._servo_params, state, self._mixed)

    def reset(self):
        super().reset()
        if getattr(self, 'servo_state', None) is not None:
            self.servo_state[:] = 0.0

    def step(self, delta):
        """Advance one physics step of h seconds with the servo command `delta` held."""
        if self.servos is not None:
            return self._step_actuated(delta)
        x = self.x
        self.x = rk4_step(x[0], x[1], x[2], x[3], x[4], x[5], self.tick * self.h, self.h, float(delta[0]),
                           float(delta[1]), float(delta[2]), self._mp, self._flags, self._dist, self._freq)
        self.tick += 1
        return self.x

    def _step_actuated(self, delta):
        x = self.x
        d = servo_update(float(delta[0]), float(delta[1]), float(delta[2]), self._servo_params, self.servo_state,
                         self._mixed)
        self.x = rk4_step(x[0], x[1], x[2], x[3], x[4], x[5], self.tick * self.h, self.h, d[0], d[1], d[2],
                          self._mp, self._flags, self._dist, self._freq)
        self.tick += 1
        return self.x

    def advance(self, delta, steps, attitude_limit):
        """`Plant.advance` in one compiled call (the same states: each step is `rk4_step`)."""
        if self.servos is not None:
            return self._advance_actuated(delta, steps, attitude_limit)
        x = self.x
        self.x, taken, within = advance_steps(x[0], x[1], x[2], x[3], x[4], x[5], self.tick, steps, self.h,
                                         float(delta[0]), float(delta[1]), float(delta[2]), float(attitude_limit),
                                         self._mp, self._flags, self._dist, self._freq)
        self.tick += taken
        return within

    def _advance_actuated(self, delta, steps, attitude_limit):
        x = self.x
        self.x, taken, within = advance_steps_actuated(
            x[0], x[1], x[2], x[3], x[4], x[5], self.tick, steps, self.h, float(delta[0]), float(delta[1]),
            float(delta[2]), float(attitude_limit), self._mp, self._flags, self._dist, self._freq,
            self._servo_params, self.servo_state, self._mixed)
        self.tick += taken
        return within


def make_plant(model, disturbance, physics_rate=1000.0, initial_state=None, actuators=None):
    """(plant, integrator name): a CompiledPlant where it can integrate the model, else the Python Plant
    (the same trajectory, slower); `actuators`: the servo model (heli_sim.actuators.ActuatorSpec) or None."""
    if compilable(model, disturbance) is None:
        return CompiledPlant(model, disturbance, physics_rate, initial_state, actuators), 'compiled RK4 (numba)'
    return Plant(model, disturbance, physics_rate, initial_state, actuators), 'Python RK4'
