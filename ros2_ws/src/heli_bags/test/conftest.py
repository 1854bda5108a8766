"""Fixtures shared by the bag tests: the bag of one short real-time flight, made once per session by the
first test needing it (test_review.py, test_bag_realtime.py), on that test's own DDS domain."""

import pytest

REALTIME_DURATION = 2.0
_CACHE = {}


@pytest.fixture
def realtime_bag(ros_domain_id, tmp_path_factory):
    """The bag of `heli_run --timing realtime --duration 2`."""
    if 'realtime' not in _CACHE:
        from heli_bringup import run
        out = tmp_path_factory.mktemp('realtime_flight')
        assert run.main(['--timing', 'realtime', '--duration', str(REALTIME_DURATION), '--out', str(out),
                         '--no-figures', '--domain-id', str(ros_domain_id)]) == 0
        _CACHE['realtime'] = out / 'bag'
    return _CACHE['realtime']
