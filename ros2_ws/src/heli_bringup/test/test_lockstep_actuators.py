"""Servo dynamics through the ROS 2 stack in lockstep: the plant node flies the scenario's `actuators:`
section (its `actuator_*` parameters, heli_bringup.stack_parameters), so a lockstep run equals the offline
loop of the same scenario to 1e-9, as without servos (test_stack_lockstep.py), for both laws."""

import numpy as np
import pytest

from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline
from heli_testing.trajectories import assert_equals_offline

from heli_bringup.harness import run_stack
from heli_bringup.stack_parameters import stack_parameters


def test_the_plant_node_gets_the_scenarios_servos():
    plant = stack_parameters(load_scenario('realistic_servos'))['plant_simulator']
    assert plant['actuators'] is True and plant['actuator_mixer'] == 'ccpm120'
    assert plant['actuator_time_constant'] == [0.025, 0.025, 0.025]
    assert stack_parameters(load_scenario('paper'))['plant_simulator']['actuators'] is False


@pytest.mark.parametrize('overrides', [
    pytest.param({}, id='realistic_servos'),
    # One servo per channel, lon and lat commanded beyond their travel, a rate limit of none (0) on ped.
    pytest.param({'actuators.mixer': 'none', 'actuators.travel': [0.5, 0.3, 8.0],
                  'actuators.rate_limit': [8.0, 13.3, 0.0]}, id='none-saturating'),
    pytest.param({'controller.law': 'super_twisting'}, id='super_twisting'),
])
def test_lockstep_with_servos_equals_offline(overrides, ros_domain_id):
    scenario = load_scenario('realistic_servos', {'duration': 3.0, **overrides})
    offline = run_offline(scenario)
    stack = run_stack(scenario, executor='events', domain_id=ros_domain_id)
    assert_equals_offline(stack, offline)
    ideal = run_offline(load_scenario('paper', {'duration': 3.0}))
    assert np.max(np.abs(stack.eta - ideal.eta)) > 1e-6   # the servos act on both sides, not on neither
