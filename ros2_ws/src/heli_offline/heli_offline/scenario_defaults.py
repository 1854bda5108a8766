"""What a scenario file that leaves a key out gets, by key path. No ROS import.

A key a scenario leaves out takes the default its node declares for the same quantity
(config/parameters/<node>.yaml of the node's package); the keys no node holds (the run's duration, the
metrics window, the variant, ...) are declared in heli_offline's own config/parameters/scenario.yaml. The
scenario reader (heli_offline.scenario) and the key paths (heli_offline.key_paths: indexing an omitted
list, the nominal value of a relative draw) both read these declarations, so each default and each rule
is written once.
"""

from functools import cache

from heli_control.laws.registry import LAWS
from heli_runtime.param_schema import declared, declared_defaults

# The stack's nodes, in start order, and the package of each.
NODE_PACKAGES = {'plant_simulator': 'heli_sim', 'sensor_noise': 'heli_sim', 'reference_generator': 'heli_control',
                 'rise_controller': 'heli_control'}


def node_declarations(node):
    """The parameter declarations of one of the stack's nodes (heli_runtime.param_schema)."""
    return declared(NODE_PACKAGES[node], node)


def scenario_declarations():
    """The declarations of the scenario keys no node holds (config/parameters/scenario.yaml)."""
    return declared('heli_offline', 'scenario')


def node_defaults(node):
    """The declared defaults of one of the stack's nodes, by parameter name."""
    return declared_defaults(NODE_PACKAGES[node], node)


def _degrees(node, name):
    """The degrees the default of parameter `name` of `node` is written in (`!degrees`)."""
    degrees = declared(NODE_PACKAGES[node], node)[name].default.degrees
    return list(degrees) if isinstance(degrees, list) else degrees


@cache
def scenario_defaults():
    """{key path: default} of every list and scalar key a study or an override may address by default."""
    plant, noise = node_defaults('plant_simulator'), node_defaults('sensor_noise')
    reference, controller = node_defaults('reference_generator'), node_defaults('rise_controller')
    own = scenario_declarations().defaults()
    # Every registered law's gains, by their scenario key `controller.<gain>` (each law's own names).
    gains = {f'controller.{name}': [float(v) for v in rule.default] for law in LAWS.values()
             for name, rule in law.gain_rules().items() if name in law.gain_names}
    return {
        'initial_state': list(plant['initial_state']), **gains,
        'reference.amplitude_deg': _degrees('reference_generator', 'amplitude'),
        'reference.offset_deg': [float(v) for v in reference['offset']],
        'duration': own['duration'], 'physics_rate': plant['physics_rate'], 'control_rate': controller['rate'],
        'noise.snr_db': noise['snr_db'], 'noise.seed': noise['seed'], 'disturbance.seed': plant['disturbance_seed'],
        'disturbance.frequency': plant['disturbance_frequency'], 'reference.frequency': reference['frequency'],
        'reference.phase': reference['phase'], 'metrics.window': own['metrics.window'],
        'metrics.divergence_limit_deg': _degrees('plant_simulator', 'attitude_limit'),
        # The servo figures an `actuators:` section leaves out (the section itself is optional).
        **{f'actuators.{key}': [float(v) for v in plant[f'actuator_{key}']]
           for key in ('time_constant', 'rate_limit', 'travel', 'dead_band')},
    }
