"""A scenario as ROS parameters of the four nodes: the one mapping used by the one-process harness,
the process launcher and the launch file, so that every way of starting the stack runs the same
configuration as the offline simulation. Every value is checked against the node's parameter
declarations (config/parameters/<node>.yaml of its package): a mapping that names an undeclared
parameter or breaks a rule fails here, naming the node, the parameter, the value and the rule, not at
a node's start-up. No ROS import.
"""

import math

from heli_control.laws.registry import DEFAULT_LAW, controller_declarations
from heli_control.reference import reference_parameters
from heli_offline.scenario_defaults import NODE_PACKAGES
from heli_runtime.param_schema import declared
from heli_sim.actuators import actuator_parameters

# (package, node) of the stack's nodes, in start order.
STACK_NODES = tuple((package, node) for node, package in NODE_PACKAGES.items())
NODE_NAMES = tuple(node for _, node in STACK_NODES)
# Where the plant's three peers take time from in lockstep. 'stamps' (default): from the stamps of the
# messages they answer, their own clocks on system time (use_sim_time false), so /clock reaches only
# the reference generator, which acts on it, and tools. 'sim_time': their clocks follow /clock too
# (use_sim_time true), which costs three more /clock deliveries per tick and changes nothing in the
# loop: every lockstep decision is taken on message stamps. 'lean': as 'stamps', and the plant publishes
# /clock with every LEAN_CLOCK_TICKS-th state only, the reference generator answering each /clock with the
# references of the next LEAN_CLOCK_TICKS ticks (lockstep_clock_ticks, lockstep_lookahead_ticks): per tick
# the loop is then the four hand-offs true_state, measured_state, reference, servo_command. The same loop
# again, tick for tick; tools see /clock in steps of LEAN_CLOCK_TICKS control periods.
PEER_CLOCKS = ('stamps', 'sim_time', 'lean')
LEAN_CLOCK_TICKS = 10


# The nodes that verify a stream (servo_command, true_state, measured_state and reference); all four nodes of
# the stack sign the stream they write, with the one key of the run.
READERS = ('plant_simulator', 'sensor_noise', 'rise_controller')
KEY_HOLDERS = ('sensor_noise', 'reference_generator', 'rise_controller', 'plant_simulator')

def stack_parameters(scenario, timing='lockstep', duration=None, peer_clock='stamps'):
    """{node name: {parameter: value}} for `scenario`. Values are exact (the noise sigma and the
    disturbance coefficients are passed as numbers, not re-derived from seeds). `peer_clock`: see
    PEER_CLOCKS (lockstep only; in realtime every node runs on system time)."""
    if peer_clock not in PEER_CLOCKS:
        raise ValueError(f"peer_clock: expected one of {', '.join(PEER_CLOCKS)}, got {peer_clock!r}")
    lockstep = timing == 'lockstep'
    sim_time = {'use_sim_time': lockstep and peer_clock == 'sim_time'}
    clock_ticks = LEAN_CLOCK_TICKS if lockstep and peer_clock == 'lean' else 1
    noise_sigma = scenario.noise.sigma
    noise_on = bool(noise_sigma.any())
    mapping = {
        'plant_simulator': {
            'timing_mode': timing, 'physics_rate': scenario.physics_rate, 'state_rate': scenario.control_rate,
            'model': scenario.model_file(),
            'disturbance_seed': -1 if scenario.disturbance.seed is None else int(scenario.disturbance.seed),
            'disturbance_coefficients': scenario.disturbance.coefficients.reshape(-1).tolist(),
            'disturbance_frequency': scenario.disturbance.frequency,
            'initial_state': scenario.initial_state.tolist(),
            'duration': scenario.duration if duration is None else duration,
            'attitude_limit': math.radians(scenario.divergence_limit_deg),
            'command_delay_ticks': scenario.transport_delay_ticks,
            'lockstep_clock_ticks': clock_ticks,
            **actuator_parameters(scenario.actuators),
        },
        'sensor_noise': {
            **sim_time, 'noise_mode': 'sigma' if noise_on else 'off',
            'sigma_eta': noise_sigma[:3].tolist(), 'sigma_eta_dot': noise_sigma[3:].tolist(),
            'seed': int(scenario.noise.seed),
            'expected_rate': scenario.control_rate,
            'drop_fraction': scenario.noise_config.get('drop_fraction', 0.0),
            'drop_seed': scenario.noise_config.get('drop_seed', 0),
        },
        'reference_generator': {
            **sim_time, 'timing_mode': timing, 'rate': scenario.control_rate,
            'lockstep_lookahead_ticks': clock_ticks, **reference_parameters(scenario.reference),
        },
        'rise_controller': {
            **sim_time, 'timing_mode': timing, 'rate': scenario.control_rate, **_law_gains(scenario),
        },
    }
    return {node: node_declarations(package, node, scenario.law.name).check_values(mapping[node])
            for package, node in STACK_NODES}


def node_declarations(package, node, law=DEFAULT_LAW):
    """The parameter declarations of one node of the stack (the controller's: when it runs `law`, its own
    and that law's gains)."""
    return controller_declarations(law) if node == 'rise_controller' else declared(package, node)


def _law_gains(scenario):
    """The controller node's `law` and that law's gain parameters, from the scenario's law."""
    law, gains = scenario.law, scenario.gains.describe()
    return {'law': law.name, **{name: gains[name] for name in law.parameter_names}}


def parameter_file_key(node):
    """The key of `node` in a ROS 2 parameter file: `/**/<node>`, the node of that name under any namespace
    (a bare `<node>` would only match it in the root namespace), so one file serves every vehicle."""
    return f'/**/{node}'


def as_ros_parameter_file(parameters):
    """The mapping as a ROS 2 parameter YAML document ({'/**/<node>': {ros__parameters: {...}}})."""
    return {parameter_file_key(node): {'ros__parameters': values} for node, values in parameters.items()}


def parameter_file_text(scenario, timing):
    """The ROS parameter YAML of `scenario` in `timing` mode (realtime: the plant runs forever)."""
    import yaml
    doc = as_ros_parameter_file(stack_parameters(scenario, timing, 0.0 if timing == 'realtime' else None))
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)


def main(argv=None):
    """Print the ROS parameter file of a scenario: python -m heli_bringup.stack_parameters [scenario] [timing]."""
    import sys

    from heli_offline.scenario import load_scenario
    argv = sys.argv[1:] if argv is None else argv
    scenario = load_scenario(argv[0] if argv else 'paper')
    sys.stdout.write(parameter_file_text(scenario, argv[1] if len(argv) > 1 else 'realtime'))


if __name__ == '__main__':
    main()
