"""A second writer or a second link id on servo_command is an ERROR on the plant's /diagnostics
(docs/security.md: "more than one of either is an ERROR too (`2 writers on servo_command`), signed or
not").

Flown in lockstep through the one-process stack (heli_testing.lockstep_faults), signed as the harness
signs by default, each with one cause only:
- a second writer: a node that publishes nothing on servo_command beside the controller; every command
  comes from the controller's link;
- a second link, one writer: at tick K the plant gets, just before the controller's command, a copy of
  it signed with the run's key as link SECOND_LINK (the same values, so the plant applies the copy and
  takes the controller's own as stale; the run is the other one's bit for bit).
The plant's report at the end of the run (its DiagnosticsPublisher, as its 1 Hz timer publishes it) is
pinned: level, message and the two values that name the writers and the links. The decision itself is
the plant loop's, without ROS (heli_sim: the security report of plant_loop / command_guard); both
causes at once are pinned there (heli_sim/test/test_plant_loop.py).
"""

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node

from heli_msgs.msg import ServoCommand
from heli_offline.scenario import load_scenario
from heli_runtime import wire
from heli_runtime.signing import DEFAULT_LINK_ID, CommandSigner, load_key
from heli_runtime.topics import PUBLISH_QOS, SERVO_COMMAND
from heli_testing import lockstep_faults as lf

DURATION_S = 0.2
TICKS = 100                      # DURATION_S at 500 Hz
K = 50                           # the tick whose command arrives from a second link too
SECOND_LINK = 7
_cache = {}


def scenario():
    return load_scenario('paper', {'duration': DURATION_S})


def final_report(rig, into):
    """Keeps the plant's /diagnostics status published right after its final tick went out."""
    def on_publication(tick):
        if tick == TICKS and 'status' not in into:
            into['status'] = rig.stack.plant.diagnostics.publish()
    rig.publication_listeners.append(on_publication)


def values_of(status):
    return {kv.key: kv.value for kv in status.values}


class IdleWriter(Node):
    """A second writer on servo_command that publishes nothing."""

    def __init__(self, context):
        super().__init__('idle_writer', context=context)
        self.pub = self.create_publisher(ServoCommand, SERVO_COMMAND, PUBLISH_QOS)


def second_writer_flight(domain_id):
    if 'writer' not in _cache:
        report = {}
        flight = lf.fly(scenario(), domain_id, lambda rig: final_report(rig, report), extra_nodes=[IdleWriter])
        _cache['writer'] = flight, report['status']
    return _cache['writer']


def test_a_second_writer_is_an_error_on_diagnostics(ros_domain_id):
    flight, status = second_writer_flight(ros_domain_id)
    assert flight.counts['done'] and flight.counts['plant_ticks'] == TICKS and not flight.counts['crashed']
    assert status.level == DiagnosticStatus.ERROR
    assert status.message == '2 writers on servo_command (expected one controller)'
    values = values_of(status)
    assert (values['servo_command writers'], values['command links seen']) == ('2', str(DEFAULT_LINK_ID))


def test_commands_from_a_second_link_with_one_writer_are_an_error_on_diagnostics(ros_domain_id):
    signed = {}

    def inject(rig):
        signer = CommandSigner(load_key(rig.stack.command_key_file), link_id=SECOND_LINK)

        def from_second_link(data):
            sample = wire.decode_command(data)
            signed['values'] = (sample.delta_lon, sample.delta_lat, sample.delta_ped)
            return [wire.encode_command(signer.sign(sample))]
        signed['rule'] = rig.add(rig.stack.plant, 'servo_command', lf.Inject({K}, from_second_link, before=True))
        final_report(rig, signed)
    flight = lf.fly(scenario(), ros_domain_id, inject)
    assert signed['rule'].sent == 1
    # The copy answered tick K and was applied; the controller's own command for K came after it: stale.
    at_k = [r for r in flight.commands if r.measurement_tick == K]
    assert [(r.applied, r.delta) for r in at_k] == [(True, signed['values']), (False, signed['values'])]
    assert flight.counts['stale_commands'] == 1
    assert not any(flight.counts['unauthenticated_commands'].values())
    status = signed['status']
    assert status.level == DiagnosticStatus.ERROR
    links = ', '.join(map(str, sorted({DEFAULT_LINK_ID, SECOND_LINK})))
    assert status.message == f'commands from 2 links ({links})'
    values = values_of(status)
    assert (values['servo_command writers'], values['command links seen']) == ('1', links)
    # The copy carried the controller's values: the run is the second-writer run's, tick for tick.
    writer_flight, _ = second_writer_flight(ros_domain_id)
    assert lf.differing_fields(flight.traj, writer_flight.traj) == []
