"""Attitude reference trajectories eta_r(t) with analytic derivatives (paper eq. 15). No ROS import.

Every shape offered is C^3 with bounded derivatives, as the RISE analysis requires. `evaluate(t)`
returns (eta_r, eta_r_dot, eta_r_ddot, eta_r_dddot), arrays of 3 (rad, rad/s, rad/s^2, rad/s^3).
An argument left out takes the reference_generator node's declared default
(config/parameters/reference_generator.yaml: the paper's section 7 sine), written there only.

`evaluate_many(times)` returns the same four quantities for an array of N times, as (N, 3) arrays.

Each shape's formulas exist once (`_combine`, `_blend`), written so that they take a single time's
values or a column of N times' values alike; `evaluate` and `evaluate_many` differ only in handing them
one or the other. So a simulation that evaluates the reference for a whole batch of control ticks at once
(the compiled core) sees, tick for tick, the values that a node evaluating one tick at a time sees (the
tests check the equality bit for bit).
"""

import math

import numpy as np

from heli_runtime.param_schema import declared_defaults

DEG = math.pi / 180.0


def declared(name):
    """The declared default of reference_generator parameter `name`."""
    return declared_defaults('heli_control', 'reference_generator')[name]


def _or_declared(value, name):
    return declared(name) if value is None else value


class SineReference:
    """eta_r,i(t) = offset_i + A_i sin(w t + phase); by default the paper's section 7 sine."""

    shape = 'sine'

    def __init__(self, amplitude=None, frequency=None, phase=None, offset=None):
        self.amplitude = _vec3(_or_declared(amplitude, 'amplitude'), 'amplitude')
        self.offset = _vec3(_or_declared(offset, 'offset'), 'offset')
        frequency = _or_declared(frequency, 'frequency')
        self.frequency = _finite(frequency, 'frequency')
        if self.frequency <= 0:
            raise ValueError(f'frequency: must be > 0 rad/s, got {frequency!r}')
        self.phase = _finite(_or_declared(phase, 'phase'), 'phase')

    def evaluate(self, t):
        arg = self.frequency * t + self.phase
        return self._combine(np.sin(arg), np.cos(arg))

    def evaluate_many(self, times):
        arg = self.frequency * _times(times) + self.phase
        return self._combine(np.sin(arg)[:, None], np.cos(arg)[:, None])

    def _combine(self, s, c):
        """The four quantities from s = sin(w t + phase), c = cos(w t + phase) (numbers or (N, 1) columns)."""
        w = self.frequency
        a = self.amplitude
        return (self.offset + a * s, a * (w * c), a * (-w * w * s), a * (-w ** 3 * c))

    def rms(self, duration=None):
        """RMS of angle and rate about the offset: A/sqrt(2) and w A/sqrt(2) (docs/model.md, "Sensor noise")."""
        root2 = math.sqrt(2.0)
        return np.abs(self.amplitude) / root2, np.abs(self.amplitude) * self.frequency / root2

    def describe(self):
        return {'shape': self.shape, 'amplitude_deg': _in_degrees(self.amplitude),
                'frequency': self.frequency, 'phase': self.phase, 'offset_deg': _in_degrees(self.offset)}


class SmoothStepReference:
    """A step from `initial` to `final` over [start, start + duration], C^3 everywhere.

    The blend s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 has zero first, second and third
    derivatives at tau = 0 and tau = 1, so the joins with the constant parts are C^3.
    """

    shape = 'smooth_step'

    def __init__(self, final=None, start=None, duration=None, initial=None):
        self.initial = _vec3(_or_declared(initial, 'initial'), 'initial')
        self.final = _vec3(_or_declared(final, 'final'), 'final')
        self.start = _finite(_or_declared(start, 'start'), 'start')
        duration = _or_declared(duration, 'step_duration')
        self.duration = _finite(duration, 'duration')
        if self.duration <= 0:
            raise ValueError(f'duration: must be > 0 s, got {duration!r}')

    def evaluate(self, t):
        tau = (t - self.start) / self.duration
        if tau <= 0.0:
            blend = (0.0, 0.0, 0.0, 0.0)
        elif tau >= 1.0:
            blend = (1.0, 0.0, 0.0, 0.0)
        else:
            blend = _blend(tau)
        return self._combine(*blend)

    def evaluate_many(self, times):
        tau = (_times(times) - self.start) / self.duration
        inside = (tau > 0.0) & (tau < 1.0)
        # The polynomial is evaluated at the inside times only (elsewhere at 0, then overwritten).
        values = _blend(np.where(inside, tau, 0.0))
        s = np.where(inside, values[0], np.where(tau >= 1.0, 1.0, 0.0))
        ds, dds, ddds = (np.where(inside, v, 0.0) for v in values[1:])
        return self._combine(s[:, None], ds[:, None], dds[:, None], ddds[:, None])

    def _combine(self, s, ds, dds, ddds):
        """The four quantities from the blend and its tau-derivatives (numbers or (N, 1) columns)."""
        jump = self.final - self.initial
        T = self.duration
        return (self.initial + jump * s, jump * (ds / T), jump * (dds / T ** 2), jump * (ddds / T ** 3))

    def rms(self, duration):
        return sampled_rms(self, duration)

    def describe(self):
        return {'shape': self.shape, 'initial_deg': _in_degrees(self.initial),
                'final_deg': _in_degrees(self.final), 'start': self.start, 'duration': self.duration}


class ConstantReference:
    """Hold a fixed attitude (hover)."""

    shape = 'constant'

    def __init__(self, value=None):
        self.value = _vec3(_or_declared(value, 'value'), 'value')

    def evaluate(self, t):
        zero = np.zeros(3)
        return self.value.copy(), zero, zero.copy(), zero.copy()

    def evaluate_many(self, times):
        n = len(_times(times))
        zero = np.zeros((n, 3))
        return np.tile(self.value, (n, 1)), zero, zero.copy(), zero.copy()

    def rms(self, duration=None):
        return np.abs(self.value), np.zeros(3)

    def describe(self):
        return {'shape': self.shape, 'value_deg': _in_degrees(self.value)}


def reference_from_parameters(p):
    """The reference of reference_generator's parameters (`shape` and the shape's own, in rad, s and rad/s):
    the one builder of a reference, for the node and for a scenario file."""
    if p['shape'] == 'sine':
        return SineReference(p['amplitude'], p['frequency'], p['phase'], p['offset'])
    if p['shape'] == 'smooth_step':
        return SmoothStepReference(p['final'], p['start'], p['step_duration'], p['initial'])
    if p['shape'] == 'constant':
        return ConstantReference(p['value'])
    raise ValueError(f"parameter shape: expected sine, smooth_step or constant, got {p['shape']!r}")


def reference_parameters(ref):
    """reference_generator's parameters of `ref`: the inverse of reference_from_parameters."""
    if isinstance(ref, SineReference):
        return {'shape': 'sine', 'amplitude': ref.amplitude.tolist(), 'frequency': ref.frequency,
                'phase': ref.phase, 'offset': ref.offset.tolist()}
    if isinstance(ref, SmoothStepReference):
        return {'shape': 'smooth_step', 'initial': ref.initial.tolist(), 'final': ref.final.tolist(),
                'start': ref.start, 'step_duration': ref.duration}
    if isinstance(ref, ConstantReference):
        return {'shape': 'constant', 'value': ref.value.tolist()}
    raise ValueError(f'reference of type {type(ref).__name__} has no ROS parameter form')


def _in_degrees(values_rad):
    """Angles in degrees for a description, to 12 significant digits: a scenario's 15 deg, stored as
    15 * pi / 180 rad, reads back as 15.0 and not as 14.999999999999998."""
    return [float(f'{v:.12g}') for v in np.asarray(values_rad) / DEG]


SHAPES = {cls.shape: cls for cls in (SineReference, SmoothStepReference, ConstantReference)}


def sampled_rms(reference, duration, rate=100.0):
    """RMS of angle and rate over [0, duration], from samples at `rate` Hz."""
    if not (duration > 0):
        raise ValueError(f'duration: must be > 0 s to compute an RMS, got {duration!r}')
    times = np.linspace(0.0, duration, int(duration * rate) + 1)
    values = np.array([np.concatenate(reference.evaluate(t)[:2]) for t in times])
    rms = np.sqrt(np.mean(values ** 2, axis=0))
    return rms[:3], rms[3:]


def _times(times):
    """Times as a 1-D float array (a scalar becomes one time)."""
    return np.atleast_1d(np.asarray(times, dtype=float)).reshape(-1)


def _blend(tau):
    """s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 and its first three derivatives, 0 < tau < 1
    (a number or an array)."""
    t2 = tau * tau
    t3 = t2 * tau
    v = 1.0 - tau
    return (t2 * t2 * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3), 140.0 * t3 * (v * v * v),
            420.0 * t2 * (v * v) * (1.0 - 2.0 * tau), 840.0 * tau * v * (1.0 - 5.0 * tau + 5.0 * t2))


def _finite(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f'{name}: expected a finite number, got {value!r}')
    return float(value)


def _vec3(value, name):
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{name}: expected 3 finite numbers, got {value!r}')
    return arr
