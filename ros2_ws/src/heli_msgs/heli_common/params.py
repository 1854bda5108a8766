"""Declaring node parameters with descriptions and ranges, and checking values set at run time.

`ParameterSpec` carries what `ParameterDescriptor` shows a user (`ros2 param describe`) and the rule the
node enforces; `declare_all` declares a list of them, `check` returns the reason a new value breaks
its rule (naming the parameter, the value and the rule) or None.
"""

import math
from dataclasses import dataclass, field

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterException


@dataclass
class ParameterSpec:
    name: str
    default: object
    description: str
    minimum: float = None
    maximum: float = None
    choices: tuple = ()
    length: int = None          # for arrays: required number of elements
    read_only: bool = False
    extra: dict = field(default_factory=dict)

    def descriptor(self):
        constraints = []
        if self.choices:
            constraints.append('one of ' + ', '.join(map(str, self.choices)))
        if self.length is not None:
            constraints.append(f'{self.length} values')
        if self.minimum is not None or self.maximum is not None:
            constraints.append(f'each in [{_fmt(self.minimum)}, {_fmt(self.maximum)}]')
        desc = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                   additional_constraints='; '.join(constraints))
        if self.minimum is not None and self.maximum is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                desc.integer_range = [IntegerRange(from_value=int(self.minimum), to_value=int(self.maximum), step=0)]
            elif isinstance(self.default, float):
                desc.floating_point_range = [FloatingPointRange(from_value=float(self.minimum),
                                                                to_value=float(self.maximum), step=0.0)]
        return desc

    def check(self, value):
        """None if `value` obeys this parameter's rule, else the reason."""
        values = list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else [value]
        if self.length is not None and len(values) != self.length:
            return f'{self.name}: expected {self.length} values, got {list(values)!r}'
        if self.choices and value not in self.choices:
            return f'{self.name}: expected one of {", ".join(map(str, self.choices))}, got {value!r}'
        for i, v in enumerate(values):
            label = f'{self.name}[{i}]' if len(values) > 1 or self.length else self.name
            if isinstance(v, float) and not math.isfinite(v):
                return f'{label}: expected a finite number, got {v!r}'
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                if self.minimum is not None and v < self.minimum:
                    return f'{label}: must be >= {_fmt(self.minimum)}, got {v!r}'
                if self.maximum is not None and v > self.maximum:
                    return f'{label}: must be <= {_fmt(self.maximum)}, got {v!r}'
        return None


def _fmt(x):
    return '-inf' if x is None else f'{x:g}'


def declare_all(node, specs):
    """Declare every spec on the node; values given at start-up are checked too (a bad start-up value
    is refused by raising, before the node does anything)."""
    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except ParameterException as exc:
            # rclpy refuses an out-of-range or wrongly typed start-up value itself (descriptor range,
            # static typing): the same one-line reason as our own rule, not a traceback.
            raise ValueError(f'node {node.get_name()}: parameter {_startup_refusal(node, spec, exc)}') from None
        reason = spec.check(node.get_parameter(spec.name).value)
        if reason is not None:
            raise ValueError(f'node {node.get_name()}: parameter {reason}')
    return {spec.name: spec for spec in specs}


def _startup_refusal(node, spec, exc):
    override = getattr(node, '_parameter_overrides', {}).get(spec.name)
    if override is None:
        return f'{spec.name}: {exc}'
    value = override.value
    if isinstance(exc, InvalidParameterTypeException):
        return f'{spec.name}: expected a value of type {type(spec.default).__name__}, got {value!r}'
    return spec.check(value) or f'{spec.name}: {exc}'


def values(node, specs):
    return {name: node.get_parameter(name).value for name in specs}
