"""heli_bags.start_hold: the recorder's true_state waits for a publisher of every other stream it records."""

from heli_bags.start_hold import HOLD_LIMIT_S, TrueStateHold

STREAMS = {'/x/measured_state', '/x/reference', '/x/servo_command', '/x/rise_state', '/x/super_twisting_state'}
LAWS = {'/x/rise_state', '/x/super_twisting_state', '/x/other_law_state'}


def test_holds_until_every_stream_and_one_law_are_matched():
    hold = TrueStateHold(STREAMS, LAWS, since=100.0)
    matched = {'/x/measured_state': True, '/x/reference': False, '/x/servo_command': True}
    assert hold.missing(matched) == ['/x/reference', "a law's internals"]
    assert hold.release(matched, 101.0) is None
    matched.update({'/x/reference': True, '/x/super_twisting_state': True})
    assert hold.release(matched, 101.0) == []        # one law's internals is enough


def test_released_after_the_limit_naming_what_is_missing():
    hold = TrueStateHold(STREAMS, LAWS, since=100.0)
    assert hold.release({}, 100.0 + HOLD_LIMIT_S) is None
    assert hold.release({'/x/rise_state': True}, 100.0 + HOLD_LIMIT_S + 0.1) == [
        '/x/measured_state', '/x/reference', '/x/servo_command']


def test_a_recorder_of_no_law_topic_waits_for_none():
    hold = TrueStateHold({'/x/reference'}, LAWS, since=0.0)
    assert hold.release({'/x/reference': True}, 0.0) == []
