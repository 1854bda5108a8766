"""The control laws by name: the one place a law is registered (one line per law). No ROS import."""

import importlib
from dataclasses import replace
from functools import cache

from heli_runtime.param_schema import declared

from heli_control.laws.law import GainError


def _registered(*folders):
    """{name: Law} of the law folders (heli_control/laws/<folder>, each exporting LAW), in order."""
    laws = [importlib.import_module(f'heli_control.laws.{folder}').LAW for folder in folders]
    return {law.name: law for law in laws}


# The registration: one folder name per law.
LAWS = _registered('rise', 'super_twisting')
DEFAULT_LAW = 'rise'


def law_named(name):
    """The registered law `name`; GainError naming the value and the known laws otherwise."""
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise GainError(f"law {name!r}: no such law (known laws: {', '.join(LAWS)})") from None


def law_of_gain(name):
    """The laws whose own gains include `name` (for an error on a gain given to the wrong law)."""
    return [law.name for law in LAWS.values() if name in law.gain_names]


def kernel_sources():
    """Every law's compiled source file (the offline core's cache key)."""
    return tuple(path for law in LAWS.values() for path in law.sources)


@cache
def controller_declarations(law_name=DEFAULT_LAW):
    """The controller node's parameter declarations when it runs law `law_name`: its own
    (config/parameters/rise_controller.yaml, `d` and `law` among them) and the law's gains (the law's
    parameters.yaml). GainError for an unknown law."""
    law = law_named(law_name)
    node = declared('heli_control', 'rise_controller')
    return replace(node, specs=[*node.specs, *law.declarations().specs])


def declarations_for_node(law_name, given):
    """`controller_declarations(law_name)` for a node started with the parameter values `given` ({name:
    value}); ValueError naming the parameter and the value for an unknown law or a gain of another law."""
    try:
        declarations = controller_declarations(law_name)
    except GainError as exc:
        raise ValueError(f'parameter {exc}') from None
    for name, value in given.items():
        owners = law_of_gain(name)
        if owners and name not in declarations.by_name:
            raise ValueError(f"parameter {name}: a gain of law {', '.join(owners)}, not of law {law_name!r} (its "
                             f"gains: {', '.join(law_named(law_name).parameter_names)}), got {value!r}")
    return declarations
