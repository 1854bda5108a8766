"""Each parameter declared once: the declaration files (config/parameters/<node>.yaml), what is generated
from them, the nodes' descriptors, and the defaults that other code reads from them.

- The generated files (stack parameter files, docs/parameters.md) equal what
  `python -m heli_bringup.generate_parameters` writes now.
- Every node, the recorder included, declares exactly its file's parameters, each with the file's
  description, unit and rule in its ParameterDescriptor, and refuses a bad start-up value naming it.
- The scenario's defaults, RiseGains.published, the reference shapes and the noise node's signal RMS
  are the declared defaults; the scenario's mapping to node parameters is checked against the
  declarations.
"""

import dataclasses
import math

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

import heli_bags as bag_io
from heli_bags.recorder import RecorderNode
from heli_control.laws.registry import DEFAULT_LAW, LAWS, controller_declarations
from heli_control.laws.rise.law import RiseGains
from heli_control.reference import SineReference, SmoothStepReference
from heli_control.reference_node import ReferenceGeneratorNode
from heli_control.rise_controller_node import RiseControllerNode
from heli_offline.scenario import load_scenario, scenario_from_mapping
from heli_runtime.config_schema import ConfigError
from heli_runtime.param_schema import RCLPY_BUILTIN, declared_defaults, rclpy_builtin
from heli_sim.noise_node import SensorNoiseNode, default_signal_rms
from heli_sim.plant_node import PlantSimulatorNode
from heli_viz.foxglove_node import FoxgloveServerNode

from heli_bringup.generate_parameters import ALL_NODES, outputs
from heli_bringup.stack_parameters import node_declarations, stack_parameters

NODE_CLASSES = {'plant_simulator': PlantSimulatorNode, 'sensor_noise': SensorNoiseNode,
                'reference_generator': ReferenceGeneratorNode, 'rise_controller': RiseControllerNode,
                'heli_recorder': RecorderNode, 'heli_foxglove': FoxgloveServerNode}


def test_generated_files_are_current():
    stale = [str(path) for path, text in outputs().items()
             if not path.exists() or path.read_text(encoding='utf-8') != text]
    assert not stale, f'stale generated files {stale}: run python -m heli_bringup.generate_parameters'


def test_docs_table_lists_every_parameter_of_every_node():
    docs = next(text for path, text in outputs().items() if path.name == 'parameters.md')
    for package, node in ALL_NODES:
        assert f'## {node}\n' in docs
        for spec in node_declarations(package, node).specs:
            assert f'| `{spec.name}` | {spec.type} | `{spec.default_text()}` |' in docs, (node, spec.name)
    assert '| `amplitude` | double_array | `[10, 15, 20] deg` | rad |' in docs
    for law in LAWS.values():
        assert f'### rise_controller, law `{law.name}`\n' in docs
        for spec in law.declarations().specs:
            assert f'| `{spec.name}` | {spec.type} | `{spec.default_text()}` |' in docs, (law.name, spec.name)


@pytest.fixture
def context(ros_domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _make(node, context, tmp_path, **values):
    if node == 'heli_recorder':
        values.setdefault('output', str(tmp_path / 'bag'))
    if node == 'heli_foxglove':
        values.setdefault('port', 0)               # any free port: 8765 may be taken on this machine
    if node in ('plant_simulator', 'sensor_noise', 'rise_controller') and not values.get('command_key_file'):
        values.setdefault('command_auth', 'off')   # a reader's default (on) needs a key to start
    overrides = [Parameter(name, value=value) for name, value in values.items()]
    return NODE_CLASSES[node](context=context, parameter_overrides=overrides)


NODE_LAWS = [(package, node, None) for package, node in ALL_NODES] + [
    ('heli_control', 'rise_controller', law) for law in LAWS if law != DEFAULT_LAW]


@pytest.mark.parametrize('package,node,law', NODE_LAWS, ids=[n + (f'-{law}' if law else '') for _, n, law in NODE_LAWS])
def test_node_declares_its_file_with_description_unit_and_rule(context, tmp_path, package, node, law):
    """Each node declares its file, the controller its own and its law's (the default law's unless `law`)."""
    decl = node_declarations(package, node, law or DEFAULT_LAW)
    instance = _make(node, context, tmp_path, **({'law': law} if law else {}))
    try:
        names = sorted(n for n in instance._parameters if not rclpy_builtin(n))
        assert names == sorted(s.name for s in decl.specs)
        for spec, described in zip(decl.specs, instance.describe_parameters([s.name for s in decl.specs])):
            assert described.description.startswith(spec.description), spec.name
            if spec.unit:
                assert described.description.endswith(f'[{spec.unit}]'), described.description
            assert described.additional_constraints == spec.rule()
            if spec.name in ('output', 'law', 'command_auth', 'port'):
                continue        # the values the test sets: the recorder's bag goes to tmp_path; the law; the
                                # readers' opt-out of authentication (with its default, on, they need a key);
                                # the live server's port
            value = instance.get_parameter(spec.name).value
            assert (list(value) if spec.is_array else value) == decl.defaults()[spec.name]
    finally:
        instance.destroy_node()


@pytest.mark.parametrize('node,values,message', [
    ('heli_recorder', {'chunk_size': 5}, 'parameter chunk_size: must be >= 1024, got 5'),
    ('heli_recorder', {'stamp_source': 'gps'}, "parameter stamp_source: expected one of system, clock, got 'gps'"),
    ('sensor_noise', {'signal_rms_eta': [0.1, 0.2]},
     'parameter signal_rms_eta: expected a list of 3 numbers, got [0.1, 0.2]'),
    ('plant_simulator', {'disturbance_coefficients': [0.1, 0.2]},
     'parameter disturbance_coefficients: expected a list of 6 numbers, got [0.1, 0.2]'),
    ('rise_controller', {'law': 'pid'}, "parameter law 'pid': no such law (known laws: rise, super_twisting)"),
    ('rise_controller', {'law': 'super_twisting', 'k': [1.0, 2.0, 3.0]},
     "parameter k: a gain of law rise, not of law 'super_twisting' (its gains: k1, k2, k3, k4, windup_limit, d), got "
     "[1.0, 2.0, 3.0]"),
    ('rise_controller', {'k1': [1.0, 2.0, 3.0]},
     "parameter k1: a gain of law super_twisting, not of law 'rise' (its gains: k, beta, alpha, windup_limit, d), got "
     "[1.0, 2.0, 3.0]"),
    ('rise_controller', {'law': 'super_twisting', 'k1': [1.0, -2.0, 3.0]}, 'parameter k1'),
])
def test_bad_start_up_value_is_refused_naming_it(context, tmp_path, node, values, message):
    with pytest.raises(ValueError) as info:
        _make(node, context, tmp_path, **values)
    assert str(info.value).startswith(message), str(info.value)


# ----- defaults written once -----

def test_scenario_defaults_are_the_declared_node_defaults():
    plant = declared_defaults('heli_sim', 'plant_simulator')
    controller = controller_declarations('rise').defaults()
    reference = declared_defaults('heli_control', 'reference_generator')
    noise = declared_defaults('heli_sim', 'sensor_noise')
    s = scenario_from_mapping({'controller': {'d': 'auto'}})
    assert (s.physics_rate, s.control_rate) == (plant['physics_rate'], controller['rate'])
    assert s.gains.k.tolist() == controller['k'] and s.gains.beta.tolist() == controller['beta']
    assert s.gains.alpha.tolist() == controller['alpha']
    assert s.gains.d.tolist() == controller['d']      # the SDU of the default model agrees with the default
    assert s.reference.amplitude.tolist() == reference['amplitude']
    assert s.reference.frequency == reference['frequency']
    assert s.noise.seed == noise['seed'] and s.noise_config['snr_db'] == noise['snr_db']
    assert s.initial_state.tolist() == plant['initial_state']
    assert math.radians(s.divergence_limit_deg) == plant['attitude_limit']
    assert s.disturbance.frequency == plant['disturbance_frequency']


def test_math_classes_take_the_declared_defaults():
    reference = declared_defaults('heli_control', 'reference_generator')
    sine = SineReference()
    assert sine.amplitude.tolist() == reference['amplitude'] == [math.radians(a) for a in (10.0, 15.0, 20.0)]
    step = SmoothStepReference()
    assert step.final.tolist() == reference['final'] and step.duration == reference['step_duration']
    g = RiseGains.published()
    controller = controller_declarations('rise').defaults()
    assert [g.k.tolist(), g.beta.tolist(), g.alpha.tolist(), g.d.tolist()] == [
        controller['k'], controller['beta'], controller['alpha'], controller['d']]
    rms_eta, rms_rate = default_signal_rms()
    np.testing.assert_array_equal(rms_eta, sine.rms()[0])
    np.testing.assert_allclose(rms_rate, sine.rms()[1], rtol=1e-15)
    recorder = declared_defaults('heli_bags', 'heli_recorder')
    assert (recorder['chunk_size'], recorder['max_chunk_age']) == (bag_io.DEFAULT_CHUNK_SIZE,
                                                                   bag_io.DEFAULT_MAX_CHUNK_AGE)


def test_scenario_mapping_is_checked_against_the_declarations():
    params = stack_parameters(load_scenario('paper'), 'lockstep')
    for package, node in ALL_NODES[:4]:
        assert set(params[node]) - set(RCLPY_BUILTIN) <= set(node_declarations(package, node).by_name)
    # A scenario file is refused by the rule of the parameter a key becomes; a Scenario built in code
    # past that reader is refused by the same rule when it is mapped to the nodes.
    with pytest.raises(ConfigError, match=r"key 'control_rate': must be >= 1, got 0\.5$"):
        load_scenario('paper', {'control_rate': 0.5, 'physics_rate': 1.0})
    slow = dataclasses.replace(load_scenario('paper', {'control_rate': 1.0, 'physics_rate': 1.0}), control_rate=0.5)
    with pytest.raises(ValueError, match=r'^plant_simulator: parameter state_rate: must be >= 1, got 0\.5$'):
        stack_parameters(slow, 'lockstep')
