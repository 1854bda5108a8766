"""The stack driven by the genuine ROS 2 Jazzy tools: `ros2 launch`, `ros2 run`, `ros2 param`, `ros2 lifecycle`,
`ros2 service`, `ros2 node`.

The tools are not on PyPI: `./heli tools SOURCE_DIR` installs them (docs/ros2_tools.md). Where they are
absent these tests are skipped with the reason; with the environment variable CI set they are required
and fail instead. Every process a test starts runs in a session of its own and is killed with its whole
process group at the end, also on failure; a stop that the test asserts sends SIGINT to the tool only
(as `kill -INT <pid>` from a script would), the tool stops its children. CLI calls use `--no-daemon`, so
that no ros2 daemon is left behind.

A probe node in a context of its own on the test's DDS domain observes the streams (spun in a thread,
so that it keeps observing while a CLI call runs):
- lockstep: every stream carries one message per plant tick, stamped with the simulated time; its
  declared rate holds exactly when the distinct stamps of a window are consecutive multiples of the
  period with no gap, which is asserted (a lost or extra tick fails it);
- realtime: the publishers stamp their grid times, so the count of stamps inside a wall-clock window,
  divided by the window, is each stream's rate: asserted within RT_RATE_TOLERANCE of the declared rate.
"""

import importlib.util
import math
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import psutil
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_runtime import wire
from heli_runtime.node_main import STOP_DUMP_S, dump_header
from heli_testing import verdicts
from heli_testing.host_starvation import (
    SHORTEST_CRASH_STALL_S,
    Failure,
    StarvationWatch,
    loop_stall,
    stream_short,
    sustained,
)
from heli_testing.retry_policy import decide, decide_starved, observer_loss, published_between

# Measured in this file's runs on the 2-core machine shared with other jobs (load average 12-19): a stack
# up 10-40 s after its start, one ros2 CLI call 4-20 s, lockstep at 0.08-0.45x real time, a stop 3-7 s.
STARTUP_TIMEOUT_S = 120.0
CLI_TIMEOUT_S = 90.0
STOP_WITHIN_S = 20.0
RT_WINDOW_S = 5.0
# Realtime rate bound. The plant and the reference generator publish every grid tick stamped with its grid
# time (a late timer catches up), the controller answers each measurement: with the CPU it needs, every
# stream counts 500 Hz to within a few messages per window (test_stack_realtime.py measures 499.6-500.1 Hz
# for the same four processes under heli_launch). 2 % is 10 messages of a 5 s window. A starved stack
# fails it (at load average 4-8 here the nodes' main threads waited for a CPU 77-93 % of 0.5 s intervals,
# the plant fell to 90-310 Hz or crashed): an attempt is flown again only with evidence of its failure's
# kind (heli_testing.retry_policy): starvation of the nodes or the host inside the window of each failure,
# as long as the pause that causes it (host_starvation.explain), and is reported as not judged when every
# attempt was (RT_ATTEMPTS); every retry and not judged is counted (heli_testing.verdicts).
RT_RATE_TOLERANCE = 0.02
RT_ATTEMPTS = 3

STREAMS = ('true_state', 'measured_state', 'reference', 'servo_command', 'rise_state')
NODES = ('plant_simulator', 'sensor_noise', 'reference_generator', 'rise_controller')
EXECUTABLES = (('heli_sim', 'sensor_noise'), ('heli_control', 'reference_generator'),
               ('heli_control', 'rise_controller'), ('heli_sim', 'plant_simulator'))
TOOL_MODULES = ('ros2cli', 'ros2run', 'ros2node', 'ros2param', 'ros2service', 'ros2lifecycle', 'ros2launch',
                'launch', 'launch_ros', 'composition_interfaces')


def _missing_tools():
    missing = [] if shutil.which('ros2') else ['the ros2 command']
    return missing + [m for m in TOOL_MODULES if importlib.util.find_spec(m) is None]


MISSING = _missing_tools()
REQUIRED = os.environ.get('CI', '').strip().lower() not in ('', '0', 'false', 'no')


@pytest.fixture(autouse=True)
def _genuine_tools():
    if MISSING:
        reason = f'ROS 2 tools absent ({", ".join(MISSING)}); ./heli tools SOURCE_DIR installs them'
        if REQUIRED:
            pytest.fail(f'CI is set, so the ROS 2 tools are required: {reason}')
        pytest.skip(reason)


# ----- processes -----

def _group_members(pgid):
    """Live (non-zombie) processes of process group `pgid`."""
    members = []
    for proc in psutil.process_iter(['status']):
        try:
            if os.getpgid(proc.pid) == pgid and proc.info['status'] != psutil.STATUS_ZOMBIE:
                members.append(proc)
        except (ProcessLookupError, psutil.Error):
            pass
    return members


class Processes:
    """Processes a test starts, each in a session of its own, its output in <log_dir>/<name>.log."""

    def __init__(self, log_dir):
        self.log_dir = Path(log_dir)
        self.started = []

    def start(self, name, argv, env=None):
        log = open(self.log_dir / f'{name}.log', 'w')
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
        self.started.append((name, proc, log))
        return proc

    def log(self, name):
        return (self.log_dir / f'{name}.log').read_text()

    def tails(self, lines=15):
        return '\n'.join(f'--- {name}.log\n' + '\n'.join(self.log(name).splitlines()[-lines:])
                         for name, _, _ in self.started)

    def failed(self):
        return [(name, proc.returncode) for name, proc, _ in self.started if proc.poll() is not None]

    def kill_all(self):
        for _, proc, log in self.started:
            for member in _group_members(proc.pid):
                try:
                    member.kill()
                except psutil.Error:
                    pass
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=10)
            log.close()


@pytest.fixture
def processes(tmp_path):
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        procs.kill_all()


def ros2(*args, timeout=CLI_TIMEOUT_S):
    """`ros2 ARGS...` in a session of its own; (status, stdout, stderr). Killed with its group on timeout."""
    t0 = time.monotonic()
    proc = subprocess.Popen(['ros2', *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
        print(f'ros2 {" ".join(args[:2])}: {time.monotonic() - t0:.1f} s')
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise AssertionError(f'ros2 {" ".join(args)}: no answer within {timeout} s\n{out}\n{err}') from None
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return proc.returncode, out, err


def ros2_on_node(*args, spin_times=(1.0, 3.0, 8.0)):
    """`ros2 VERB --no-daemon --spin-time T ARGS...` of a verb that looks the node up in the graph first
    (lifecycle set, param describe): without the daemon the graph is what one spin of T seconds discovered,
    which on a loaded machine can miss the node. Only that answer ('Node not found') is retried, with a
    longer spin; any other outcome is returned."""
    verb, rest = args[:2], args[2:]
    for spin in spin_times:
        status, out, err = ros2(*verb, '--no-daemon', '--spin-time', str(spin), *rest)
        if (out + err).strip() != 'Node not found':
            break
    return status, out, err


# ----- observation -----

class _Decoded:
    """A list-like view of serialised messages, each decoded (`decode`, heli_runtime.wire) only when read,
    as `fields(sample)`."""

    def __init__(self, decode, fields):
        self.raw = []
        self._decode = decode
        self._fields = fields

    def __len__(self):
        return len(self.raw)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self._fields(self._decode(data)) for data in self.raw[index]]
        return self._fields(self._decode(self.raw[index]))


def _ns(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class SpunNode:
    """A node in a Context of its own on one DDS domain, spun by an events executor in a thread of its own
    once `spin_in_thread` is called (after its subscriptions and timers are made)."""

    def __init__(self, domain_id, name):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)

    def spin_in_thread(self):
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.1)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Probe(SpunNode):
    """Subscribes to the stack's streams on one DDS domain; spun in a thread of its own. Every stream is
    taken as CDR bytes (its stamp read from them), to keep the observer's CPU away from the stack it
    observes; servo commands and controller states are decoded (heli_runtime.wire) when the test reads them."""

    def __init__(self, domain_id):
        super().__init__(domain_id, 'test_ros2_tools_probe')
        self.stamps = {topic: [] for topic in STREAMS}
        self.commands = _Decoded(wire.decode_command, lambda m: (_ns(m.header.stamp), m.mode))
        self.states = _Decoded(wire.decode_controller_state,
                               lambda m: (_ns(m.header.stamp), _ns(m.t0), tuple(m.k), tuple(m.alpha)))
        keep = {'servo_command': self.commands.raw, 'rise_state': self.states.raw}
        # (stamp ns, node name, {key: value}) of the reference generator's /diagnostics: its count of the
        # references it published (retry_policy.observer_loss).
        self.reports = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, msg_type in (('true_state', AttitudeState), ('measured_state', AttitudeState),
                                ('reference', AttitudeReference), ('servo_command', ServoCommand),
                                ('rise_state', RiseControllerState)):
            self.node.create_subscription(msg_type, topic, self._on_bytes(self.stamps[topic], keep.get(topic)),
                                          qos, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, qos)
        self.spin_in_thread()

    @staticmethod
    def _on_bytes(stamps, keep):
        def on_bytes(data):
            # The header's stamp (heli_runtime.wire: the first field of every stream is a std_msgs/Header).
            stamp = wire.serialized_stamp_ns(data)
            if keep is not None:
                keep.append(data)
            stamps.append(stamp)
        return on_bytes

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'reference_generator':
                self.reports.append((_ns(msg.header.stamp), status.name, {kv.key: kv.value for kv in status.values}))


    def node_names(self):
        return {name for name, _ in self.node.get_node_names_and_namespaces()}

    def newest(self, topic):
        stamps = self.stamps[topic]
        return stamps[-1] if stamps else None



@pytest.fixture
def probe(ros_domain_id):
    p = Probe(ros_domain_id)
    try:
        yield p
    finally:
        p.close()


def wait_until(predicate, timeout, what, processes=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        if processes is not None and processes.failed():
            raise AssertionError(f'while waiting for {what}: exited {processes.failed()}\n{processes.tails()}')
        time.sleep(0.05)
    raise AssertionError(f'{what}: not within {timeout:g} s' + (f'\n{processes.tails()}' if processes else ''))


def wait_stack_up(probe, processes):
    """Every node in the graph and every stream flowing."""
    t0 = time.monotonic()
    wait_until(lambda: set(NODES) <= probe.node_names() and all(probe.stamps.values()), STARTUP_TIMEOUT_S,
               'the four nodes and their five streams', processes)
    print(f'stack up in {time.monotonic() - t0:.1f} s')


def assert_lockstep_ticks(probe, period_ns, sim_window_s=0.5, timeout=60.0):
    """The next `sim_window_s` simulated seconds: every stream has one stamp per tick of `period_ns`, none
    missing. Returns the simulated-time speed (simulated s per wall s)."""
    start = probe.newest('true_state')
    t_wall = time.monotonic()
    end = start + int(sim_window_s * 1e9)
    wait_until(lambda: all(s and s[-1] >= end + 2 * period_ns for s in probe.stamps.values()), timeout,
               f'{sim_window_s:g} simulated s of every stream')
    speed = sim_window_s / (time.monotonic() - t_wall)
    first = (start // period_ns + 1) * period_ns
    expected = list(range(first, end, period_ns))
    for topic in STREAMS:
        got = sorted({ns for ns in probe.stamps[topic] if first <= ns < end})
        missing, extra = sorted(set(expected) - set(got)), sorted(set(got) - set(expected))
        assert got == expected, (f'{topic}: {len(got)} distinct stamps in [{first}, {end}) ns, expected '
                                 f'{len(expected)} at {period_ns} ns; missing {missing[:5]}, extra {extra[:5]}')
    return speed


class UncleanStop(AssertionError):
    """A node of `ros2 launch` that did not finish cleanly after SIGINT (seen once in CI: the controller
    answered neither SIGINT nor SIGTERM, and its own 3 s stop timer, a Python thread, never ran either, as
    if its main thread were blocked in C holding the GIL). The node's stack, which its stall watchdog
    (heli_runtime.node_main.StallDump) writes to stderr, is in the launch log the message holds.
    `evidence`: the node's own clean-up dump in that log ('' without one: then no retry, retry_policy kind
    'stuck_clean_up')."""

    def __init__(self, what, evidence):
        super().__init__(what)
        self.evidence = evidence


def clean_up_dump(log, name):
    """The evidence, or '': the launch `log` holds node `name`'s clean-up dump (the header its watchdog
    writes STOP_DUMP_S after the stop signal, on a line of that node)."""
    header = dump_header(STOP_DUMP_S)
    if re.search(rf'^\[{re.escape(name)}-\d+\] {re.escape(header)}', log, re.MULTILINE):
        return f'the launch log holds the clean-up dump {name} writes {STOP_DUMP_S:g} s after the stop signal'
    return ''


def stop_launch(launch, processes, name='launch'):
    """SIGINT to `ros2 launch` alone (started as process `name`): it stops its nodes; every one finishes
    cleanly, nothing is left."""
    t0 = time.monotonic()
    launch.send_signal(signal.SIGINT)
    try:
        status = launch.wait(timeout=STOP_WITHIN_S)
    except subprocess.TimeoutExpired:
        raise AssertionError(f'ros2 launch still running {STOP_WITHIN_S} s after SIGINT\n{processes.tails()}')
    stop_s = time.monotonic() - t0
    wait_until(lambda: not _group_members(launch.pid), 5.0, 'the launched nodes to exit')
    log = processes.log(name)
    print(f'ros2 launch stopped in {stop_s:.2f} s, status {status}')
    assert status == 0, f'ros2 launch exit status {status}\n{log}'
    for name in NODES:
        if not re.search(rf'^\[INFO\] \[{name}-\d+\]: process has finished cleanly', log, re.MULTILINE):
            raise UncleanStop(f'{name} did not finish cleanly\n{log}', clean_up_dump(log, name))
    assert 'Traceback' not in log, log


def _config(name):
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('heli_bringup')) / 'config' / name


# ----- ros2 launch -----

def _node_pids(launch):
    """{node name: pid} of the stack's node processes that `ros2 launch` started (in its process group)."""
    pids = {}
    for proc in _group_members(launch.pid):
        try:
            parts = {os.path.basename(part) for part in proc.cmdline()[:2]}
        except psutil.Error:
            continue
        pids.update({name: proc.pid for name in NODES if name in parts})
    return pids


CHAIN = {'true_state': ('plant_simulator',), 'measured_state': ('plant_simulator', 'sensor_noise'),
         'reference': ('reference_generator',), 'servo_command': ('plant_simulator', 'sensor_noise', 'rise_controller'),
         'rise_state': ('plant_simulator', 'sensor_noise', 'rise_controller')}


def _fly_realtime_launch(probe, processes, name, rates, arguments=()):
    """One attempt: `ros2 launch` the realtime stack, count every stream over RT_WINDOW_S. Returns (the
    launch process, the failures found (host_starvation.Failure: those a stall of the host can cause), the
    watch of the nodes' run-queue wait, why this process (the probe's) was held off in the window or None
    (context, never evidence), the evidence that the probe lost references the generator published or None,
    the rate failures that loss leaves not judged in this attempt)."""
    for stamps in (*probe.stamps.values(), probe.commands.raw, probe.states.raw, probe.reports):
        stamps.clear()
    launch = processes.start(name, ['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py', 'timing:=realtime',
                                    *arguments])
    watch = StarvationWatch(lambda: _node_pids(launch))
    launched = time.time_ns()
    try:
        wait_stack_up(probe, processes)
        time.sleep(2.0)                 # start-up transient (failsafe until every input is in, recovery)
        window_start = time.time_ns()
        time.sleep(RT_WINDOW_S)
        window_end = time.time_ns()
        time.sleep(0.3)                 # messages stamped inside the window still in flight
    finally:
        watch.stop()
    # A node that exited is a defect: a process held off by the host waits, it does not exit (no window).
    failures = [Failure(f'exited: {processes.failed()}', window_end, window_end, None)] if processes.failed() else []
    span_s = (window_end - window_start) / 1e9
    measured = {topic: sum(window_start <= ns < window_end for ns in list(probe.stamps[topic])) / span_s
                for topic in STREAMS}
    short = []
    for t, r in measured.items():
        if abs(r - rates[t]) > RT_RATE_TOLERANCE * rates[t]:
            what = f'{t} at {r:.1f} Hz, declared {rates[t]} Hz'
            # Below: its missing messages span this long; above: no stall makes more than the grid holds.
            if r < rates[t]:
                short.append(stream_short(what, window_start, window_end, (rates[t] - r) * span_s / rates[t],
                                          CHAIN[t]))
            else:
                failures.append(Failure(what, window_start, window_end, None, CHAIN[t]))
    # The probe's own losses: the reference generator counts what it publishes ('published (total)' on
    # /diagnostics, 1 Hz); fewer references received between its reports around the window than that count
    # rose by are references the probe lost, and a stream short by no larger a share may have lost its
    # messages at the probe too: not judged in this attempt (retry_policy kind 'observer_loss').
    observer_lost, excused = None, []
    if short:
        report_by = time.monotonic() + 2.5
        while time.monotonic() < report_by and not any(r[0] >= window_end for r in list(probe.reports)):
            time.sleep(0.05)
        counted = published_between(list(probe.reports), 'reference_generator', 'published (total)', window_start,
                                    window_end)
        if counted is not None:
            first, last, published = counted
            received = sum(1 for ns in list(probe.stamps['reference']) if first < ns <= last)
            observer_lost = observer_loss(received, published, RT_RATE_TOLERANCE, 'references', 'the probe')
    for failure in short:
        if observer_lost and failure.shortfall_share() <= observer_lost[1] + RT_RATE_TOLERANCE:
            excused.append(failure)
        else:
            failures.append(failure)
    log = processes.log(name)
    crash = re.search(r'\[(\d+\.\d+)\] \[plant_simulator\]: (crash at t = [^\n]*)', log)
    started = re.search(r'\[(\d+\.\d+)\] \[plant_simulator\]: realtime: integration starts', log)
    if crash:
        # The loop's longest stall from the start of integration to the crash: the largest gap between
        # the controller's answers (it answers each measurement, skipping to the newest after a stall).
        start_ns = int(float(started.group(1)) * 1e9) if started else launched
        crash_ns = int(float(crash.group(1)) * 1e9)
        answers = sorted(ns for ns in list(probe.stamps['servo_command']) if start_ns <= ns <= crash_ns)
        stall_s = max((b - a for a, b in zip(answers, answers[1:])), default=0) / 1e9
        what = (f'{crash.group(2)}, {(crash_ns - start_ns) / 1e9:.2f} s after integration started; the longest '
                f'pause of servo_command before it {1e3 * stall_s:.0f} ms')
        failures.append(loop_stall(what, start_ns, crash_ns, stall_s, SHORTEST_CRASH_STALL_S)
                        or Failure(what, start_ns, crash_ns, None))
    elif 'realtime: integration starts' not in log:
        # The gate opens on realtime_start_answers prompt answers in a row (0.1 s): shut all flight long
        # needs the host to hold the loop off throughout (host_starvation.sustained).
        failures.append(sustained('the plant never started integrating: its start gate held it (the controller '
                                  'did not answer its states promptly)', launched, window_end))
    print(f'{name}: rates over {RT_WINDOW_S:.1f} s: ' + ', '.join(f'{t} {r:.1f} Hz' for t, r in measured.items())
          + f'; load average {os.getloadavg()[0]:.1f}; run-queue wait (worst {watch.interval:g} s) '
          f'{watch.describe()}; steal {watch.steal_percent():.1f} %; most waited for a CPU within 0.35 s of the '
          'window: ' + ', '.join(f'{n} {1e3 * w:.0f} ms' for n, w in
                                 sorted(watch.most_waited(0.35, window_start, window_end).items())))
    if excused:
        print(f'{name}: {observer_lost[0]}; not judged in this attempt: ' + '; '.join(f.what for f in excused))
    return (launch, failures, watch, watch.observer_starved(window_start, window_end),
            observer_lost[0] if excused else None, excused)


def test_ros2_launch_realtime_streams_at_declared_rates(probe, processes, realtime_flight):
    """Every stream at its declared rate, the plant integrating (its start gate opened) and not crashed,
    with the settings README says to run with as launch arguments (`rt_priority:=40 gc_mode:=freeze`)
    where the OS permits SCHED_FIFO (conftest.py realtime_flight). An attempt that fails is flown again
    (RT_ATTEMPTS in all) only with evidence of its failure's kind (heli_testing.retry_policy): that the host
    starved the nodes (heli_testing.host_starvation); if every attempt was starved the test is not judged
    (skipped with the evidence, and counted); any other failure fails it. The probe counts in this process:
    its own hold-off (StarvationWatch.observer_starved) is printed beside a failure, never evidence for it;
    the streams short by no more than the share of references the probe demonstrably lost (the generator's
    own count of what it published) are not judged in that attempt, which is flown again. An unclean stop is
    flown again only with the node's clean-up dump in the launch log."""
    arguments = realtime_flight.launch_arguments()
    declared = yaml.safe_load(_config('stack_realtime.yaml').read_text())
    rates = {'true_state': declared['/**/plant_simulator']['ros__parameters']['state_rate'],
             'measured_state': declared['/**/plant_simulator']['ros__parameters']['state_rate'],
             'reference': declared['/**/reference_generator']['ros__parameters']['rate'],
             'servo_command': declared['/**/rise_controller']['ros__parameters']['rate'],
             'rise_state': declared['/**/rise_controller']['ros__parameters']['rate']}
    verdicts.flying()
    for attempt in range(1, RT_ATTEMPTS + 1):
        launch, failures, watch, held_off, lost, excused = _fly_realtime_launch(
            probe, processes, f'launch{attempt}', rates, arguments)
        cause, tails = None, ''
        if failures:
            decision = decide_starved(failures, watch.samples, watch.steal_samples, attempt, RT_ATTEMPTS)
            if held_off:
                decision = decision._replace(text=f'{decision.text}\n(context, not evidence: {held_off})')
            tails = processes.tails()
        elif excused:
            decision = decide('observer_loss', lost, attempt, RT_ATTEMPTS,
                              'not judged in this attempt: ' + '; '.join(f.what for f in excused))
        else:
            try:
                stop_launch(launch, processes, f'launch{attempt}')
                return
            except UncleanStop as exc:
                cause, tails = exc, str(exc)
                decision = decide('stuck_clean_up', exc.evidence, attempt, RT_ATTEMPTS, str(exc).splitlines()[0])
        verdicts.apply(decision, cause, tails=tails)
        processes.kill_all()
        processes.started.clear()
        time.sleep(5.0)


def test_ros2_launch_lockstep_ticks_and_lifecycle(probe, processes):
    launch = processes.start('launch', ['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py',
                                        'timing:=lockstep'])
    wait_stack_up(probe, processes)
    speed = assert_lockstep_ticks(probe, period_ns=2_000_000)
    print(f'ros2 launch lockstep: every stream at 500 Hz of simulated time; {speed:.2f}x real time')

    # deactivate: one neutral command, then no command; the lockstep plant waits for one, so the
    # simulated time stops.
    n_commands = len(probe.commands)
    status, out, err = ros2_on_node('lifecycle', 'set', '/rise_controller', 'deactivate')
    assert (status, out.strip()) == (0, 'Transitioning successful'), (status, out, err)
    time.sleep(0.5)
    frozen = probe.newest('true_state')
    time.sleep(1.0)
    assert probe.newest('true_state') == frozen, 'the simulated time advanced with the controller inactive'
    modes = [mode for _, mode in probe.commands[n_commands:]]
    assert 1 in modes, f'no neutral command (mode 1) on deactivate: modes {sorted(set(modes))}'
    assert modes[-1] == 1, f'a command after the neutral one: modes {modes[-5:]}'

    # activate: commands again, the loop runs on, t0 restarts after the pause.
    n_commands, n_states = len(probe.commands), len(probe.states)
    status, out, err = ros2_on_node('lifecycle', 'set', '/rise_controller', 'activate')
    assert (status, out.strip()) == (0, 'Transitioning successful'), (status, out, err)
    wait_until(lambda: probe.newest('true_state') > frozen + 500_000_000, 60.0,
               'half a simulated second after activate', processes)
    assert {mode for _, mode in probe.commands[n_commands:]} == {0}, 'commands after activate not all ACTIVE'
    t0s = {t0 for _, t0, _, _ in probe.states[n_states:]}
    assert len(t0s) == 1 and t0s.pop() >= frozen, f't0 after activate: {t0s}, the pause began at {frozen} ns'
    stop_launch(launch, processes)


def test_ros2_launch_params_file_then_param_and_reset(probe, processes, tmp_path):
    """params_file:= a lockstep file at 250 Hz that runs forever (the default files are 500 Hz): every
    stream at 250 Hz shows the file is the one used. Then `ros2 param describe/set` and the reset service
    on the running controller, their effect seen in its published state."""
    from heli_offline.scenario import load_scenario

    from heli_bringup.launcher import write_parameter_file
    from heli_bringup.stack_parameters import stack_parameters
    params = stack_parameters(load_scenario('paper', {'control_rate': 250.0}), 'lockstep', 0.0)
    params_file = write_parameter_file(params, tmp_path)
    launch = processes.start('launch', ['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py',
                                        f'params_file:={params_file}'])
    wait_stack_up(probe, processes)
    speed = assert_lockstep_ticks(probe, period_ns=4_000_000)
    print(f'ros2 launch params_file (lockstep, 250 Hz): every stream at 250 Hz; {speed:.2f}x real time')

    status, out, err = ros2_on_node('param', 'describe', '/rise_controller', 'alpha', 'rate')
    assert status == 0, (out, err)
    assert ('Parameter name: alpha\n  Type: double array\n  Description: alpha: diagonal of the integral gain; '
            '>= 0.5 (condition (44) of the paper) [1/s]\n  Constraints:\n    Min value: 0.5\n') in out, out
    assert 'Parameter name: rate\n  Type: double\n' in out and \
        'Additional constraints: fixed at start-up; in [1, 100000]' in out, out

    assert probe.states[-1][2] == (2.8, 1.3, 4.75)
    status, out, err = ros2('param', 'set', '--no-daemon', '--timeout', '30', '/rise_controller', 'k',
                            '[3.0, 1.3, 4.75]')
    assert (status, out.strip(), err.strip()) == (0, 'Set parameter successful', ''), (status, out, err)
    wait_until(lambda: probe.states[-1][2] == (3.0, 1.3, 4.75), 30.0, 'the new K in rise_state', processes)

    for name, value, refusal in (
            ('alpha', '[1.0, 0.4, 1.0]', 'alpha[1]: must be >= 0.5, got 0.4'),
            ('rate', '100.0', 'rate: fixed at start-up (restart the node to change it); refused 100.0')):
        status, out, err = ros2('param', 'set', '--no-daemon', '--timeout', '30', '/rise_controller', name, value)
        assert err.strip() == f'Setting parameter failed: {refusal}', (status, out, err)
    n_states = len(probe.states)
    wait_until(lambda: len(probe.states) > n_states + 10, 30.0, 'controller states after the refusals', processes)
    assert {(k, alpha) for _, _, k, alpha in probe.states[n_states:]} == {((3.0, 1.3, 4.75), (1.0, 1.0, 1.0))}

    t0_before = probe.states[-1][1]
    called_at = probe.newest('true_state')
    status, out, err = ros2('service', 'call', '/rise_controller/reset', 'std_srvs/srv/Trigger')
    assert status == 0 and 'Trigger_Response(success=True' in out, (status, out, err)
    wait_until(lambda: probe.states[-1][1] > t0_before, 30.0, 't0 restarted by the reset', processes)
    assert probe.states[-1][1] >= called_at, (probe.states[-1][1], called_at)
    stop_launch(launch, processes)


def test_ros2_launch_refuses_a_missing_params_file(ros_domain_id, tmp_path):
    missing = tmp_path / 'no_such_file.yaml'
    status, out, err = ros2('launch', 'heli_bringup', 'heli_stack.launch.py', f'params_file:={missing}')
    assert status == 1, (status, out, err)
    assert f"params_file: not a file: '{missing}'" in out + err, out + err
    assert 'process started' not in out + err, out + err


def test_ros2_launch_stream_reliability_reaches_every_node(probe, processes):
    """stream_reliability:=best_effort: every data stream's writer offers BEST_EFFORT (the probe's view of
    the graph); a value outside the choices is refused before any node starts."""
    status, out, err = ros2('launch', 'heli_bringup', 'heli_stack.launch.py', 'stream_reliability:=fast')
    assert status == 1, (status, out, err)
    assert "stream_reliability: expected one of reliable, best_effort, got 'fast'" in out + err, out + err
    assert 'process started' not in out + err, out + err

    launch = processes.start('launch', ['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py',
                                        'timing:=lockstep', 'stream_reliability:=best_effort'])
    wait_until(lambda: set(NODES) <= probe.node_names(), STARTUP_TIMEOUT_S, 'the four nodes', processes)
    writers = {'true_state': 'plant_simulator', 'measured_state': 'sensor_noise',
               'reference': 'reference_generator', 'servo_command': 'rise_controller',
               'rise_state': 'rise_controller'}

    def offered():
        return {topic: {(i.node_name, i.qos_profile.reliability)
                        for i in probe.node.get_publishers_info_by_topic(f'/{topic}')} for topic in writers}
    wait_until(lambda: all(offered().values()), STARTUP_TIMEOUT_S, 'a publisher on every stream', processes)
    assert offered() == {topic: {(node, ReliabilityPolicy.BEST_EFFORT)} for topic, node in writers.items()}
    stop_launch(launch, processes)


class RogueWriter(SpunNode):
    """A plain rclpy process's view of the stack: publishes unsigned ServoCommands (delta_ped 49, the attack
    that drove an unauthenticated stack to 43 deg) on servo_command at `rate` while `attacking` is set; keeps
    the largest |true attitude| per axis seen meanwhile and the plant's /diagnostics statuses."""

    def __init__(self, domain_id, rate=500.0):
        super().__init__(domain_id, 'rogue_writer')
        self.pub = self.node.create_publisher(ServoCommand, 'servo_command', QoSProfile(depth=10))
        self.attacking = threading.Event()
        self.sent = 0
        self.largest = [0.0, 0.0, 0.0]    # rad, while `watching` is set
        self.watching = False
        self.plant_statuses = []           # (level, message, {key: value}) of the plant's /diagnostics
        self.node.create_subscription(AttitudeState, 'true_state', self._on_state, QoSProfile(depth=100))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, QoSProfile(depth=100))
        self.node.create_timer(1.0 / rate, self._on_timer)
        self.spin_in_thread()


    def _on_timer(self):
        if not self.attacking.is_set():
            return
        msg = ServoCommand(delta_lon=0.0, delta_lat=0.0, delta_ped=49.0, mode=ServoCommand.MODE_ACTIVE)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.measurement_stamp = msg.header.stamp
        self.pub.publish(msg)
        self.sent += 1

    def _on_state(self, msg):
        if self.watching:
            self.largest = [max(a, abs(v)) for a, v in zip(self.largest, msg.eta)]

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'plant_simulator':
                self.plant_statuses.append((status.level, status.message,
                                            {kv.key: kv.value for kv in status.values}))



def test_ros2_launch_default_arguments_refuse_a_rogue_writer(probe, processes, ros_domain_id, realtime_flight):
    """`ros2 launch` with its default arguments authenticates servo commands: a plain rclpy process writing
    unsigned commands beside it at 500 Hz for 3 s changes nothing (every true angle stays within the
    reference's amplitude, 10 / 15 / 20 deg, plus 2 deg), the plant counts the refusals and reports them
    (ERROR) on /diagnostics, and the launch's own key is gone once it stops. The start is clean: no
    failsafe for an input that had not come yet. The nodes run with the scheduling README gives for a real-time
    flight (conftest.py realtime_flight): on normal scheduling, beside the other tests, a starved loop's
    delay alone can make the helicopter diverge."""
    # The launch's temporary files go to a folder of this test's: a launch of another test running at the
    # same time (pytest-xdist) makes its key in the shared temporary folder.
    private_tmp = processes.log_dir / 'tmp'
    private_tmp.mkdir()
    launch = processes.start('launch', ['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py',
                                        *realtime_flight.launch_arguments()],
                             env={**os.environ, 'TMPDIR': str(private_tmp)})
    rogue = RogueWriter(ros_domain_id)
    try:
        wait_stack_up(probe, processes)
        made = set(private_tmp.glob('heli_launch_key_*'))
        assert len(made) == 1, made
        key_file = next(iter(made)) / 'command.key'
        assert (key_file.stat().st_mode & 0o777) == 0o600
        time.sleep(2.0)                                    # start-up transient
        rogue.watching = True
        rogue.attacking.set()
        time.sleep(3.0)
        rogue.attacking.clear()
        time.sleep(1.5)                                    # the plant's next report (1 Hz) and the aftermath
        rogue.watching = False
        assert rogue.sent > 500, rogue.sent
        bounds = [math.radians(a + 2.0) for a in (10.0, 15.0, 20.0)]
        assert all(v <= b for v, b in zip(rogue.largest, bounds)), (
            'largest true angles ' + ', '.join(f'{math.degrees(v):.2f}' for v in rogue.largest) + ' deg; the plant '
            f'reported {rogue.plant_statuses[-2:]}')
        refused = max((int(values.get('refused commands: unsigned', 0)) for _, _, values in rogue.plant_statuses),
                      default=0)
        assert refused > 0.5 * rogue.sent, (refused, rogue.sent)
        assert any(level == DiagnosticStatus.ERROR and 'servo commands refused' in message
                   for level, message, _ in rogue.plant_statuses), rogue.plant_statuses[-3:]
        print(f'rogue writer beside ros2 launch: {rogue.sent} unsigned commands, {refused} refused; largest true '
              'angles ' + ', '.join(f'{math.degrees(v):.2f}' for v in rogue.largest) + ' deg')
    finally:
        rogue.close()
    stop_launch(launch, processes)
    assert not key_file.parent.exists(), f'{key_file.parent} left after the launch stopped'
    # A clean start: the controller waited for its first inputs (start_timeout) instead of failing safe.
    log = processes.log('launch')
    assert not [line for line in log.splitlines() if 'failsafe' in line and 'start_timeout' in line], log[-3000:]


class StreamRogue(SpunNode):
    """A plain rclpy process's attack on the controller's inputs: while `attacking` is set, each true state
    it sees goes out on measured_state one tick ahead (stamped 2 ms later, tick + 1) with +30 deg of yaw,
    and each genuine reference on reference one tick ahead with +0.5 deg of yaw (within the controller's
    jump check). Keeps the largest |true attitude| per axis while `watching`, and the controller's
    /diagnostics statuses."""

    def __init__(self, domain_id):
        super().__init__(domain_id, 'stream_rogue')
        self.measurements = self.node.create_publisher(AttitudeState, 'measured_state', QoSProfile(depth=10))
        self.references = self.node.create_publisher(AttitudeReference, 'reference', QoSProfile(depth=10))
        self.attacking = threading.Event()
        self.sent = {'measured_state': 0, 'reference': 0}
        self.largest = [0.0, 0.0, 0.0]
        self.watching = False
        self.controller_statuses = []
        self.node.create_subscription(AttitudeState, 'true_state', self._on_state, QoSProfile(depth=100))
        self.node.create_subscription(AttitudeReference, 'reference', self._on_reference, QoSProfile(depth=100))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, QoSProfile(depth=100))
        self.spin_in_thread()

    @staticmethod
    def _ahead(stamp):
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec + 2_000_000
        stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)

    def _on_state(self, msg):
        if self.watching:
            self.largest = [max(a, abs(v)) for a, v in zip(self.largest, msg.eta)]
        if not self.attacking.is_set():
            return
        self._ahead(msg.header.stamp)
        msg.tick += 1
        msg.eta[2] += math.radians(30.0)
        msg.link_id, msg.signature_timestamp, msg.signature = 3, 0, 0
        self.measurements.publish(msg)
        self.sent['measured_state'] += 1

    def _on_reference(self, msg):
        if not self.attacking.is_set() or msg.signature == 0:      # its own fakes come back too
            return
        self._ahead(msg.header.stamp)
        msg.eta_r[2] += math.radians(0.5)
        msg.signature = 0
        self.references.publish(msg)
        self.sent['reference'] += 1

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'rise_controller':
                self.controller_statuses.append((status.level, status.message,
                                                 {kv.key: kv.value for kv in status.values}))


def test_ros2_launch_refuses_fake_measurements_and_references(probe, processes, ros_domain_id, realtime_flight):
    """`ros2 launch` with its default arguments authenticates the controller's inputs: a plain rclpy process
    republishing every true state one tick ahead with +30 deg of yaw on measured_state, and every reference
    one tick ahead with a plausible offset on reference, for 3 s, changes nothing (every true angle stays
    within the reference's amplitude plus 2 deg, as with the rogue command writer); the controller counts
    the refusals and reports them, and the second writer on each stream, as ERROR on /diagnostics."""
    launch = processes.start('launch', ['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py',
                                        *realtime_flight.launch_arguments()])
    rogue = StreamRogue(ros_domain_id)
    try:
        wait_stack_up(probe, processes)
        time.sleep(2.0)                                    # start-up transient
        rogue.watching = True
        rogue.attacking.set()
        time.sleep(3.0)
        rogue.attacking.clear()
        time.sleep(1.5)                                    # the controller's next report (1 Hz)
        rogue.watching = False
    finally:
        rogue.close()
    stop_launch(launch, processes)
    sent = rogue.sent
    assert sent['measured_state'] > 500 and sent['reference'] > 500, sent
    bounds = [math.radians(a + 2.0) for a in (10.0, 15.0, 20.0)]
    assert all(v <= b for v, b in zip(rogue.largest, bounds)), [math.degrees(v) for v in rogue.largest]
    statuses = rogue.controller_statuses

    def most(prefix):      # refusals of every reason (a fake with a timestamp and no signature is 'forged')
        return max((sum(int(v) for k, v in values.items() if k.startswith(prefix)) for _, _, values in statuses),
                   default=0)
    refused = {'measured_state': most('refused measurements: '), 'reference': most('refused references: ')}
    assert all(refused[topic] > 0.5 * sent[topic] for topic in sent), (refused, sent)
    errors = [message for level, message, _ in statuses if level == DiagnosticStatus.ERROR]
    for text in ('measured_state samples refused', 'reference samples refused', '2 writers on measured_state',
                 '2 writers on reference'):
        assert any(text in message for message in errors), (text, errors[-3:])
    assert not any('failsafe' in message for message in errors), errors[-3:]
    print(f'stream rogue beside ros2 launch: {sent} fakes, {refused} refused; largest true angles '
          + ', '.join(f'{math.degrees(v):.2f}' for v in rogue.largest) + ' deg')


# ----- ros2 run -----

def test_ros2_run_each_node(probe, processes, tmp_path):
    """The four executables, each started by `ros2 run` with the lockstep parameter file, form the stack; each
    takes the key made by `./heli keygen` (every stream is authenticated by default)."""
    params_file = str(_config('stack_lockstep.yaml'))
    key_file = tmp_path / 'command.key'
    heli = Path(__file__).resolve().parents[4] / 'heli'
    keygen = subprocess.run([str(heli), 'keygen', str(key_file)], capture_output=True, text=True, timeout=120)
    assert keygen.returncode == 0 and (key_file.stat().st_mode & 0o777) == 0o600, keygen.stderr
    keyed = {exe: ['-p', f'command_key_file:={key_file}'] for _, exe in EXECUTABLES}
    runs = {exe: processes.start(exe, ['ros2', 'run', pkg, exe, '--ros-args', '--params-file', params_file,
                                       *keyed.get(exe, [])])
            for pkg, exe in EXECUTABLES}
    wait_stack_up(probe, processes)
    status, out, err = ros2('node', 'list', '--no-daemon', '--spin-time', '5')
    assert status == 0 and {f'/{n}' for n in NODES} <= set(out.split()), (out, err)
    speed = assert_lockstep_ticks(probe, period_ns=2_000_000)
    print(f'ros2 run x4 (lockstep): every stream at 500 Hz of simulated time; {speed:.2f}x real time')
    for exe, proc in runs.items():
        os.killpg(proc.pid, signal.SIGINT)     # what Ctrl-C in its terminal does: ros2 run and its node
    for exe, proc in runs.items():
        try:
            status = proc.wait(timeout=STOP_WITHIN_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'ros2 run {exe} still running {STOP_WITHIN_S} s after SIGINT') from None
        assert status == 0, f'ros2 run {exe}: exit status {status}\n{processes.log(exe)}'
        assert not _group_members(proc.pid), f'ros2 run {exe}: processes left'
