"""Distributions a study draws scenario keys from. No ROS import.

A study file writes one as a one-key mapping:

    {uniform: [low, high]}          uniform on [low, high]
    {normal: [mean, sd]}            normal; optional `low` / `high` truncate it (redrawn until inside)
    {relative: 20}                  uniform within +-20 % of the key's nominal value in the scenario
    {choice: [a, b, c]}             one of the values, equally likely
    {integer: [low, high]}          an integer of low..high, both included
    run_seed                        the run's own seed (an integer derived from the study seed and the run index)

Each distribution also lists its `support_points`: the values at the edges of what it can draw (both
ends of an interval; every value of a choice; a very large magnitude for an unbounded normal). The study
builds the scenario at each of them before any run starts, so that a distribution that lets a key break
its rule (K <= 0, alpha < 1/2, a negative rotor speed, a non-integer seed) is refused up front.
"""

import math

import numpy as np

from heli_runtime.config_schema import ConfigError, check_number

# Stand-in for "unbounded" when checking the support of an untruncated normal distribution.
UNBOUNDED = 1.0e12


class Distribution:
    name = ''

    def draw(self, rng):
        raise NotImplementedError

    def support_points(self):
        raise NotImplementedError

    def bounds(self):
        """(low, high) of a bounded interval distribution; None otherwise (sensitivity needs bounds)."""
        return None

    def describe(self):
        raise NotImplementedError


class Uniform(Distribution):
    name = 'uniform'

    def __init__(self, low, high):
        self.low, self.high = low, high

    def draw(self, rng):
        return float(rng.uniform(self.low, self.high))

    def support_points(self):
        return [self.low, self.high]

    def bounds(self):
        return self.low, self.high

    def describe(self):
        return f'uniform [{self.low:g}, {self.high:g}]'


class Relative(Uniform):
    name = 'relative'

    def __init__(self, percent, nominal):
        span = abs(nominal) * percent / 100.0
        super().__init__(nominal - span, nominal + span)
        self.percent, self.nominal = percent, nominal

    def describe(self):
        return f'+-{self.percent:g} % of {self.nominal:g} (uniform [{self.low:g}, {self.high:g}])'


class Normal(Distribution):
    name = 'normal'

    def __init__(self, mean, sd, low=None, high=None):
        self.mean, self.sd, self.low, self.high = mean, sd, low, high

    def draw(self, rng):
        for _ in range(10000):
            x = float(rng.normal(self.mean, self.sd))
            if (self.low is None or x >= self.low) and (self.high is None or x <= self.high):
                return x
        raise RuntimeError(f'normal({self.mean:g}, {self.sd:g}) truncated to [{self.low}, {self.high}]: '
                           f'no draw inside in 10000 tries')

    def support_points(self):
        low = self.mean - UNBOUNDED * self.sd if self.low is None else self.low
        high = self.mean + UNBOUNDED * self.sd if self.high is None else self.high
        return [low, high]

    def describe(self):
        cut = '' if self.low is None and self.high is None else f' truncated to [{self.low}, {self.high}]'
        return f'normal(mean {self.mean:g}, sd {self.sd:g}){cut}'


class Choice(Distribution):
    name = 'choice'

    def __init__(self, values):
        self.values = list(values)

    def draw(self, rng):
        value = self.values[int(rng.integers(len(self.values)))]
        return float(value) if isinstance(value, float) else value

    def support_points(self):
        return list(self.values)

    def describe(self):
        return f'choice of {self.values}'


class IntegerRange(Distribution):
    name = 'integer'

    def __init__(self, low, high):
        self.low, self.high = low, high

    def draw(self, rng):
        return int(rng.integers(self.low, self.high + 1))

    def support_points(self):
        return [self.low, self.high]

    def describe(self):
        return f'integer {self.low}..{self.high}'


class RunSeed(Distribution):
    name = 'run_seed'

    def draw(self, rng):
        raise RuntimeError('run_seed is set from the run seed, not drawn')

    def support_points(self):
        return [0, 2 ** 32 - 1]

    def describe(self):
        return "the run's seed"


KINDS = ('uniform', 'normal', 'relative', 'choice', 'integer', 'run_seed')


def parse_distribution(spec, where, nominal=None):
    """A Distribution from its study-file form; `nominal` is a callable giving the key's nominal value
    (only called for `relative`). Errors name `where` (the study field) and the value."""
    if spec == 'run_seed':
        return RunSeed()
    if not isinstance(spec, dict) or len(spec) not in (1, 2, 3):
        raise ConfigError(f"{where}: expected a distribution such as {{uniform: [low, high]}}, "
                          f"{{relative: 20}} or run_seed (one of {', '.join(KINDS)}), got {spec!r}")
    kinds = [k for k in spec if k in KINDS]
    if len(kinds) != 1:
        raise ConfigError(f"{where}: expected exactly one distribution kind (one of {', '.join(KINDS)}), "
                          f'got {spec!r}')
    kind = kinds[0]
    extra = sorted(set(spec) - {kind})
    if extra and (kind != 'normal' or set(extra) - {'low', 'high'}):
        raise ConfigError(f"{where}: unknown key '{extra[0]}' in a {kind} distribution (value {spec[extra[0]]!r})")
    value = spec[kind]
    if kind in ('uniform', 'integer', 'normal'):
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            what = '[mean, sd]' if kind == 'normal' else '[low, high]'
            raise ConfigError(f'{where}.{kind}: expected {what}, got {value!r}')
    if kind == 'uniform':
        low, high = (check_number(v, f'{where}.uniform[{i}]') for i, v in enumerate(value))
        if not low < high:
            raise ConfigError(f'{where}.uniform: low must be < high, got {value!r}')
        return Uniform(low, high)
    if kind == 'integer':
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f'{where}.integer[{i}]: expected an integer, got {v!r}')
        if not value[0] <= value[1]:
            raise ConfigError(f'{where}.integer: low must be <= high, got {value!r}')
        return IntegerRange(int(value[0]), int(value[1]))
    if kind == 'normal':
        mean = check_number(value[0], f'{where}.normal[0]')
        sd = check_number(value[1], f'{where}.normal[1]', minimum=0.0, strict_minimum=True)
        low = None if 'low' not in spec else check_number(spec['low'], f'{where}.low')
        high = None if 'high' not in spec else check_number(spec['high'], f'{where}.high')
        if low is not None and high is not None and not low < high:
            raise ConfigError(f'{where}: low must be < high, got low {low!r}, high {high!r}')
        return Normal(mean, sd, low, high)
    if kind == 'relative':
        percent = check_number(value, f'{where}.relative', minimum=0.0, maximum=100.0, strict_minimum=True)
        nominal_value = nominal()
        if isinstance(nominal_value, bool) or not isinstance(nominal_value, (int, float)) \
                or not math.isfinite(nominal_value):
            raise ConfigError(f'{where}.relative: the nominal value {nominal_value!r} is not a finite number')
        return Relative(percent, float(nominal_value))
    # choice
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f'{where}.choice: expected a non-empty list of values, got {value!r}')
    return Choice(value)


def grid_values(spec, where):
    """The values of one sweep axis: a list, or {linspace: [start, stop, n]}, or {logspace: [a, b, n]}
    (10**a .. 10**b)."""
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise ConfigError(f'{where}: expected a non-empty list of values, got {spec!r}')
        return list(spec)
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ('linspace', 'logspace'):
        kind, value = next(iter(spec.items()))
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise ConfigError(f'{where}.{kind}: expected [start, stop, count], got {value!r}')
        a = check_number(value[0], f'{where}.{kind}[0]')
        b = check_number(value[1], f'{where}.{kind}[1]')
        n = value[2]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f'{where}.{kind}[2]: expected a count >= 1, got {n!r}')
        points = np.linspace(a, b, n) if kind == 'linspace' else np.logspace(a, b, n)
        return [float(v) for v in points]
    raise ConfigError(f'{where}: expected a list of values or {{linspace: [start, stop, count]}}, got {spec!r}')
