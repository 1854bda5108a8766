"""Offline safety figures, short versions of ./heli bench safety_figures (deterministic: the scenario's seeds):
the model-free failsafe outlives servo centre, a bumpless restart or gain change moves no servo and
keeps the attitude, the law restarting from zero does not. Scenario: the fault tests' hover (no
disturbance, 250 Hz control), faults at t = 3 s."""

import math

import numpy as np
import pytest

from heli_studies import safety as study

T_FAULT = 3.0


@pytest.fixture(scope='module')
def scenario():
    return study.fault_test_scenario()


def test_hold_filtered_outlives_servo_centre_after_a_deactivate(scenario):
    centre = study.survival(scenario, 'deactivate', 'centre', T_FAULT, horizon=3.0)
    held = study.survival(scenario, 'deactivate', 'hold_filtered', T_FAULT, horizon=3.0)
    assert centre is not None and centre < 0.7, centre          # centre turns it over within ~0.5 s
    assert held is None or held > 2.0, held                     # the learned trim holds it for seconds


def test_bumpless_reset_moves_no_servo_and_keeps_the_attitude(scenario):
    e1, step, _ = study.recovery_excursion(scenario, True, t_loss=T_FAULT, loss=0.0, window=2.0)
    assert np.all(step == 0.0), step
    assert math.degrees(e1.max()) < 0.5, np.degrees(e1)           # the goal
    e1_zero, step_zero, _ = study.recovery_excursion(scenario, False, t_loss=T_FAULT, loss=0.0, window=2.0)
    assert abs(step_zero[2]) > 2.0, step_zero                   # the old restart: ~2.4 units on delta_ped
    assert math.degrees(e1_zero[2]) > 1.0 and e1_zero[2] > 2 * e1[2], (np.degrees(e1_zero), np.degrees(e1))


def test_bumpless_gain_change_moves_no_servo(scenario):
    new = scenario.gains.replace(k=scenario.gains.k * 1.5)
    bumpless = study.fly(scenario, T_FAULT + 0.1, bumpless=True, t_gains=T_FAULT, new_gains=new)
    plain = study.fly(scenario, T_FAULT + 0.1, bumpless=False, t_gains=T_FAULT, new_gains=new)
    assert np.all(np.abs(bumpless.gain_step) < 1e-12), bumpless.gain_step
    assert np.any(np.abs(plain.gain_step) > 1e-3), plain.gain_step


def test_the_safety_figures_fly_the_scenarios_law():
    """The same study on the super-twisting law: its bumpless reset and gain change move no servo either."""
    from heli_offline.scenario import load_scenario
    st = load_scenario('paper', {'control_rate': 250.0, 'controller.law': 'super_twisting',
                                 'reference': {'shape': 'constant'}, 'disturbance': {'enabled': False}})
    _, step, _ = study.recovery_excursion(st, True, t_loss=T_FAULT, loss=0.0, window=0.5)
    assert np.all(step == 0.0), step
    new = st.gains.replace(k1=st.gains.k1 * 1.5)
    flight = study.fly(st, T_FAULT + 0.1, bumpless=True, t_gains=T_FAULT, new_gains=new)
    assert flight.crash_time is None and np.all(np.abs(flight.gain_step) < 1e-12), flight.gain_step
    plain = study.fly(st, T_FAULT + 0.1, bumpless=False, t_gains=T_FAULT, new_gains=new)
    assert np.any(np.abs(plain.gain_step) > 1e-4), plain.gain_step
