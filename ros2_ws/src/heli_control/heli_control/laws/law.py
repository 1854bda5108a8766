"""What a control law gives the controller node, the offline loop, the compiled core and the studies. No ROS.

A law lives in a folder of its own under heli_control/laws (its Python reference, its compiled kernel, the
declarations of its gains, its doc page) and is registered once, in heli_control.laws.registry. Everything
that runs a law goes through the `Law` record here:

- `gain_names`, `gain_rules()`: the law's own gains (besides the sign matrix `d`, which every law shares)
  and the declared rule of each, `d` included; `declarations()`: the law's parameters.yaml (the gains the
  controller node declares when it runs this law, beside its own parameters). Every law's gains include
  `windup_limit` (per axis, servo units, declared default 0: off), its anti-windup: the law knows the
  servos' travel only through it (the controller does not see the plant's parameters), and where the
  part of the command its integral states make is beyond it and their next update would push it further
  out, they hold for that tick (conditional integration; off, the law's operations are unchanged);
- `create_gains(values)`: the gains object from {name: value} (checked by the rules; GainError
  otherwise); a gains object has `describe()` ({name: list}) and `replace(**changes)`;
- `reference(gains, period)` and `compiled(gains, period)`: the law's controller, readable and compiled
  (equal bit for bit), each with `reset(hold)` (the next tick is t0 and its command equals `hold`, the
  command in force: bumpless), `set_gains(gains)` (bumpless, from the next tick), `step(...)` (a record of
  the tick), `advance(...)` (the command only) and `internals()` ({name: array of 3} of the newest tick,
  the names in `internals`);
- `kernel`, `kernel_gains(gains)`, `kernel_state_rows`: the compiled core's form of the law, one axis at
  one tick: `kernel(e2, first, state, gains, axis, period) -> delta` on a (kernel_state_rows, 3) state
  array it owns and the (rows, 3) array `kernel_gains` gives; `first` marks t0 (the command in force is
  zero there);
- `state_type`, `state_topic`: the message of the law's internals (heli_msgs; its fields after header,
  tick and t0 are names of `internals` or of the gains) and the controller's topic for it;
- `sources`: the files the kernel is compiled from (the compiled core's cache is keyed on them).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np


class GainError(ValueError):
    """A gain breaks its declared rule; the message names the gain, the axis index and the value."""


def checked_gain(rules, name, value):
    """`value` as a read-only array of 3 floats obeying `rules[name]` (a law's gain_rules()); GainError
    naming the gain, the axis and the value otherwise."""
    try:
        values = [float(v) for v in np.asarray(value, dtype=float).reshape(-1)]
    except (TypeError, ValueError):
        raise GainError(f'{name}: expected a list of 3 numbers, got {value!r}') from None
    found = rules[name].violation(values)
    if found is not None:
        raise GainError(f'{found[0]}: {found[1]}')
    arr = np.array(values)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Law:
    name: str
    description: str
    gain_names: tuple
    gain_rules: object          # () -> {name: ParameterSpec}, `d` included
    declarations: object        # () -> heli_runtime.param_schema.NodeDeclarations of the own gains
    gains_type: type
    reference: type
    compiled: type
    internals: tuple
    state_type: str
    state_topic: str
    kernel: object
    kernel_gains: object        # (gains) -> np.ndarray (rows, 3)
    kernel_state_rows: int
    sources: tuple
    doc: Path

    @property
    def parameter_names(self):
        """The node parameters holding this law's gains: its own and the shared sign matrix `d`."""
        return (*self.gain_names, 'd')

    def create_gains(self, values):
        """The gains object of {name: value} (every name of `parameter_names`)."""
        missing = [name for name in self.parameter_names if name not in values]
        if missing:
            raise GainError(f"law {self.name}: no value for {', '.join(missing)}")
        return self.gains_type.create(**{name: values[name] for name in self.parameter_names})

    def default_gains(self, d=None):
        """The declared default of every gain (D: `d` when given)."""
        values = {name: rule.default for name, rule in self.gain_rules().items()}
        if d is not None:
            values['d'] = d
        return self.create_gains(values)
