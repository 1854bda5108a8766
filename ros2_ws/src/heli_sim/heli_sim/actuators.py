"""Servo actuator dynamics between the commanded and the applied servo inputs. No ROS import.

The law commands delta = [delta_lon, delta_lat, delta_ped] (normalised servo units, docs/model.md); a
real servo reaches that position late, at a bounded speed and within its travel. `Actuators` models one
servo per channel, updated once per physics step h of the plant (its RK4 step) and held over the step:
the plant integrates each RK4 step with the servo positions of that step's update (docs/actuators.md).

Each servo i has a time constant tau_i (s, 0: no lag), a rate limit R_i (servo units/s, inf: none), a
travel T_i (|position| <= T_i, servo units, inf: none) and a dead band b_i (servo units, 0: none). Its state
is its target r_i (the command it last accepted) and its position p_i, both 0 (servo centre) at the start
and after `reset`. One update with the command u_i, in this order:

1. dead band: r_i <- u_i if |u_i - r_i| > b_i, else r_i is kept. A command that differs from the last
   accepted one by b_i or less does not move the target, so it does not move the servo; with b_i = 0 the
   target is the command.
2. lag, the exact discretisation of tau_i dp/dt = r_i - p with r_i held over h:
   q = r_i + (p_i - r_i) e_i, e_i = exp(-h / tau_i) (e_i = 0 for tau_i = 0, so q = r_i exactly).
3. rate limit: with m_i = R_i h, p_i + m_i if q - p_i > m_i, p_i - m_i if q - p_i < -m_i, else q.
4. travel: the result clamped to [-T_i, T_i]; that is the new position p_i.

The mixer `none` gives the three channels a servo each (figures of entries 0, 1, 2 of each vector). The
mixer `ccpm120` is a 120-degree CCPM swashplate: the two cyclic commands (and a collective fixed at 0: the
model has no collective input) become the commands of three swashplate servos at azimuths 0, 120 and 240
degrees, s_j = delta_lon cos(a_j) + delta_lat sin(a_j):

    s1 = delta_lon,   s2 = -delta_lon / 2 + (sqrt(3) / 2) delta_lat,   s3 = -delta_lon / 2 - (sqrt(3) / 2) delta_lat

each servo takes steps 1 to 4, and the swashplate's tilt is mapped back to the applied cyclic inputs,
delta_lon = (2 s1 - s2 - s3) / 3, delta_lat = (s2 - s3) / sqrt(3) (the collective (s1 + s2 + s3) / 3 is
dropped). Servo s1 takes the figures of entry 0 (lon), s2 and s3 those of entry 1 (lat); delta_ped goes
through a servo of its own, unmixed, with the figures of entry 2.

The compiled twin (heli_sim.compiled_plant.servo_update) performs the same operations in the same order
on the arrays of `kernel_arguments`.
"""

import math
from dataclasses import dataclass

import numpy as np

MIXERS = ('none', 'ccpm120')
HALF_SQRT3 = math.sqrt(3.0) / 2.0
SQRT3 = math.sqrt(3.0)
# Rows of the kernel's parameter array, one column per servo.
DECAY, MAX_STEP, TRAVEL, DEAD_BAND = 0, 1, 2, 3


@dataclass(frozen=True)
class ActuatorSpec:
    """The servos' figures, per channel [lon, lat, ped]: time constant (s, 0: no lag), rate limit (servo
    units/s, inf: none), travel (servo units, inf: none), dead band (servo units, 0: none), and the mixer."""

    time_constant: tuple = (0.0, 0.0, 0.0)
    rate_limit: tuple = (math.inf, math.inf, math.inf)
    travel: tuple = (math.inf, math.inf, math.inf)
    dead_band: tuple = (0.0, 0.0, 0.0)
    mixer: str = 'none'

    def __post_init__(self):
        for name in ('time_constant', 'rate_limit', 'travel', 'dead_band'):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3:
                raise ValueError(f'{name}: expected 3 values [lon, lat, ped], got {value!r}')
            object.__setattr__(self, name, value)
        rules = (('time_constant', lambda v: math.isfinite(v) and v >= 0.0, 'a finite number >= 0'),
                 ('rate_limit', lambda v: v > 0.0, 'a number > 0 (inf: none)'),
                 ('travel', lambda v: v > 0.0, 'a number > 0 (inf: none)'),
                 ('dead_band', lambda v: math.isfinite(v) and v >= 0.0, 'a finite number >= 0'))
        for name, ok, rule in rules:
            for i, v in enumerate(getattr(self, name)):
                if not ok(v):
                    raise ValueError(f'{name}[{i}]: expected {rule}, got {v!r}')
        if self.mixer not in MIXERS:
            raise ValueError(f"mixer: expected one of {', '.join(MIXERS)}, got {self.mixer!r}")

    def describe(self):
        return {'time_constant': list(self.time_constant), 'rate_limit': list(self.rate_limit),
                'travel': list(self.travel), 'dead_band': list(self.dead_band), 'mixer': self.mixer}


def servo_channels(mixer):
    """The vector entry whose figures each servo takes: none (lon, lat, ped); ccpm120 (s1, s2, s3, ped)."""
    return (0, 1, 2) if mixer == 'none' else (0, 1, 1, 2)


def mix(lon, lat):
    """The three swashplate servo commands of the cyclic inputs (collective 0)."""
    a = -0.5 * lon
    b = HALF_SQRT3 * lat
    return lon, a + b, a - b


def unmix(s1, s2, s3):
    """The cyclic inputs (delta_lon, delta_lat) of three swashplate servo positions."""
    return (2.0 * s1 - s2 - s3) / 3.0, (s2 - s3) / SQRT3


class Actuators:
    """The servos of `spec` (an ActuatorSpec) updated every physics step of `h` seconds."""

    def __init__(self, spec, h):
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f'h: expected a positive finite step in s, got {h!r}')
        self.spec = spec
        self.h = float(h)
        self.mixed = spec.mixer == 'ccpm120'
        channels = servo_channels(spec.mixer)
        self.decay = tuple(math.exp(-self.h / spec.time_constant[c]) if spec.time_constant[c] > 0 else 0.0
                           for c in channels)
        self.max_step = tuple(spec.rate_limit[c] * self.h for c in channels)
        self.travel = tuple(spec.travel[c] for c in channels)
        self.dead_band = tuple(spec.dead_band[c] for c in channels)
        self.reset()

    def reset(self):
        """Every servo at centre, its target too."""
        n = len(self.decay)
        self.target = [0.0] * n
        self.position = [0.0] * n

    def _servo(self, i, u):
        r = self.target[i]
        if abs(u - r) > self.dead_band[i]:
            r = u
            self.target[i] = r
        p = self.position[i]
        q = r + (p - r) * self.decay[i]
        m = self.max_step[i]
        if q - p > m:
            q = p + m
        elif q - p < -m:
            q = p - m
        t = self.travel[i]
        if q > t:
            q = t
        elif q < -t:
            q = -t
        self.position[i] = q
        return q

    def update(self, delta):
        """One physics step: the servo positions after command `delta` (lon, lat, ped), as the applied
        inputs (delta_lon, delta_lat, delta_ped) to hold over the step."""
        if self.mixed:
            s1, s2, s3 = mix(float(delta[0]), float(delta[1]))
            lon, lat = unmix(self._servo(0, s1), self._servo(1, s2), self._servo(2, s3))
            return lon, lat, self._servo(3, float(delta[2]))
        return self._servo(0, float(delta[0])), self._servo(1, float(delta[1])), self._servo(2, float(delta[2]))

    def applied(self):
        """The inputs the current servo positions apply (delta_lon, delta_lat, delta_ped)."""
        p = self.position
        if self.mixed:
            lon, lat = unmix(p[0], p[1], p[2])
            return lon, lat, p[3]
        return tuple(p)

    def kernel_arguments(self):
        """(params (4, servos), state (2, servos), mixer flag 0/1) for the compiled update: params rows
        DECAY, MAX_STEP, TRAVEL, DEAD_BAND; state row 0 the targets, row 1 the positions (a copy of this
        object's state)."""
        params = np.array([self.decay, self.max_step, self.travel, self.dead_band], dtype=float)
        state = np.array([self.target, self.position], dtype=float)
        return params, state, int(self.mixed)


def actuators_from_parameters(p):
    """The ActuatorSpec of the plant node's parameters (config/parameters/plant_simulator.yaml), or None
    for ideal actuators (`actuators` false or absent). A rate limit of 0 there is none (inf here)."""
    if not p.get('actuators', False):
        return None
    return ActuatorSpec(time_constant=tuple(p['actuator_time_constant']),
                        rate_limit=tuple(math.inf if v == 0 else v for v in p['actuator_rate_limit']),
                        travel=tuple(p['actuator_travel']), dead_band=tuple(p['actuator_dead_band']),
                        mixer=p['actuator_mixer'])


def actuator_parameters(spec):
    """The plant node's parameters of `spec` (None: ideal actuators): `actuators_from_parameters` inverted
    (a node parameter is finite: an infinite rate limit becomes 0, a travel must be finite)."""
    if spec is None:
        return {'actuators': False}
    return {'actuators': True, 'actuator_time_constant': list(spec.time_constant),
            'actuator_rate_limit': [0.0 if math.isinf(v) else v for v in spec.rate_limit],
            'actuator_travel': list(spec.travel), 'actuator_dead_band': list(spec.dead_band),
            'actuator_mixer': spec.mixer}
