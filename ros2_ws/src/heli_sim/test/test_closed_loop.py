"""The realtime plant's start gate and loop-delay count (heli_sim.closed_loop), without ROS."""

import pytest

from heli_sim.closed_loop import LoopDelay, StartGate

PERIOD = 2_000_000      # ns, 500 Hz


def _publish(gate, k):
    stamp = 10_000_000_000 + k * PERIOD
    gate.published(stamp)
    return stamp


def test_opens_at_exactly_the_required_prompt_answer():
    gate = StartGate(5)
    for k in range(5):
        stamp = _publish(gate, k)
        assert gate.answered(stamp) is (k == 4), k
    assert gate.open and gate.streak == 5 and gate.late_answers == 0 and gate.silent_calls == 0


def test_an_answer_one_period_late_still_counts():
    """Each answer arrives after the next state was published: one of the two newest, prompt enough."""
    gate = StartGate(3)
    previous = _publish(gate, 0)
    for k in range(1, 4):
        stamp = _publish(gate, k)
        gate.answered(previous)
        previous = stamp
    assert gate.open and gate.late_answers == 0


def test_a_controller_working_through_a_queue_of_old_states_does_not_open_it():
    """The start-up defect: the plant started at the first active command although it answered a state
    published long before, and flew open-loop while the controller caught up. A burst of answers to old
    held states counts as late; only the two newest can count."""
    gate = StartGate(5)
    stamps = [_publish(gate, k) for k in range(100)]
    for stamp in stamps:
        assert not gate.answered(stamp)
    assert gate.late_answers == 98 and gate.streak == 2 and not gate.open


def test_a_late_answer_restarts_the_streak():
    gate = StartGate(4)
    stamps = []
    for k in range(3):
        stamps.append(_publish(gate, k))
        gate.answered(stamps[-1])
    assert gate.streak == 3
    stamps.append(_publish(gate, 3))
    stamps.append(_publish(gate, 4))
    assert not gate.answered(stamps[2])       # state 2, now the third newest: late
    assert gate.streak == 0 and gate.late_answers == 1
    for k in range(5, 9):
        gate.answered(_publish(gate, k))
    assert gate.open


def test_a_period_without_an_answer_restarts_the_streak():
    gate = StartGate(4)
    for k in range(3):
        gate.answered(_publish(gate, k))
    _publish(gate, 3)
    _publish(gate, 4)                          # state 3 not answered: still one of the two newest
    assert gate.streak == 3
    _publish(gate, 5)                          # states 3 and 4 unanswered: a silent period
    assert gate.streak == 0 and gate.silent_calls == 1
    assert not gate.open


def test_no_silence_is_counted_before_the_first_active_command():
    gate = StartGate(2)
    for k in range(50):                        # the controller is not up yet
        _publish(gate, k)
    assert gate.silent_calls == 0
    gate.answered(_publish(gate, 50))
    assert gate.answered(_publish(gate, 51))


def test_the_same_state_answered_twice_counts_once():
    gate = StartGate(2)
    stamp = _publish(gate, 0)
    gate.answered(stamp)
    assert not gate.answered(stamp) and gate.streak == 1 and gate.answers == 2


def test_a_controller_at_half_the_state_rate_opens_it():
    gate = StartGate(5)
    for k in range(10):
        stamp = _publish(gate, k)
        if k % 2 == 0:
            gate.answered(stamp)
        assert gate.silent_calls == 0
    assert gate.open


def test_zero_opens_at_the_first_active_command_even_a_late_one():
    gate = StartGate(0)
    old = _publish(gate, 0)
    for k in range(1, 10):
        _publish(gate, k)
    assert gate.answered(old) and gate.open


def test_once_open_it_stays_open():
    gate = StartGate(1)
    gate.answered(_publish(gate, 0))
    for k in range(1, 5):
        _publish(gate, k)
    assert gate.answered(123) and gate.open


@pytest.mark.parametrize('bad', [-1, 2.5, None])
def test_bad_required_count_is_refused_naming_the_parameter(bad):
    with pytest.raises(ValueError, match=rf'realtime_start_answers: expected an integer >= 0, got {bad!r}'):
        StartGate(bad)


def test_describe_names_the_streak_and_the_counts():
    gate = StartGate(3)
    stamps = [_publish(gate, k) for k in range(4)]
    gate.answered(stamps[0])
    gate.answered(stamps[3])
    assert gate.describe() == '1 of 3 prompt answers in a row (2 answers, 1 late, 0 periods without an answer)'


def test_loop_delay_counts_late_ticks_and_reports_the_largest_since_the_last_report():
    delay = LoopDelay()
    assert delay.report() == (None, 0)
    for tick, answered in ((0, 0), (1, 0), (2, 0), (3, 3), (4, 3)):
        delay.integrated(tick, answered)
    assert delay.report() == (2, 1)
    assert delay.integrated(5, 5) == 0
    assert delay.report() == (0, 1)
    assert delay.ticks == 6
