"""heli_runtime.node_main.middleware_defaults: the settings a heli process takes unless its environment
chooses otherwise."""

import os

from heli_runtime.node_main import middleware_defaults

PUBLICATION_MODE_VARIABLE = 'RMW_FASTRTPS_PUBLICATION_MODE'

VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY', PUBLICATION_MODE_VARIABLE)


def _clear(monkeypatch):
    for name in VARIABLES:
        monkeypatch.delenv(name, raising=False)


def test_an_empty_environment_gets_localhost_discovery_and_fast_dds_own_publication_mode(monkeypatch):
    _clear(monkeypatch)
    middleware_defaults()
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert PUBLICATION_MODE_VARIABLE not in os.environ
    assert 'ROS_LOCALHOST_ONLY' not in os.environ


def test_the_users_choices_stand(monkeypatch):
    _clear(monkeypatch)
    monkeypatch.setenv('ROS_LOCALHOST_ONLY', '0')
    monkeypatch.setenv(PUBLICATION_MODE_VARIABLE, 'ASYNCHRONOUS')
    middleware_defaults()
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in os.environ    # ROS_LOCALHOST_ONLY is a choice too
    assert os.environ[PUBLICATION_MODE_VARIABLE] == 'ASYNCHRONOUS'
    monkeypatch.delenv('ROS_LOCALHOST_ONLY')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    middleware_defaults()
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
