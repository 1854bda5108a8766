"""Authenticated servo commands through the ROS stack (lockstep, one process): a rogue writer on
`servo_command` cannot change the plant's input, whether its commands are unsigned, signed with a wrong
key, or signed commands recorded earlier and replayed; the plant counts each refusal and reports ERROR
on /diagnostics, and names the second writer.

The rogue answers every published true state at once with its own command for that tick (delta_ped 49,
as the issue's attack), so in lockstep it is always ahead of the controller's answer (two hops later):
without authentication the plant applies the rogue's command and crashes; with it, the run equals the
run without a rogue exactly (lockstep is deterministic).
"""

import os
import re

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node

from heli_msgs.msg import AttitudeState, ServoCommand
from heli_offline.scenario import load_scenario
from heli_runtime.signing import CommandSigner, create_key_file
from heli_runtime.topics import PUBLISH_QOS, SERVO_COMMAND, STREAM_QOS, TRUE_STATE

from heli_bringup.harness import Stack, TrajectoryCollector

DURATION = 0.6     # simulated s: the unauthenticated rogue crashes the plant well within it


class Rogue(Node):
    """Answers each true state of tick >= `start_tick` with a command: its own (`signer`: None for
    unsigned), or the recorded signed command of that tick (`replay`: {tick: ServoCommand})."""

    def __init__(self, context, signer=None, replay=None, start_tick=0):
        super().__init__('rogue', context=context)
        self.signer, self.replay, self.start_tick = signer, replay, start_tick
        self.sent = 0
        self.ticks = []      # the tick of each command sent
        self.pub = self.create_publisher(ServoCommand, SERVO_COMMAND, PUBLISH_QOS)
        self.create_subscription(AttitudeState, TRUE_STATE, self._on_state, STREAM_QOS)

    def _on_state(self, state):
        if state.tick < self.start_tick or state.status != AttitudeState.STATUS_OK:
            return
        if self.replay is not None:
            msg = self.replay.get(state.tick)
            if msg is None:
                return
        else:
            msg = ServoCommand(delta_lon=0.0, delta_lat=0.0, delta_ped=49.0, measurement_tick=state.tick,
                               mode=ServoCommand.MODE_ACTIVE)
            msg.header.stamp = state.header.stamp
            msg.measurement_stamp = state.header.stamp
            if self.signer is not None:
                self.signer.sign(msg)
        self.pub.publish(msg)
        self.sent += 1
        self.ticks.append(state.tick)


class CommandTap(Node):
    """Keeps every servo command seen, by measurement tick (a recording)."""

    def __init__(self, context):
        super().__init__('tap', context=context)
        self.commands = {}
        self.create_subscription(ServoCommand, SERVO_COMMAND, self._on, STREAM_QOS)

    def _on(self, msg):
        self.commands.setdefault(msg.measurement_tick, msg)


def fly(domain_id, key_file=None, extra=None, scenario=None):
    """(trajectory, plant node's final diagnostics status, plant verifier, extra node) of a lockstep run."""
    made = {}

    def factory(context):
        made['node'] = extra(context)
        return made['node']

    scenario = scenario or load_scenario('paper')
    with Stack(scenario, domain_id=domain_id, duration=DURATION, extra_nodes=[factory] if extra else (),
               command_key_file=key_file) as stack:
        collector = TrajectoryCollector(stack, 0)
        assert stack.spin_until_done(60.0)
        status = stack.plant.diagnostics.publish()
        verifier = stack.plant.loop.verifier
        crashed = stack.plant.loop.crashed
        traj = collector.trajectory({})
        plant_true = np.array(stack.plant.loop.plant.x)
    return traj, status, verifier, made.get('node'), crashed, plant_true


def test_unauthenticated_plant_obeys_the_rogue(ros_domain_id):
    """The attack works without a key (this is what signing stops): the plant crashes."""
    _, status, verifier, rogue, crashed, _ = fly(ros_domain_id, key_file='', extra=Rogue)
    assert verifier is None and rogue.sent > 0
    assert crashed, 'the rogue did not crash an unauthenticated plant: the test would prove nothing'
    assert status.level == DiagnosticStatus.ERROR


def test_rogue_unsigned_and_wrong_key_cannot_change_the_input(ros_domain_id, tmp_path):
    baseline, status0, _, _, crashed0, x0 = fly(ros_domain_id)
    assert not crashed0 and status0.level != DiagnosticStatus.ERROR, status0.message
    wrong = CommandSigner(os.urandom(32), link_id=1)
    for signer, reason in ((None, 'unsigned'), (wrong, 'forged')):
        traj, status, verifier, rogue, crashed, x = fly(ros_domain_id, extra=lambda c, s=signer: Rogue(c, s))
        assert not crashed
        # Tracking unchanged: the very same run as without the rogue.
        np.testing.assert_array_equal(traj.eta, baseline.eta)
        np.testing.assert_array_equal(traj.delta, baseline.delta)
        np.testing.assert_array_equal(x, x0)
        # Every rogue command is refused, but its answer to the final state (published as the run
        # completes: the plant no longer integrates) is ignored as stale before any check.
        assert rogue.sent >= DURATION * 500
        assert verifier.refused[reason] == sum(1 for t in rogue.ticks if t < DURATION * 500), verifier.refused
        assert status.level == DiagnosticStatus.ERROR
        assert re.match(r'\d+ servo commands refused since the last report \(last: ', status.message), status.message
        assert '2 writers on servo_command' in status.message
        values = {kv.key: kv.value for kv in status.values}
        assert values[f'refused commands: {reason}'] == str(verifier.refused[reason])
        assert values['servo_command writers'] == '2'


def test_recorded_signed_commands_replayed_later_are_refused(ros_domain_id, tmp_path):
    key_file = tmp_path / 'command.key'
    create_key_file(key_file)
    # A recording of signed commands from a flight with other noise (so its commands differ).
    _, _, _, tap, _, _ = fly(ros_domain_id, key_file=str(key_file), extra=CommandTap,
                             scenario=_other_noise_scenario())
    assert len(tap.commands) >= DURATION * 500 - 1
    baseline, _, _, _, _, x0 = fly(ros_domain_id, key_file=str(key_file))
    # The replay starts once the genuine controller's link is established (tick 20).
    traj, status, verifier, rogue, crashed, x = fly(
        ros_domain_id, key_file=str(key_file), extra=lambda c: Rogue(c, replay=tap.commands, start_tick=20))
    assert not crashed and rogue.sent > 0
    np.testing.assert_array_equal(traj.eta, baseline.eta)
    np.testing.assert_array_equal(x, x0)
    assert verifier.refused['replayed'] == sum(1 for t in rogue.ticks if t < DURATION * 500), verifier.refused
    assert verifier.refused['forged'] == 0
    assert status.level == DiagnosticStatus.ERROR and 'replayed or reordered' in status.message


def _other_noise_scenario():
    scenario = load_scenario('paper')
    scenario.noise.seed = scenario.noise.seed + 1
    return scenario
