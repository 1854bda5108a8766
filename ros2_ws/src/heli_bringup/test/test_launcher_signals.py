"""heli_launch started in the background from a script stops its four nodes cleanly on SIGINT and on SIGTERM.

A shell starts a background job with SIGINT ignored (`cmd &` in a script, without job control), and an
ignored disposition survives exec: a program that relies on Python's default KeyboardInterrupt never
sees the signal there. The test reproduces that start (`bash -c 'trap "" INT; exec heli_launch ...'`,
in a session of its own), waits until every node has written its first log line, sends the signal to
heli_launch alone, and asserts that heli_launch and every child exit within STOP_WITHIN_S, the nodes
with status 0 (SIGINT handled, never escalated to SIGTERM or SIGKILL) and heli_launch with 0.

STOP_WITHIN_S: heli_launch notices the signal within 0.1 s and sends SIGINT to the nodes, which leave their
spin loop within 0.1 s and shut rclpy down; the whole stop took 2.4-5.5 s measured here (7 stops, load
average 12-14 on the 2 cores: the nodes' shutdown waits for CPU). The bound is 15 s; that no node needed
heli_launch's escalation to SIGTERM after its 5 s grace is asserted from heli_launch's output.
"""

import os
import shlex
import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest

from heli_bringup.launcher import EXECUTABLES

STARTUP_TIMEOUT_S = 60.0
STOP_WITHIN_S = 15.0


def _heli_launch():
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix('heli_bringup')) / 'lib' / 'heli_bringup' / 'heli_launch')


def _sig_ignored(pid, sig):
    """Whether `sig` is ignored by process `pid` (the SigIgn mask of /proc/<pid>/status)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('SigIgn:'):
            return bool(int(line.split()[1], 16) & (1 << (sig - 1)))
    raise AssertionError(f'/proc/{pid}/status has no SigIgn line')


def _kill_session(proc):
    """SIGKILL whatever is left of the session the test started (the children are in its process group)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=10)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_background_heli_launch_stops_its_nodes(ros_domain_id, tmp_path, sig):
    logs = tmp_path / 'logs'
    command = (f'trap "" INT; exec {shlex.quote(_heli_launch())} paper --timing realtime '
               f'--log-dir {shlex.quote(str(logs))}')
    stderr_path = tmp_path / 'heli_launch.stderr'
    with open(stderr_path, 'w') as stderr:
        proc = subprocess.Popen(['bash', '-c', command], stdout=subprocess.DEVNULL, stderr=stderr,
                                start_new_session=True)
    try:
        names = [name for _, _, name in EXECUTABLES]
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        children = []
        while time.monotonic() < deadline and proc.poll() is None:
            children = psutil.Process(proc.pid).children()
            if len(children) == len(names) and all(
                    (logs / f'{name}.log').exists() and (logs / f'{name}.log').stat().st_size > 0 for name in names):
                break
            time.sleep(0.1)
        assert proc.poll() is None, f'heli_launch exited early: {stderr_path.read_text()}'
        assert len(children) == len(names), f'{len(children)} children after {STARTUP_TIMEOUT_S} s'
        assert all((logs / f'{name}.log').stat().st_size > 0 for name in names), \
            f'not every node logged within {STARTUP_TIMEOUT_S} s'
        # The start the test stands for: heli_launch's parent ignored SIGINT, heli_launch handles it
        # itself (no longer ignored), and its children did not inherit the ignored disposition.
        assert not _sig_ignored(proc.pid, signal.SIGINT)
        assert not any(_sig_ignored(child.pid, signal.SIGINT) for child in children)

        t0 = time.monotonic()
        os.kill(proc.pid, sig)
        try:
            status = proc.wait(timeout=STOP_WITHIN_S + 15.0)
        except subprocess.TimeoutExpired:
            status = None
        stop_s = time.monotonic() - t0
        gone, alive = psutil.wait_procs(children, timeout=1.0)
        assert status is not None, f'heli_launch did not stop within {STOP_WITHIN_S + 15.0} s of {sig.name}'
        text = stderr_path.read_text()
        print(f'{sig.name}: heli_launch stopped in {stop_s:.2f} s; {text.strip().splitlines()[-1]}')
        assert not alive, f'children still running after heli_launch exited: {alive}'
        assert status == 0, f'heli_launch exit status {status}\n{text}'
        assert f'heli_launch: {sig.name}: stopping the stack' in text, text
        assert 'still running' not in text, f'a node needed more than SIGINT:\n{text}'
        assert 'exit status ' + ', '.join(f'{name} 0' for name in names) in text, text
        assert stop_s < STOP_WITHIN_S, f'heli_launch took {stop_s:.2f} s to stop after {sig.name}'
    finally:
        _kill_session(proc)


def test_stuck_in_clean_up_names_the_nodes_that_ended_themselves(tmp_path):
    """launcher.stuck_in_clean_up: status 1 and the clean-up dump's header in the node's log; another
    status, another dump (the spin loop's) or no log is not it."""
    from heli_bringup.launcher import stuck_in_clean_up
    dump = ('[INFO] started\nTimeout (0:00:03.500000)!\nThread 0x1 (most recent call first):\n  File '
            '"rclpy/node.py", line 1965 in destroy_node\n')
    (tmp_path / 'plant_simulator.log').write_text(dump)
    (tmp_path / 'heli_record.log').write_text(dump)
    (tmp_path / 'sensor_noise.log').write_text('Timeout (0:00:04)!\nThread 0x1 (most recent call first):\n')
    (tmp_path / 'rise_controller.log').write_text('Timeout (0:00:03.500000)!\n')
    codes = {'plant_simulator': 1, 'heli_record': 0, 'sensor_noise': 1, 'rise_controller': -9,
             'reference_generator': 1}
    assert stuck_in_clean_up(codes, tmp_path) == ['plant_simulator']


@pytest.mark.wallclock     # a clean start: no failsafe while the inputs begin to flow
def test_heli_launch_authenticates_by_default_with_a_clean_start(ros_domain_id, tmp_path):
    """`./heli launch` signs and verifies servo commands with a key of its own (the plant does not warn of
    the opt-out, refuses nothing, integrates), and its start is clean: no failsafe for an input that had
    not come yet. (The opt-out's warning: test_plant_loop.py.)"""
    logs = tmp_path / 'logs'
    argv = [_heli_launch(), 'paper', '--timing', 'realtime', '--duration', '6', '--log-dir', str(logs)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=180,
                          env={**os.environ, 'ROS_DOMAIN_ID': str(ros_domain_id)})
    assert done.returncode == 0, done.stderr
    plant = (logs / 'plant_simulator.log').read_text()
    controller = (logs / 'rise_controller.log').read_text()
    assert 'realtime: integration starts' in plant, plant[-2000:]
    warned = 'command_auth off: servo commands are not authenticated, any writer on servo_command is obeyed'
    assert warned not in plant, plant[-2000:]
    assert 'refused a servo command' not in plant, plant[-2000:]
    assert not [line for line in controller.splitlines() if 'failsafe' in line and 'start_timeout' in line], \
        controller[-2000:]
