"""heli_runtime.node_main.middleware_defaults: the settings a heli process takes unless its environment
chooses otherwise."""

import os
import xml.etree.ElementTree as ElementTree

import pytest

from heli_runtime.node_main import DDS_PROFILE, DDS_PROFILE_VARIABLES, middleware_defaults

PUBLICATION_MODE_VARIABLE = 'RMW_FASTRTPS_PUBLICATION_MODE'

VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY', PUBLICATION_MODE_VARIABLE,
             'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


def _clear(monkeypatch):
    for name in VARIABLES:
        monkeypatch.delenv(name, raising=False)


def test_an_empty_environment_gets_localhost_discovery_and_fast_dds_own_publication_mode(monkeypatch, tmp_path):
    _clear(monkeypatch)
    monkeypatch.chdir(tmp_path)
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


def test_an_empty_environment_gets_the_heartbeat_profile(monkeypatch, tmp_path):
    _clear(monkeypatch)
    monkeypatch.chdir(tmp_path)
    middleware_defaults()
    assert [os.environ[name] for name in DDS_PROFILE_VARIABLES] == [DDS_PROFILE, DDS_PROFILE]
    # The installed file is the one the module names, and says what its docstring says.
    root = ElementTree.parse(DDS_PROFILE).getroot()
    profiles = root.find(f'{NS}profiles')
    writer = profiles.find(f'{NS}data_writer')
    assert writer.get('is_default_profile') == 'true'
    period = writer.find(f'{NS}times/{NS}heartbeatPeriod')
    assert int(period.find(f'{NS}sec').text) * 1_000_000_000 + int(period.find(f'{NS}nanosec').text) == 10_000_000
    # The response delays are Fast DDS's own: nothing else is set, on writers or readers.
    assert [child.tag for child in writer.find(f'{NS}times')] == [f'{NS}heartbeatPeriod']
    assert [child.tag for child in profiles] == [f'{NS}data_writer']


@pytest.mark.parametrize('name', DDS_PROFILE_VARIABLES)
def test_a_profile_file_of_the_users_stands(monkeypatch, tmp_path, name):
    _clear(monkeypatch)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(name, '/etc/theirs.xml')
    middleware_defaults()
    assert os.environ[name] == '/etc/theirs.xml'
    assert [other for other in DDS_PROFILE_VARIABLES if other != name and other in os.environ] == []


@pytest.mark.parametrize('default_file', ['DEFAULT_FASTRTPS_PROFILES.xml', 'DEFAULT_FASTDDS_PROFILES.xml'])
def test_a_default_profile_in_the_working_directory_stands(monkeypatch, tmp_path, default_file):
    _clear(monkeypatch)
    (tmp_path / default_file).write_text('<dds/>')
    monkeypatch.chdir(tmp_path)
    middleware_defaults()
    assert [name for name in DDS_PROFILE_VARIABLES if name in os.environ] == []
