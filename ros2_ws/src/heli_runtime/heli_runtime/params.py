"""Node parameters declared from the node's parameter file, checked at start-up and at every run-time set.

The declarations (name, type, default, description, unit, rule, read-only) come from
`<package>/config/parameters/<node>.yaml`, read by heli_runtime.param_schema (no ROS). This module turns
them into ParameterDescriptors (`ros2 param describe` shows description, unit and rule) and guards the
node: any set that breaks a rule is refused with a reason naming the parameter, the value and the rule.
rclpy's own refusals ("Trying to set a read-only parameter", "Wrong parameter type") name neither the
value nor, for a type, the parameter, so the guard enforces "fixed at start-up" and the types itself
(descriptors are dynamically typed, and an integer given for a floating-point parameter, as YAML writes
`500`, is accepted as 500.0).
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from heli_runtime.param_schema import ParameterSpec, declared, plain  # noqa: F401  (re-exported)


def descriptor(spec):
    """The ParameterDescriptor of one declared parameter."""
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    desc = ParameterDescriptor(name=spec.name, description=text, dynamic_typing=True,
                               additional_constraints=spec.rule())
    if spec.minimum is not None and spec.maximum is not None:
        if spec.type == 'integer':
            desc.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=0)]
        elif spec.type in ('double', 'double_array') and spec.unset is None:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum),
                                                            to_value=float(spec.maximum), step=0.0)]
    return desc


class NodeParameters:
    """The parameters of one node: declared, checked, and guarded against bad run-time sets.

    `declarations`: a heli_runtime.param_schema.NodeDeclarations (or a list of ParameterSpec).
    `on_change(changes)` (optional) sees every accepted run-time set as {name: value} before it is
    applied and may refuse it by returning a reason (a rule across parameters, such as the gains).
    `on_applied(values)` (optional) gets {name: value} of the node's parameters after a run-time set has
    taken effect: the node pushes them into its logic classes there.
    """

    def __init__(self, node, declarations, on_change=None, on_applied=None):
        specs = getattr(declarations, 'specs', declarations)
        self.node = node
        self.specs = {spec.name: spec for spec in specs}
        self.on_change = on_change
        self.on_applied = on_applied
        for spec in specs:
            default = plain(spec.default)
            try:
                node.declare_parameter(spec.name, default, descriptor(spec))
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                # rclpy's own range check refused a start-up value: one line, naming parameter and value.
                override = getattr(node, '_parameter_overrides', {}).get(spec.name)
                reason = spec.check(override.value) if override is not None else None
                raise ValueError(f'parameter {reason or spec.name + ": " + str(exc).split("Reason: ")[-1]}') from None
            value = node.get_parameter(spec.name).value
            reason = spec.check(value)
            if reason is not None:
                raise ValueError(f'parameter {reason}')
            fixed = spec.coerce(value)
            if type(fixed) is not type(value):
                # Store the coerced value before the guard exists: start-up is not a run-time set.
                node.set_parameters([Parameter(spec.name, value=fixed)])
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        if on_applied is not None:
            node.add_post_set_parameters_callback(self._applied)

    def __getitem__(self, name):
        return self.node.get_parameter(name).value

    def values(self):
        return {name: self[name] for name in self.specs}

    def _applied(self, params):
        values = {p.name: p.value for p in params if p.name in self.specs}
        if values:
            self.on_applied(values)

    def _coerce(self, params):
        return [Parameter(p.name, value=self.specs[p.name].coerce(p.value)) if p.name in self.specs else p
                for p in params]

    def _validate(self, params):
        changes = {}
        for param in params:
            spec = self.specs.get(param.name)
            if spec is None:
                continue
            if spec.read_only:
                return SetParametersResult(
                    successful=False,
                    reason=f'{spec.name}: fixed at start-up (restart the node to change it); refused {param.value!r}')
            reason = spec.check(param.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            changes[param.name] = param.value
        if changes and self.on_change is not None:
            reason = self.on_change(changes)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)
