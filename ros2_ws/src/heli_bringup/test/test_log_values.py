"""The nodes' start-up logs print the scenario's values as the scenario file writes them: the plant names
the disturbance seed the scenario gave (its parameters carry the coefficients and the seed), the
reference generator its amplitudes in whole degrees."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from heli_control.reference_node import ReferenceGeneratorNode
from heli_offline.scenario import load_scenario
from heli_sim.disturbance import Disturbance
from heli_sim.plant_node import PlantSimulatorNode

from heli_bringup.stack_parameters import stack_parameters


@pytest.fixture
def context(ros_domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _node(cls, values, context):
    return cls(parameter_overrides=[Parameter(n, value=v) for n, v in values.items()], context=context)


@pytest.mark.parametrize('overrides,seed', [({}, 7), ({'disturbance.seed': 11}, 11)], ids=['paper', 'seed_11'])
def test_plant_logs_the_scenarios_disturbance_seed(context, capfd, overrides, seed):
    params = {**stack_parameters(load_scenario('paper', overrides), 'lockstep')['plant_simulator'],
              'command_auth': 'off'}
    assert params['disturbance_seed'] == seed and len(params['disturbance_coefficients']) == 6
    node = _node(PlantSimulatorNode, params, context)
    try:
        assert node.loop.plant.disturbance.describe()['seed'] == seed
        assert node.loop.plant.disturbance.coefficients.reshape(-1).tolist() == params['disturbance_coefficients']
    finally:
        node.destroy_node()
    err = capfd.readouterr().err
    assert f"disturbance {{'seed': {seed}, 'frequency': 10.0," in err, err


def test_plant_does_not_name_a_seed_for_coefficients_that_are_not_its_draw(context, capfd):
    coefficients = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert Disturbance.from_seed(7).coefficients.reshape(-1).tolist() != coefficients
    node = _node(PlantSimulatorNode, {'disturbance_seed': 7, 'disturbance_coefficients': coefficients,
                                         'command_auth': 'off'}, context)
    try:
        assert node.loop.plant.disturbance.describe()['seed'] is None
        assert node.loop.plant.disturbance.coefficients.reshape(-1).tolist() == coefficients
    finally:
        node.destroy_node()
    assert "disturbance {'seed': None, 'frequency': 10.0, 'coefficients': [[0.1, 0.2]," in capfd.readouterr().err


def test_reference_logs_amplitudes_as_written(context, capfd):
    node = _node(ReferenceGeneratorNode, stack_parameters(load_scenario('paper'), 'lockstep')['reference_generator'],
                 context)
    node.destroy_node()
    err = capfd.readouterr().err
    assert "'amplitude_deg': [10.0, 15.0, 20.0]" in err and '14.999' not in err, err
