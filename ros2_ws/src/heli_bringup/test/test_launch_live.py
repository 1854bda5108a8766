"""The live Foxglove server started with the stack as separate processes: `heli_launch --live` in lockstep,
seen by a client speaking Foxglove's WebSocket protocol (heli_testing.foxglove_client); and the launch
file's `live_port` checked before any node starts (under the genuine `ros2 launch` where it is
installed)."""

import importlib.util
import os
import shutil
import signal
import subprocess
import time

import pytest

from heli_runtime.wire import decode_state
from heli_testing.foxglove_client import Client, free_port

from heli_bringup.launcher import executable_path

TOOLS = shutil.which('ros2') is not None and all(importlib.util.find_spec(m) for m in ('launch', 'launch_ros'))
STREAMS = ('/true_state', '/reference', '/servo_command', '/pose', '/reference_pose', '/tracking_error')
ENOUGH = 20          # messages of every stream before the stack is stopped
LIMIT_S = 90.0


def _stamp_ns(message):
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def test_heli_launch_live_serves_the_lockstep_stack(ros_domain_id, tmp_path):
    port = free_port()
    client = Client(f'ws://127.0.0.1:{port}', limit=LIMIT_S)
    client.start()
    proc = subprocess.Popen([str(executable_path('heli_bringup', 'heli_launch')), '--timing', 'lockstep', '--live',
                             '--live-port', str(port), '--log-dir', str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + LIMIT_S
        while time.monotonic() < deadline and proc.poll() is None and not all(
                len(client.messages.get(s, ())) >= ENOUGH for s in STREAMS):
            time.sleep(0.2)
        got = {s: len(client.messages.get(s, ())) for s in STREAMS}
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert all(n >= ENOUGH for n in got.values()), f'messages per stream {got}\n{output}'
    # The client connects as soon as the port answers: every channel is in the first advertisement, since
    # the server makes them all before it listens.
    assert set(STREAMS) <= set(client.advertisements[0]), client.advertisements
    assert f'live on ws://127.0.0.1:{port}' in output, output
    assert proc.returncode == 0, output
    # Served as the stack flew: simulated time (lockstep), rising stamps, thinned to the default 25 Hz, and
    # of those periods at most 30 a wall second (the lockstep stack runs faster than real time): stamps on
    # the 40 ms grid, some periods left out.
    states = [decode_state(payload) for _, payload in client.messages['/true_state']]
    stamps = [_stamp_ns(m) for m in states]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert all((b - a) % 40_000_000 == 0 for a, b in zip(stamps[1:], stamps[2:])), stamps[:10]
    ticks = [m.tick for m in states]
    assert ticks == sorted(ticks) and ticks[-1] > ticks[1]
    assert {c['topic'] for c in client.channels.values()} >= set(STREAMS) | {'/diagnostics', '/parameter_events'}


@pytest.mark.parametrize('value, message', [('abc', "live_port: expected a TCP port 0-65535, got 'abc'"),
                                            ('70000', "live_port: expected a TCP port 0-65535, got '70000'")])
def test_launch_file_refuses_a_bad_live_port_before_any_node(ros_domain_id, value, message):
    if TOOLS:
        argv = ['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py', 'live:=true', f'live_port:={value}']
    else:
        if os.environ.get('CI'):
            pytest.fail('ros2 launch is not installed (./heli tools installs it; CI requires it)')
        pytest.skip('ros2 launch is not installed (./heli tools installs it)')
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert message in proc.stdout + proc.stderr, proc.stdout + proc.stderr
    assert 'process started' not in proc.stdout + proc.stderr


def test_heli_launch_refuses_a_port_in_use_in_one_line(ros_domain_id, tmp_path):
    """The live server cannot bind: heli_launch stops the stack and says which process failed."""
    import socket
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run([str(executable_path('heli_bringup', 'heli_launch')), '--timing',
                               'lockstep', '--live', '--live-port', str(port), '--log-dir', str(tmp_path)],
                              capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert 'heli_launch: heli_foxglove exited with status 2; stopping the stack' in proc.stderr, proc.stderr
    log = (tmp_path / 'heli_foxglove.log').read_text()
    assert f'cannot serve Foxglove on ws://127.0.0.1:{port}: the port is in use' in log, log
