"""The live server's mapping from stack messages to Foxglove channel payloads, without ROS or a server:
heli_viz.channels (channels, the e1 payload, decimation) and heli_viz.streams (what is sent, when, at which
log time): the stack's streams go out as the bytes they came in, e1 as JSON."""

import json

from heli_runtime import wire
from heli_runtime.attitude_pose import PoseEncoder

from heli_viz import channels as ch
from heli_viz.streams import LiveStreams

MS = 1_000_000
LAW_STATES = {'rise_state': 'heli_msgs/msg/RiseControllerState',
              'super_twisting_state': 'heli_msgs/msg/SuperTwistingState'}


def _state(stamp_ns, eta, eta_dot=(0.1, 0.2, 0.3), tick=0):
    sample = wire.StateSample.blank('world')
    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    sample.eta, sample.eta_dot, sample.tick, sample.status = tuple(eta), tuple(eta_dot), tick, 0
    return wire.encode_state(sample)


def _reference(stamp_ns, eta_r):
    return wire.reference_bytes('world', stamp_ns, [*eta_r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def _command(stamp_ns, delta):
    sample = wire.CommandSample.blank('base_link')
    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    sample.delta_lon, sample.delta_lat, sample.delta_ped = delta
    sample.measurement_stamp = wire.Stamp(1, 2)
    sample.measurement_tick, sample.signature, sample.signature_timestamp = 7, 2**64 - 1, 2**63
    return wire.encode_command(sample)


def test_channel_names_are_the_stack_topic_names_and_carry_the_bag_s_messages():
    from heli_bags.msgtypes import DIAGNOSTICS, LAW_STATE_TOPIC_TYPES, PARAMETER_EVENTS
    from heli_runtime.pose_publisher import POSE, REFERENCE_POSE
    from heli_runtime.topics import REFERENCE, SERVO_COMMAND, TRUE_STATE
    assert (ch.TRUE_STATE, ch.REFERENCE, ch.SERVO_COMMAND) == (TRUE_STATE, REFERENCE, SERVO_COMMAND)
    assert (ch.POSE, ch.REFERENCE_POSE) == (POSE, REFERENCE_POSE)
    assert (ch.DIAGNOSTICS, ch.PARAMETER_EVENTS) == (DIAGNOSTICS, PARAMETER_EVENTS)
    specs = ch.channel_specs(LAW_STATE_TOPIC_TYPES)
    assert len({s.topic for s in specs}) == len(specs) == 8 + len(LAW_STATE_TOPIC_TYPES)
    for spec in specs:
        assert spec.encoding in ('json', 'cdr')
        assert (spec.schema_encoding == 'jsonschema') == (spec.encoding == 'json') == (spec.schema is not None)
    # As a bag holds them: every stack stream and pose as CDR under its ROS type; e1 alone is JSON.
    cdr = {s.topic: s.schema_name for s in specs if s.encoding == 'cdr'}
    assert cdr == {TRUE_STATE: ch.STATE_TYPE, REFERENCE: ch.REFERENCE_TYPE, SERVO_COMMAND: ch.COMMAND_TYPE,
                   **LAW_STATE_TOPIC_TYPES, POSE: 'geometry_msgs/msg/PoseStamped',
                   REFERENCE_POSE: 'geometry_msgs/msg/PoseStamped', DIAGNOSTICS: ch.DIAGNOSTICS_TYPE,
                   PARAMETER_EVENTS: ch.PARAMETER_EVENT_TYPE}
    assert [s.topic for s in specs if s.encoding == 'json'] == [ch.TRACKING_ERROR]


def test_the_decimator_keeps_the_first_sample_of_each_period():
    due = ch.Decimator(ch.period_ns(50.0)).due
    kept = [t for t in range(0, 100 * MS, 2 * MS) if due(t)]
    assert kept == [0, 20 * MS, 40 * MS, 60 * MS, 80 * MS]
    assert not due(80 * MS) and not due(10 * MS)                      # again, or earlier: not due
    assert due(131 * MS) and not due(139 * MS) and due(140 * MS)       # after a gap: the first of the next
    every = ch.Decimator(ch.period_ns(0.0)).due
    assert all(every(t) for t in (5, 5, 1))


class Sink:
    def __init__(self, wanted=None):
        self.wanted = wanted
        self.logged = []

    def wants(self, topic):
        return self.wanted is None or topic in self.wanted

    def log(self, topic, payload, log_time):
        self.logged.append((topic, payload, log_time))

    def topic(self, name):
        return [(json.loads(p) if p[:1] == b'{' else p, t) for topic, p, t in self.logged if topic == name]

    def states(self):
        return [(wire.decode_state(p), t) for p, t in self.topic('true_state')]


def _eta(k):
    return (0.001 * k, -0.002 * k, 0.5 + 0.003 * k)


def _eta_r(k):
    return (0.0015 * k, -0.001 * k, 0.25)


def test_streams_are_thinned_to_the_rate_and_e1_pairs_by_stamp():
    sink = Sink()
    streams = LiveStreams(sink, 50.0, LAW_STATES)
    for k in range(50):                                  # 0.1 s at 500 Hz; the reference after the state on odd ticks
        state, reference = _state(2 * MS * k, _eta(k), tick=k), _reference(2 * MS * k, _eta_r(k))
        for data, handler in ((state, streams.on_state), (reference, streams.on_reference))[::1 - 2 * (k % 2 == 0)]:
            handler(data)
        streams.on_command(_command(2 * MS * k, (k, 0.0, 0.0)))
    states = sink.topic('true_state')
    assert [t for _, t in states] == [0, 20 * MS, 40 * MS, 60 * MS, 80 * MS]
    # The bytes as they came: those of ticks 0, 10, 20, ...
    assert [p for p, _ in states] == [_state(2 * MS * k, _eta(k), tick=k) for k in (0, 10, 20, 30, 40)]
    assert [m.tick for m, _ in sink.states()] == [0, 10, 20, 30, 40]
    commands = [_command(2 * MS * k, (k, 0.0, 0.0)) for k in range(0, 50, 10)]
    assert [p for p, _ in sink.topic('servo_command')] == commands
    assert [p for p, _ in sink.topic('reference')] == [_reference(2 * MS * k, _eta_r(k)) for k in range(0, 50, 10)]
    errors = sink.topic('tracking_error')
    assert [t for _, t in errors] == [t for _, t in states]
    for (payload, t), k in zip(errors, (0, 10, 20, 30, 40)):
        assert payload['e1'] == [r - a for r, a in zip(_eta_r(k), _eta(k))]
        assert payload['header']['stamp'] == {'sec': 0, 'nanosec': t}
    assert streams.clock_ns == 98 * MS and not streams.refused


def test_nothing_is_decoded_for_a_channel_nobody_wants_and_bad_bytes_are_dropped():
    sink = Sink(wanted={'true_state', '/diagnostics'})
    streams = LiveStreams(sink, 50.0, LAW_STATES)
    streams.on_command(b'\x00\x01\x00\x00' + bytes(8) + b'junk')  # not wanted: only its stamp read
    streams.on_state(b'\x00\x01')                            # too short for a stamp: refused, not raised
    streams.on_state(_state(0, _eta(0)))
    streams.on_passthrough('/diagnostics', b'\x00\x01\x00\x00' + bytes(12))
    assert [(t, time) for t, _, time in sink.logged] == [('true_state', 0), ('/diagnostics', 0)]
    assert streams.refused == {'true_state': 1}
    streams.on_state(_state(4_000 * MS, _eta(1)))
    streams.on_passthrough('/diagnostics', b'\x00\x01\x00\x00' + (99).to_bytes(4, 'little') + bytes(8))
    assert sink.logged[-1][2] == 4_000 * MS                  # the newest stream stamp, not the message's own


def test_poses_go_out_as_they_come():
    sink = Sink()
    streams = LiveStreams(sink, 50.0, LAW_STATES)
    for k in range(3):
        streams.on_pose('pose', PoseEncoder('world').encode(20 * MS * k, _eta(k)))
    poses = sink.topic('pose')
    assert [t for _, t in poses] == [0, 20 * MS, 40 * MS]
    assert poses[2][0] == PoseEncoder('world').encode(40 * MS, _eta(2))


def test_e1_without_a_reference_of_the_same_stamp_takes_the_newest_before_it():
    sink = Sink()
    streams = LiveStreams(sink, 50.0, LAW_STATES)
    streams.on_reference(_reference(1 * MS, _eta_r(1)))          # on a timer of its own: 1 ms off the state's
    streams.on_state(_state(2 * MS, _eta(2)))                    # waits for a reference of its stamp
    assert not sink.topic('tracking_error')
    streams.on_reference(_reference(3 * MS, _eta_r(3)))          # later: none of stamp 2 ms will come
    (payload, t), = sink.topic('tracking_error')
    assert t == 2 * MS and payload['e1'] == [r - a for r, a in zip(_eta_r(1), _eta(2))]


def test_a_rate_below_the_pose_rate_thins_the_poses_too():
    sink = Sink()
    streams = LiveStreams(sink, 20.0, LAW_STATES)
    for k in range(6):                                            # 50 Hz poses, rate 20 Hz: every 50 ms
        streams.on_pose('reference_pose', PoseEncoder('world').encode(20 * MS * k, _eta_r(k)))
    assert [t for _, t in sink.topic('reference_pose')] == [0, 60 * MS, 100 * MS]


def test_each_law_state_goes_out_as_it_came():
    sink = Sink()
    streams = LiveStreams(sink, 50.0, LAW_STATES)
    for topic, type_name in LAW_STATES.items():
        values = [float(i) for i in range(3 * len(wire.state_field_names(type_name)))]
        sent = [wire.controller_state_bytes('', 2 * MS * k, k, 0, values, type_name) for k in range(11)]
        for data in sent:
            streams.on_law_state(topic, data)
        assert [p for p, _ in sink.topic(topic)] == [sent[0], sent[10]], topic


class Clock:
    """A wall clock the test moves."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _fly(streams, clock, ticks, wall_per_tick, jitter=()):
    """`ticks` 500 Hz ticks of state, reference, pose (every 10th tick) and command, the wall clock moved by
    `wall_per_tick` s a tick (plus jitter[k] at tick k, when given)."""
    for k in range(ticks):
        clock.now += wall_per_tick + (jitter[k] if k < len(jitter) else 0.0)
        stamp = 2 * MS * k
        streams.on_state(_state(stamp, _eta(k), tick=k))
        streams.on_reference(_reference(stamp, _eta_r(k)))
        if k % 10 == 0:
            streams.on_pose('pose', PoseEncoder('world').encode(stamp, _eta(k)))
        streams.on_command(_command(stamp, (k, 0.0, 0.0)))


def test_the_wall_gate_limits_periods_per_wall_second_on_every_stream_alike():
    # A lockstep run at 10x real time: 25 Hz of simulated time is 250 periods a wall second; the gate lets
    # 30 through (and its first burst of 3).
    clock, sink = Clock(), Sink()
    streams = LiveStreams(sink, 25.0, LAW_STATES, max_wall_rate=30.0, clock=clock)
    _fly(streams, clock, 5000, 0.0002)                  # 10 simulated s in 1 wall s
    stamps = [t for _, t in sink.topic('true_state')]
    assert 30 <= len(stamps) <= 30 + ch.WALL_BURST, len(stamps)
    assert all(t % (40 * MS) == 0 for t in stamps)      # the grid's first samples, no others
    # The same periods on every stream, e1 with its state.
    for topic in ('reference', 'servo_command', 'pose', 'tracking_error'):
        assert [t for _, t in sink.topic(topic)] == stamps, topic
    # Evenly spread, not bunched: between two sent periods 1/30 s of wall time, i.e. 8 or 9 periods of the
    # 10x run (but for the first burst).
    gaps = {(b - a) // (40 * MS) for a, b in zip(stamps[ch.WALL_BURST:], stamps[ch.WALL_BURST + 1:])}
    assert gaps <= {8, 9}, gaps


def test_the_wall_gate_refuses_no_period_of_a_real_time_run():
    # Real time, 25 Hz under a 30 Hz limit: every period goes out, with the host's jitter too (a tick 30 ms
    # late, then the next ones on time).
    clock, sink = Clock(), Sink()
    streams = LiveStreams(sink, 25.0, LAW_STATES, max_wall_rate=30.0, clock=clock)
    jitter = [0.0] * 500
    for k in range(19, 500, 60):
        jitter[k] = 0.030
    _fly(streams, clock, 500, 0.002, jitter)
    assert [t for _, t in sink.topic('true_state')] == [40 * MS * i for i in range(25)]
    # No limit (0): every period of the 10x run.
    clock, sink = Clock(), Sink()
    streams = LiveStreams(sink, 25.0, LAW_STATES, max_wall_rate=0.0, clock=clock)
    _fly(streams, clock, 5000, 0.0002)
    assert len(sink.topic('true_state')) == 250


def test_a_period_the_gate_refused_keeps_no_reference_for_e1():
    gate = ch.WallGate(1.0, Clock())
    for index in range(ch.WALL_BURST):
        assert gate.passes(index)
    assert not gate.passes(ch.WALL_BURST) and gate.refused(ch.WALL_BURST)
    assert not gate.refused(ch.WALL_BURST + 1)           # not decided yet: not refused
    decimator = ch.Decimator(ch.period_ns(25.0), gate)
    assert not decimator.would_take(ch.WALL_BURST * 40 * MS) and decimator.would_take((ch.WALL_BURST + 1) * 40 * MS)
    assert gate.passes(0)                                # decided once, for every stream
