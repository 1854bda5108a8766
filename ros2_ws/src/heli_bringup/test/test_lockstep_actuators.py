"""Servo dynamics through the ROS 2 stack in lockstep: the plant node flies the scenario's `actuators:`
section (its `actuator_*` parameters, heli_bringup.stack_parameters), so a lockstep run equals the offline
loop of the same scenario to 1e-9, as without servos (test_stack_lockstep.py), for both laws; in real time
the plant node's servos make a slow-servo loop diverge where the scenario's servos track."""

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


# In real time the trajectory depends on the host, so the test tells a diverging loop from a tracking one.
# Offline, servos with a 0.15 s lag diverge (the plant declares its crash at 2.42 s, |e1| past 46 deg in
# pitch), while the scenario's 0.025 s servos keep |e1| under 0.21 deg per axis over the second half of
# 4 s. In real time (2026-12-24, one flight each): the slow servos reached |e1| 13.8 / 29.4 / 58.2 deg in
# 4 s (crash or not, depending on where the oscillation stands when the flight ends); the ideal plant
# at most 0.10 / 0.37 / 5.8 deg over the whole flight, the start transient included.
SLOW_SERVO_TIME_CONSTANT = [0.15, 0.15, 0.15]
TRACKING_MAX_E1_DEG = 5.0       # the second half of a tracking flight stays under this, every axis
DIVERGED_E1_DEG = 10.0          # a diverging flight passes this on some axis (or crashes)


@pytest.mark.wallclock
def test_the_realtime_plant_node_flies_the_servos(ros_domain_id):
    """The plant node's servo model acts in real time too: with slow servos the real-time loop diverges as
    the offline one does; with the scenario's servos it tracks."""
    slow = load_scenario('realistic_servos', {'duration': 4.0, 'actuators.time_constant': SLOW_SERVO_TIME_CONSTANT})
    assert run_offline(slow).divergence_time is not None
    diverged = run_stack(slow, timing='realtime', domain_id=ros_domain_id)
    peak = np.degrees(np.max(np.abs(diverged.e1), axis=0))
    assert diverged.divergence_time is not None or np.any(peak > DIVERGED_E1_DEG), \
        f'the real-time loop with 0.15 s servos tracked: peak |e1| {peak} deg'
    tracked = run_stack(load_scenario('realistic_servos', {'duration': 3.0}), timing='realtime',
                        domain_id=ros_domain_id)
    assert tracked.divergence_time is None
    second_half = tracked.t >= 1.5
    worst = np.degrees(np.max(np.abs(tracked.e1[second_half]), axis=0))
    assert np.all(worst < TRACKING_MAX_E1_DEG), worst
