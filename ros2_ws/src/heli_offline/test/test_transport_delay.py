"""The scenario key transport_delay_ticks in the offline loop: the command of tick k acts at tick k + n."""

import numpy as np
import pytest

from heli_bringup.stack_parameters import stack_parameters
from heli_runtime.config_schema import ConfigError
from heli_sim.plant import Plant

from heli_offline.scenario import load_scenario
from heli_offline.simulation import fast_path_refusal, run_offline


def test_default_is_no_delay_and_maps_to_the_plant_parameter():
    scenario = load_scenario('paper', {'duration': 0.1})
    assert scenario.transport_delay_ticks == 0
    assert fast_path_refusal(scenario) is None
    delayed = load_scenario('paper', {'duration': 0.1, 'transport_delay_ticks': 5})
    assert stack_parameters(delayed)['plant_simulator']['command_delay_ticks'] == 5
    assert delayed.describe()['transport_delay_ticks'] == 5


def test_offline_plant_applies_the_command_of_n_ticks_before():
    """Replaying the logged commands shifted by n ticks through a bare plant gives the logged states."""
    n = 3
    scenario = load_scenario('paper', {'duration': 0.2, 'transport_delay_ticks': n})
    traj = run_offline(scenario)
    plant = Plant(scenario.model, scenario.disturbance, scenario.physics_rate, scenario.initial_state)
    for k in range(len(traj.t)):
        np.testing.assert_array_equal(plant.eta, traj.eta[k])
        applied = traj.delta[k - n] if k >= n else np.zeros(3)
        for _ in range(scenario.substeps):
            plant.step(tuple(applied))


def test_fast_path_refuses_a_delayed_scenario():
    scenario = load_scenario('paper', {'duration': 0.1, 'transport_delay_ticks': 2})
    assert fast_path_refusal(scenario) == ('transport_delay_ticks = 2: the fast path has no delay line; '
                                           'use run_offline')


@pytest.mark.parametrize('bad, message', [
    (-1, "key 'transport_delay_ticks': must be >= 0, got -1"),
    (1.5, "key 'transport_delay_ticks': expected an integer, got 1.5"),
])
def test_bad_delay_names_the_key_and_value(bad, message):
    with pytest.raises(ConfigError, match=message.replace('.', r'\.')):
        load_scenario('paper', {'transport_delay_ticks': bad})
