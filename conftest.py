"""Test-session set-up shared by every package's tests.

DDS isolation: tests that start ROS 2 nodes take a domain id from the `ros_domain_id` fixture, unique
within the session, drawn from a block that depends on the process id, so that two test sessions on
one machine (or a developer's stack running beside CI) do not see each other's topics. Discovery stays on
this host.
"""

import itertools
import os

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

# Fast DDS maps a domain id to UDP ports 7400 + 250 * id: ids above 232 overflow the port range.
_BLOCK = 40
_base = 1 + (os.getpid() % 5) * _BLOCK
_ids = itertools.cycle(range(_base, _base + _BLOCK))


@pytest.fixture
def ros_domain_id(monkeypatch):
    """A DDS domain id of its own for one test; also set as ROS_DOMAIN_ID for child processes."""
    domain = next(_ids)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    return domain
