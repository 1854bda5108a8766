"""heli_testing.suite.clean_shared_memory on real Fast DDS files: a SIGKILLed node's shared-memory segment
is removed, a live node's is left."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from heli_testing import suite

SHM = Path('/dev/shm')
SEGMENT = re.compile(r'^fastrtps_[0-9a-z]{16}$')
NODE = '''
import rclpy
from rclpy.node import Node
from std_msgs.msg import String
rclpy.init()
node = Node("{name}")
node.create_publisher(String, "chatter", 10)
print("up", flush=True)
while True:
    rclpy.spin_once(node, timeout_sec=0.1)
'''


def _segments():
    return {name for name in os.listdir(SHM) if SEGMENT.match(name)}


def _start(name, env):
    node = subprocess.Popen([sys.executable, '-c', NODE.format(name=name)], env=env, stdout=subprocess.PIPE,
                            text=True)
    assert node.stdout.readline().strip() == 'up'
    return node


# Run alone: the clean looks at every Fast DDS file of the machine, and a segment another test's process is
# creating at that moment must not be judged by it.
@pytest.mark.wallclock
@pytest.mark.skipif(not SHM.is_dir(), reason='no /dev/shm')
def test_a_killed_nodes_segment_is_removed_and_a_live_ones_kept(ros_domain_id):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id))
    before = _segments()
    killed = _start('killed_node', env)
    time.sleep(0.5)
    killed_segments = _segments() - before
    assert killed_segments, 'the node made no shared-memory segment'
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    live = _start('live_node', env)
    try:
        time.sleep(0.5)
        live_segments = _segments() - before - killed_segments
        assert live_segments, 'the live node made no shared-memory segment'
        line = suite.clean_shared_memory()
        left = _segments()
        assert not killed_segments & left, (line, killed_segments & left)
        assert live_segments <= left, (line, live_segments - left)
        assert re.search(r'[1-9]\d* zombie segments cleaned', line), line
    finally:
        live.kill()
        live.wait()
