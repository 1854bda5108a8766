"""The plant simulator's loop (heli_sim.plant_loop.PlantLoop), without ROS: the lockstep handshake (stale
answers, one tick per answer, retransmits, /clock decimation, the end), the realtime start gate, catch-up
and crash, the refused commands and the command authentication, and what /diagnostics gets."""

import math
import subprocess
import sys

import pytest

from heli_runtime.param_schema import declared_defaults
from heli_runtime.signing import CommandSigner, create_key_file
from heli_runtime.wire import CommandSample

from heli_sim.disturbance import Disturbance
from heli_sim.models.registry import load_model
from heli_sim.plant import Plant
from heli_sim.plant_loop import ERROR, OK, WARN, PlantLoop, Publication

PERIOD = 2_000_000          # ns: the default state rate, 500 Hz
X0 = (0.0,) * 6
DELTA = (0.1, -0.2, 0.3)
T0 = 1_700_000_000_000_000_000   # a realtime clock reading, ns


class Recorder:
    """The loop's warn, log and monitor callbacks, recorded."""

    def __init__(self):
        self.warnings, self.logs, self.cycles = [], [], 0

    def warn(self, kind, text):
        self.warnings.append((kind, text))

    def log(self, level, text):
        self.logs.append((level, text))

    def begin(self):
        return 0.0

    def end(self, started):
        self.cycles += 1


AUTH_OFF = '; command authentication off (command_auth off)'   # the status suffix without authentication


def never():
    raise AssertionError('time_until_next_call read again: the grid is on the timer phase already')


def make_loop(lockstep=True, **changes):
    # Poses off unless a test sets pose_rate: the tests of the poses below take them on their own. Command
    # authentication off unless a test gives a key; the warning that says so at construction is dropped
    # (test_command_auth_off_is_warned_at_start_and_in_the_status checks it).
    settings = {**declared_defaults('heli_sim', 'plant_simulator'), 'pose_rate': 0.0}
    settings['command_auth'] = 'on' if changes.get('command_key_file') else 'off'
    settings.update(changes)
    rec = Recorder()
    loop = PlantLoop(lockstep, settings, rec, rec.warn, rec.log)
    rec.logs.clear()
    return loop, rec


def command(values=DELTA, tick=0, measurement_stamp_ns=0, mode=0):
    msg = CommandSample.blank('world', mode)
    msg.delta_lon, msg.delta_lat, msg.delta_ped = values
    msg.measurement_tick = tick
    msg.measurement_stamp.sec, msg.measurement_stamp.nanosec = divmod(measurement_stamp_ns, 1_000_000_000)
    return msg


def reference_states(commands, substeps=2):
    """The state after each tick of the Python plant (bit for bit the compiled one) with `commands` held."""
    plant = Plant(load_model('default'), Disturbance.from_seed(7, 10.0), 1000.0)
    states = []
    for delta in commands:
        for _ in range(substeps):
            plant.step(delta)
        states.append(plant.x)
    return states


def crashed_reference(limit=1e-3):
    """The Python plant after the physics step (with neutral servos) that takes an angle beyond `limit`."""
    plant = Plant(load_model('default'), Disturbance.from_seed(7, 10.0), 1000.0)
    while all(abs(v) < limit for v in plant.x[:3]):
        plant.step((0.0, 0.0, 0.0))
    return plant


# ----- lockstep -----

def test_lockstep_start_publishes_tick_0_once_with_clock():
    loop, rec = make_loop()
    assert loop.start(0) == Publication(0, 0, X0, False, True, False)
    assert loop.start(0) is None
    assert rec.logs == []


def test_lockstep_tick_0_waits_for_the_subscribers_at_two_checks_in_a_row_then_the_timer_publishes_it():
    """The count met at one check only (a subscriber lost again, or its side of the match not complete)
    publishes nothing; met at two in a row, tick 0 goes out."""
    loop, rec = make_loop(lockstep_start_subscribers=2)
    assert loop.start(2) is None
    assert loop.on_retransmit_timer(1) is None
    assert rec.logs == [('info', 'lockstep: tick 0 waits for 2 subscribers of true_state (1 matched)')]
    assert loop.on_retransmit_timer(2) is None
    assert loop.on_retransmit_timer(1) is None
    assert loop.on_retransmit_timer(3) is None
    assert loop.on_retransmit_timer(2) == Publication(0, 0, X0, False, True, False)
    assert loop.driver.retransmits == 0      # the first publication of tick 0 is no retransmit
    assert len(rec.logs) == 1


def test_lockstep_an_answer_for_another_tick_is_stale_the_right_one_advances_one_tick():
    loop, rec = make_loop()
    loop.start(0)
    assert loop.on_command(command(tick=1), 10) is None
    assert loop.stale_commands == 1 and loop.control_tick == 0 and loop.plant.tick == 0
    assert loop.command == (0.0, 0.0, 0.0) and loop.command_received_ns is None
    published = loop.on_command(command(tick=0), 20)
    x1 = reference_states([DELTA])[0]
    assert published == Publication(PERIOD, 1, x1, False, True, False)
    assert loop.control_tick == 1 and loop.plant.tick == 2 and loop.stamp_ns == PERIOD
    assert loop.command == DELTA and loop.applied_command == DELTA and loop.command_received_ns == 20
    assert rec.cycles == 1
    assert loop.on_command(command(tick=0), 30) is None     # the same answer again: stale
    assert loop.stale_commands == 2 and loop.control_tick == 1
    assert loop.command_links == {0}


def test_lockstep_retransmits_only_when_no_progress_since_the_previous_check():
    loop, rec = make_loop()
    loop.start(0)
    assert loop.on_retransmit_timer(0) is None              # first check: no previous one to compare
    assert loop.on_retransmit_timer(0) == Publication(0, 0, X0, False, True, False)
    assert loop.driver.retransmits == 1
    assert rec.logs == [('debug', 'lockstep: no answer for tick 0; publishing it again')]
    loop.on_command(command(tick=0), 0)
    assert loop.on_retransmit_timer(0) is None              # progress since the previous check
    again = loop.on_retransmit_timer(0)
    assert again == Publication(PERIOD, 1, reference_states([DELTA])[0], False, True, False)
    assert loop.driver.retransmits == 2


def test_lockstep_a_tick_retransmitted_three_times_in_a_row_is_a_warning_until_it_is_answered():
    """A lockstep loop has no failsafe: a missing answer stops it for good, and /diagnostics says so."""
    loop, _ = make_loop()
    loop.start(0)
    loop.on_retransmit_timer(0)
    for n in (1, 2):
        loop.on_retransmit_timer(0)
        assert loop.diagnostic_values(0)['retransmits of the current tick (lockstep)'] == n
        assert loop.status(0) == (WARN, 'integrating' + AUTH_OFF)
    loop.on_retransmit_timer(0)
    loop.diagnostic_values(0)
    assert loop.status(0) == (WARN, 'waiting: no answer for tick 0 after 3 retransmits')
    loop.on_command(command(tick=0), 0)
    assert loop.diagnostic_values(0)['retransmits of the current tick (lockstep)'] == 0
    assert loop.status(0) == (WARN, 'integrating' + AUTH_OFF) and loop.driver.retransmits == 3


def test_lockstep_clock_every_nth_tick_at_retransmits_and_at_the_end_tick():
    loop, rec = make_loop(lockstep_clock_ticks=3, duration=7 / 500)
    assert loop.end_tick == 7
    clocks = [loop.start(0).clock]
    for k in range(7):
        if k == 1:
            loop.on_retransmit_timer(0)
            retransmitted = loop.on_retransmit_timer(0)
            assert (retransmitted.tick, retransmitted.clock) == (1, True)
        published = loop.on_command(command(tick=k), 0)
        clocks.append(published.clock)
        assert published.final is (k == 6) and published.tick == k + 1
    assert clocks == [True, False, False, True, False, False, True, True]
    assert loop.done and loop.describe_end() == 'run complete at tick 7 (t = 0.014 s)'
    assert loop.on_command(command(tick=7), 0) is None and loop.stale_commands == 1
    assert loop.on_retransmit_timer(0) is None
    loop.diagnostic_values(0, 1)
    assert loop.status(0) == (OK, 'run complete')


def test_lockstep_crash_publishes_the_crash_with_clock_and_ends_the_run():
    loop, rec = make_loop(attitude_limit=1e-3)   # neutral servos turn the model over: 13 physics steps
    loop.start(0)
    published = None
    for k in range(100):
        published = loop.on_command(command((0.0, 0.0, 0.0), tick=k), 0)
        if published.crashed:
            break
    plant = crashed_reference()
    completed = (plant.tick - 1) // 2          # ticks of 2 physics steps before the one that crashed
    assert loop.crash_time == plant.t and (plant.tick, completed) == (13, 6)
    assert published == Publication(int(round(plant.t * 1e9)), completed, plant.x, True, True, True)
    assert loop.crashed and loop.done and loop.control_tick == completed
    assert rec.logs[-1][0] == 'error' and rec.logs[-1][1].startswith(f'crash at t = {plant.t:.4f} s: state ')
    assert loop.on_command(command(tick=loop.control_tick), 0) is None
    assert loop.status(0) == (ERROR, f'crashed at t = {plant.t:.4f} s: integration stopped')


# ----- realtime -----

def test_realtime_holds_the_initial_state_until_the_start_gate_opens():
    loop, rec = make_loop(False, realtime_start_answers=2)
    assert list(loop.on_timer(T0, lambda: None)) == [Publication(T0, 0, X0, False, False, False)]
    assert loop.on_command(command(measurement_stamp_ns=T0, mode=1), T0 + 1) is None   # neutral: no answer
    assert loop.driver.start_gate.answers == 0
    loop.on_command(command(measurement_stamp_ns=T0), T0 + 2)
    assert not loop.driver.commanded and loop.command == DELTA
    assert list(loop.on_timer(T0 + PERIOD, lambda: None)) == [Publication(T0 + PERIOD, 0, X0, False, False, False)]
    values = loop.diagnostic_values(T0 + PERIOD, 1)
    assert values['start gate'] == '1 of 2 prompt answers in a row (1 answers, 0 late, 0 periods without an answer)'
    assert loop.status(T0 + PERIOD) == (WARN, 'holding the initial state until the controller answers promptly'
                                        + AUTH_OFF)
    loop.on_command(command(measurement_stamp_ns=T0 + PERIOD), T0 + PERIOD + 1)
    assert loop.driver.commanded
    assert rec.logs == [('info', 'realtime: integration starts; 2 of 2 prompt answers in a row (2 answers, 0 late, '
                                 '0 periods without an answer)')]
    assert loop.plant.tick == 0 and rec.cycles == 0       # nothing integrated while holding


def test_realtime_integrates_the_ticks_due_on_the_timer_grid_catching_up_after_a_late_call():
    loop, rec = make_loop(False, realtime_start_answers=0)
    loop.on_command(command(tick=0, measurement_stamp_ns=T0), T0)
    assert loop.driver.commanded
    until = PERIOD // 2              # the timer's next call; tick 1 is due then, the grid on its phase
    assert list(loop.on_timer(T0, lambda: until)) == []
    assert loop.driver.schedule.origin_ns == T0 + until - PERIOD and rec.cycles == 1
    x1, x2, x3, x4 = reference_states([DELTA] * 4)
    assert list(loop.on_timer(T0 + until, never)) == [Publication(T0 + until, 1, x1, False, False, False)]
    late = list(loop.on_timer(T0 + until + 3 * PERIOD + 5, never))    # three periods late
    assert late == [Publication(T0 + until + k * PERIOD, k + 1, x, False, False, False)
                    for k, x in ((1, x2), (2, x3), (3, x4))]
    assert loop.control_tick == 4 and loop.plant.tick == 8 and rec.cycles == 3
    values = loop.diagnostic_values(T0 + until + 3 * PERIOD + 5, 1)
    # The command answers tick 0: integrated from ticks 0..3 it is 0, 1, 2, 3 periods old.
    assert values['loop delay max (state periods)'] == 3
    assert values['ticks integrated with a command 2+ periods old (total)'] == 2
    assert values['overruns (backlog skipped)'] == 0 and 'start gate' not in values
    assert loop.status(T0 + 100_000_000) == (WARN, 'integrating' + AUTH_OFF)
    assert loop.status(T0 + 100_000_001) == (WARN, 'holding a stale servo command')


def test_realtime_a_backlog_beyond_the_limit_is_skipped_and_counted():
    loop, rec = make_loop(False, realtime_start_answers=0, realtime_max_backlog=0.006)   # 3 ticks
    loop.on_command(command(), T0)
    list(loop.on_timer(T0, lambda: PERIOD))
    ticks = [p.tick for p in loop.on_timer(T0 + 10 * PERIOD, lambda: None)]
    assert ticks == [1, 2, 3] and loop.driver.schedule.overruns == 1 and loop.driver.schedule.skipped == 7


def test_realtime_crash_stops_integration():
    loop, rec = make_loop(False, realtime_start_answers=0, attitude_limit=1e-3)
    loop.on_command(command((0.0, 0.0, 0.0)), T0)
    # Tick 1 is due at once (the timer's next call is now): the grid's origin is T0 - PERIOD.
    published = [p for k in range(100) for p in loop.on_timer(T0 + k * PERIOD, lambda: 0)]
    crash = published[-1]
    assert crash.crashed and crash.final and not any(p.crashed or p.final for p in published[:-1])
    assert [p.tick for p in published[:-1]] == list(range(1, len(published)))
    plant = crashed_reference()
    assert loop.crash_time == plant.t and len(published) == (plant.tick - 1) // 2 + 1
    # Stamped with the grid time of the tick it crashed in; its tick is the last one completed.
    assert crash == Publication(T0 + (len(published) - 1) * PERIOD, len(published) - 1, plant.x, True, False, True)
    x, tick = loop.plant.x, loop.plant.tick
    assert list(loop.on_timer(T0 + 200 * PERIOD, lambda: 0)) == []
    assert loop.plant.x == x and loop.plant.tick == tick
    assert [level for level, _ in rec.logs] == ['info', 'error']      # integration starts; the crash, once
    assert loop.status(T0) == (ERROR, f'crashed at t = {plant.t:.4f} s: integration stopped')


# ----- poses -----

def test_lockstep_a_pose_goes_with_the_first_publication_of_every_nth_tick():
    """pose_rate 50 Hz of 500: ticks 0, 10, 20; not with a retransmitted tick."""
    loop, _ = make_loop(pose_rate=50.0)
    publications = [loop.start(0)]
    assert loop.on_retransmit_timer(0) is None
    assert loop.on_retransmit_timer(0) == Publication(0, 0, X0, False, True, False, False)   # tick 0 again
    for k in range(25):
        publications.append(loop.on_command(command(tick=k), 0))
        if k == 9:                                  # tick 10 is out: retransmitted, it carries no pose
            loop.on_retransmit_timer(0)
            again = loop.on_retransmit_timer(0)
            assert (again.tick, again.pose) == (10, False)
    assert [p.tick for p in publications] == list(range(26))
    assert [p.tick for p in publications if p.pose] == [0, 10, 20]


def test_lockstep_the_crash_sample_carries_no_pose():
    loop, _ = make_loop(attitude_limit=1e-3, pose_rate=250.0)     # every 2nd tick; the crash in tick 6
    publications = [loop.start(0)] + [loop.on_command(command((0.0, 0.0, 0.0), tick=k), 0) for k in range(7)]
    crash = publications[-1]
    assert crash.crashed and crash.tick == 6 and not crash.pose
    assert [p.tick for p in publications if p.pose] == [0, 2, 4, 6]


def test_realtime_one_pose_of_the_held_state_then_every_nth_tick():
    loop, _ = make_loop(False, realtime_start_answers=1, pose_rate=250.0)
    held = [p for k in range(3) for p in loop.on_timer(T0 + k * PERIOD, lambda: None)]
    assert [(p.tick, p.pose) for p in held] == [(0, True), (0, False), (0, False)]
    loop.on_command(command(measurement_stamp_ns=T0 + 2 * PERIOD), T0 + 2 * PERIOD + 1)
    assert loop.driver.commanded
    published = [p for k in range(3, 12) for p in loop.on_timer(T0 + k * PERIOD, lambda: 0)]
    assert [p.tick for p in published] == list(range(1, 10))
    assert [p.tick for p in published if p.pose] == [2, 4, 6, 8]


def test_pose_rate_rounds_to_an_integer_decimation_and_0_is_off():
    assert make_loop(pose_rate=40.0)[0].pose_ticks.factor == 13       # 12.5 rounded up: 38.5 Hz
    assert make_loop(pose_rate=5000.0)[0].pose_ticks.factor == 1      # at most the state rate
    loop, _ = make_loop()
    publications = [loop.start(0)] + [loop.on_command(command(tick=k), 0) for k in range(20)]
    assert not any(p.pose for p in publications)


# ----- refused commands -----

@pytest.mark.parametrize('lockstep', [True, False], ids=['lockstep', 'realtime'])
def test_a_non_finite_command_is_refused_and_counted(lockstep):
    loop, rec = make_loop(lockstep, realtime_start_answers=0)
    loop.start(0)
    assert loop.on_command(command((math.nan, 0.0, 0.0)), 5) is None
    assert loop.on_command(command((0.0, math.inf, 0.0)), 6) is None
    assert loop.refused_commands == 2 and loop.command == (0.0, 0.0, 0.0) and loop.command_received_ns is None
    assert loop.control_tick == 0 and loop.stale_commands == 0 and loop.command_links == set()
    assert rec.warnings == [('non_finite', 'refused a non-finite servo command (nan, 0.0, 0.0) (1 so far)'),
                            ('non_finite', 'refused a non-finite servo command (0.0, inf, 0.0) (2 so far)')]
    if not lockstep:
        assert not loop.driver.commanded
    loop.malformed('too short')
    assert loop.malformed_commands == 1
    assert rec.warnings[-1] == ('malformed', 'refused a servo command that is not a message of its type: '
                                             'too short (1 so far)')
    values = loop.diagnostic_values(0, 1)
    assert (values['refused commands (non-finite)'], values['refused commands (malformed)']) == (2, 1)


def test_with_a_verifier_an_unsigned_command_is_refused_with_its_reason_and_a_signed_one_applied(tmp_path):
    key_file = tmp_path / 'command.key'
    key = create_key_file(key_file)
    loop, rec = make_loop(command_key_file=str(key_file))
    loop.start(0)
    assert loop.on_command(command(tick=0), 0) is None
    assert loop.verifier.refused == {'unsigned': 1, 'forged': 0, 'replayed': 0, 'clock_skew': 0}
    assert loop.control_tick == 0 and loop.command_links == set()
    assert rec.warnings == [('unsigned', 'refused a servo command: unsigned command (link 0) (1 unsigned so far)')]
    signed = CommandSigner(key, link_id=3).sign(command(tick=0))
    assert loop.on_command(signed, 0).tick == 1
    assert loop.verifier.accepted == 1 and loop.command_links == {3} and loop.verifying_ns > 0
    values = loop.diagnostic_values(0, 1)
    assert {k: values[k] for k in ('command authentication', 'accepted signed commands', 'command links seen',
                                   'refused commands: unsigned', 'servo_command writers')} == {
        'command authentication': 'on (BLAKE2s-64)', 'accepted signed commands': 1, 'command links seen': '3',
        'refused commands: unsigned': 1, 'servo_command writers': 1}
    assert loop.status(0) == (ERROR, '1 servo commands refused since the last report (last: unsigned command '
                                     '(link 0))')
    loop.diagnostic_values(0, 1)
    assert loop.status(0) == (OK, 'integrating')          # no refusal since the previous report


def test_without_a_key_every_writer_is_obeyed_and_a_second_writer_or_link_is_an_error():
    loop, rec = make_loop()
    loop.start(0)
    loop.on_command(command(tick=0), 0)
    other = command(tick=1)
    other.link_id = 9
    loop.on_command(other, 0)
    values = loop.diagnostic_values(0, 2)
    assert values['command authentication'] == 'off (command_auth off): any writer is obeyed'
    assert values['command links seen'] == '0, 9' and 'accepted signed commands' not in values
    assert loop.status(0) == (ERROR, '2 writers on servo_command (expected one controller); commands from 2 links '
                                     '(0, 9)')


def test_command_auth_on_without_a_key_refuses_to_start_and_off_is_warned_at_start_and_in_the_status():
    settings = {**declared_defaults('heli_sim', 'plant_simulator'), 'pose_rate': 0.0}
    assert settings['command_auth'] == 'on' and settings['command_key_file'] == ''
    with pytest.raises(ValueError) as info:
        PlantLoop(True, settings)
    assert str(info.value) == (
        'parameter command_key_file: empty while command_auth is on (servo commands must be authenticated): give '
        'the key the controller signs with (-p command_key_file:=PATH; ./heli keygen PATH makes one), or opt out '
        'with -p command_auth:=off')
    rec = Recorder()
    loop = PlantLoop(True, {**settings, 'command_auth': 'off'}, rec, rec.warn, rec.log)
    assert rec.logs == [('warn', 'command_auth off: servo commands are not authenticated, any writer on '
                                 'servo_command is obeyed')]
    loop.start(0)
    loop.on_command(command(tick=0), 0)
    loop.diagnostic_values(0, 1)
    assert loop.status(0) == (WARN, 'integrating; command authentication off (command_auth off)')


# ----- diagnostics and construction -----

def test_diagnostic_values_keys_in_order():
    loop, rec = make_loop(command_delay_ticks=2)
    assert list(loop.diagnostic_values(0, 1)) == [
        'simulated time (s)', 'command (delta_lon, delta_lat, delta_ped)', 'transport delay (ticks)',
        'applied command (delayed)', 'age of held command (s)', 'refused commands (non-finite)',
        'refused commands (malformed)', 'stale commands (lockstep)', 'retransmitted ticks (lockstep)',
        'retransmits of the current tick (lockstep)',
        'servo_command writers', 'command links seen', 'command authentication']
    loop.start(0)
    loop.on_command(command(tick=0), 1_000)
    values = loop.diagnostic_values(501_000, 1)
    assert values['age of held command (s)'] == 500_000 * 1e-9 and values['simulated time (s)'] == 0.002
    assert values['command (delta_lon, delta_lat, delta_ped)'] == '0.1, -0.2, 0.3'
    assert values['applied command (delayed)'] == '0, 0, 0'     # the delay line still holds it
    realtime, _ = make_loop(False)
    assert list(realtime.diagnostic_values(0))[6:11] == [
        'overruns (backlog skipped)', 'loop delay max (state periods)',
        'ticks integrated with a command 2+ periods old (total)', 'start gate', 'servo_command writers']
    assert realtime.diagnostic_values(0)['loop delay max (state periods)'] == 'none integrated'


def test_the_rates_must_be_an_integer_multiple():
    with pytest.raises(ValueError, match=r'^parameter physics_rate \(1000\) must be an integer multiple of '
                                         r'state_rate \(300\)$'):
        make_loop(state_rate=300.0)


def test_the_loop_imports_nothing_of_ros():
    code = ('import sys, heli_sim.plant_loop; '
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosgraph_msgs', 'heli_msgs', "
            "'builtin_interfaces', 'diagnostic_msgs', 'rcl_interfaces', 'std_msgs')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == '[]'
