"""The fault-injection tests' stack: the bag recorder (heli_record), the probe (heli_testing.probe) and the
four node processes (heli_bringup.launcher), with `kill` and `restart` of one node; and the tests' retry
policy (`StackFactory.attempts`, heli_testing.retry_policy): the failures an attempt may end with
(`StallFailure`, `UnservedRestart`, `StuckCleanUp`, `HeldAboveHorizon`) and the evidence each needs to be
flown again.

Imported only by tests (heli_bringup/test/test_fault_injection.py holds the tests and their checks). The
recorder and the probe are the test's observers: the StarvationWatch samples them apart, and their waiting
is never evidence for a failure of the stack.
"""

import os
import signal
import subprocess
import time

from heli_bringup.launcher import EXECUTABLES, executable_path, launch, with_command_key, write_parameter_file
from heli_runtime import timeutil
from heli_runtime.realtime import normal_scheduling, set_process_fifo
from heli_runtime.topics import CONTROLLER_STATE, MEASURED_STATE, SERVO_COMMAND

from heli_testing import verdicts
from heli_testing.host_starvation import Failure, StarvationWatch, blocked, sustained
from heli_testing.probe import Probe, now_ns
from heli_testing.retry_policy import FAIL, decide, decide_starved

NS = timeutil.NS_PER_S
# Separate processes on two cores: an attempt that failed is flown again, 5 s later, up to ATTEMPTS in all,
# when heli_testing.retry_policy allows it.
ATTEMPTS = 3
STARTUP_TIMEOUT_S = 40.0        # launch -> loop running and recorder subscribed (a busy machine: 5-10 s)


class StallFailure(AssertionError):
    """A failed assertion whose event a stall of the host can cause: `failure` (host_starvation.Failure)
    holds its window and the pause that causes it; or give `failure` itself."""

    def __init__(self, what, start_ns=None, end_ns=None, gap_s=None, processes=None, failure=None):
        super().__init__(what)
        self.failure = failure or Failure(what, start_ns, end_ns, gap_s, processes)


class UnservedRestart(AssertionError):
    """A stream between a node restarted after a SIGKILL and a live peer that the transport did not deliver:
    the restarted node never received a stream its live peer publishes (UNSERVED_AFTER_S), or the live
    plant went on applying the dead controller's last command after the restarted one had started
    stepping (the test's commands_undelivered). `evidence`: the stack's own report of it, without which
    the attempt is not flown again (retry_policy kind 'unserved_restart'); every attempt with it fails the
    test."""

    kind = 'unserved_restart'

    def __init__(self, what, evidence):
        super().__init__(what)
        self.evidence = evidence


class StuckCleanUp(AssertionError):
    """A node whose clean-up after SIGINT was stuck (rclpy's destroy_node seen blocked there, in C) and that
    ended itself, status 1 (launcher.stuck_in_clean_up). `evidence`: its own clean-up dump; the attempt is
    flown again with it (retry_policy kind 'stuck_clean_up'), and fails the test when every attempt has
    it."""

    kind = 'stuck_clean_up'

    def __init__(self, what, evidence):
        super().__init__(what)
        self.evidence = evidence


class HeldAboveHorizon(AssertionError):
    """The command a killed controller left the plant holding is so near the trim that the model, integrated
    from the plant's own published state with that command, keeps the helicopter up beyond the test's
    horizon: a flight that waits for the crash cannot judge it within the suite's time. `evidence`: that
    prediction (retry_policy kind 'held_above_horizon'); the last attempt with it is not judged."""

    kind = 'held_above_horizon'

    def __init__(self, what, evidence):
        super().__init__(what)
        self.evidence = evidence


def unserved_restart(probe, name, keys, t_restart):
    """The evidence, or None: every /diagnostics report of the restarted `name` from UNSERVED_AFTER_S after
    `t_restart` on (at least two) says one of `keys` ('age of newest ... (s)') never."""
    for key in keys:
        reports = [r for r in probe.diagnostics(name, since=t_restart + int(UNSERVED_AFTER_S * NS))
                   if key in r.values]
        if len(reports) >= 2 and all(r.values[key] == 'never' for r in reports):
            return (f'{name}, restarted, reports {key!r} never in all {len(reports)} /diagnostics reports from '
                    f'{UNSERVED_AFTER_S:g} s after its restart on')
    return None


def await_restarted_step(probe, n_rise, timeout_s, name, keys, t_restart):
    """Spin until the loop steps again (a rise_state past the first `n_rise`) or the plant crashes; True if
    either happened within `timeout_s`. When neither did, or the plant crashed, and the restarted `name`
    shows the transport's defect (unserved_restart on one of `keys`), raises UnservedRestart."""
    done = probe.spin_until(lambda: len(probe.rise_states) > n_rise or probe.crashed(), timeout_s)
    if not done or probe.crashed():
        unserved = unserved_restart(probe, name, keys, t_restart)
        if unserved:
            raise UnservedRestart(unserved, unserved)
    return done


# A restarted node that never receives from a live writer. In one flight in six here the controller, restarted
# after a SIGKILL, received every measurement but no reference for the 20 s the test waited, while the
# recorder received all 6560 references from the same writer (the controller's /diagnostics: 'age of
# newest reference (s)' never, no refusal); in another, no measurement for the 13 s until the plant,
# holding the trim, crashed, while the recorder received every measurement. Fast DDS has open reports of a
# reader restarted after a SIGKILL that matches but receives nothing over shared memory
# (eProsima/Fast-DDS#5053, #2811). UDP alone avoids
# that path, but a reliable reader then holds every later sample behind a lost datagram until its repair:
# in the one CI run made with it, the noise-kill flight's 0.05 s input_timeout fired again after its
# recovery (a 52 ms gap, no host stall in its window), and the loss test's drop count was off by 0.037.
# So the stack keeps the default transports, and an attempt whose restarted node says, in every
# /diagnostics report from UNSERVED_AFTER_S after its restart on, that it never received a stream its live
# peer publishes is flown again (UnservedRestart), with that evidence printed.
UNSERVED_AFTER_S = 2.0
PACKAGES = {name: (package, executable) for package, executable, name in EXECUTABLES}
PUBLISHES = {'sensor_noise': (MEASURED_STATE,), 'rise_controller': (SERVO_COMMAND, CONTROLLER_STATE)}


class FaultStack:
    """Recorder subprocess, probe and the four node processes; `kill` and `restart` one node. The recorder
    records on SCHED_FIFO `recorder_priority` (0: normal scheduling), like the probe, below the nodes."""

    def __init__(self, params, domain_id, tmp_path, label='stack', recorder_priority=0):
        tmp_path = tmp_path / label
        tmp_path.mkdir()
        self.tmp = tmp_path
        self.env = os.environ.copy()
        assert self.env['ROS_DOMAIN_ID'] == str(domain_id)
        params = with_command_key(params, tmp_path)   # signed commands, as under every launcher
        self.parameter_file = write_parameter_file(params, tmp_path)
        self.params = params
        self.bag_path = tmp_path / 'bag'
        self.recorder_log = open(tmp_path / 'recorder.log', 'w')
        self.recorder = subprocess.Popen(
            [str(executable_path('heli_bags', 'heli_record')), '-o', str(self.bag_path), '--timing', 'realtime'],
            env=self.env, stdout=self.recorder_log, stderr=subprocess.STDOUT, preexec_fn=normal_scheduling)
        self.probe = Probe(domain_id)
        # The nodes start once the recorder subscribes, so that discovery and the matching of its readers
        # are over before the loop flies: once, with the recorder still coming up 1 s into the flight, the
        # measurements paused for 0.25 s (a failsafe in the warm-up) with no process short of CPU.
        node = self.probe.node
        recorder_up = self.probe.spin_until(
            lambda: self.recorder.poll() is not None or node.count_subscribers('/' + CONTROLLER_STATE) >= 2,
            STARTUP_TIMEOUT_S, check_every=0.1)
        assert recorder_up and self.recorder.poll() is None, \
            f'heli_record did not subscribe within {STARTUP_TIMEOUT_S:g} s (exit status {self.recorder.poll()})'
        if recorder_priority:   # started on normal scheduling, it records at the observers' priority once up
            set_process_fifo(self.recorder.pid, recorder_priority)
        self.group = launch(self.parameter_file, env=self.env, log_dir=tmp_path)
        self.killed = set()
        self.restarts = []              # (wall ns, topics the restarted node publishes)
        self.skips = []                 # [topics, from ns, restart ns or None]: the bag check skips these
        self.recorder_code = None
        self.codes = None
        self.started_ns = now_ns()
        self.running = False
        # Run-queue wait of every process of the stack, sampled while the probe spins (host_starvation); the
        # recorder's and the probe's apart: they are the test's observers, never evidence for the stack.
        self.watch = StarvationWatch(self._processes, thread=False, observers=self._observers)
        self.probe.sampler = self.watch.sample_due

    def _processes(self):
        return {name: proc.pid for name, proc, _ in self.group.children}

    def _observers(self):
        return {'heli_record': self.recorder.pid, 'probe (this test)': os.getpid()}

    def wait_running(self, timeout=STARTUP_TIMEOUT_S):
        """Until the loop runs (the plant integrates: its start gate holds the initial state, tick 0, until
        the controller answers it promptly) and the recorder, up before the nodes, still subscribes."""
        node = self.probe.node
        states = self.probe.true_states
        ok = self.probe.spin_until(lambda: self.failed() or self.recorder.poll() is not None or (
            len(self.probe.rise_states) > 10 and states and states[-1].tick >= 1
            and node.count_subscribers('/' + CONTROLLER_STATE) >= 2), timeout, check_every=0.1)
        assert not self.failed(), f'a node exited: {self.failed()}\n{self.log_tails()}'
        assert self.recorder.poll() is None, f'heli_record exited: {self.recorder.returncode}\n{self.log_tails()}'
        if not ok:
            # The start gate opens on realtime_start_answers prompt answers in a row (0.1 s), and imports take
            # a few seconds: failing for the whole timeout needs the host to hold the stack off throughout.
            what = f'no rise_state, no integrating plant or no recorder within {timeout:g} s\n{self.log_tails()}'
            raise StallFailure(what, failure=sustained(what, self.started_ns, now_ns()))
        self.running = True

    def failed(self):
        return [(n, c) for n, c in self.group.poll_failed() if n not in self.killed]

    def kill(self, name):
        proc = next(proc for n, proc, _ in reversed(self.group.children) if n == name)
        t = now_ns()
        proc.kill()
        proc.wait(timeout=5.0)
        self.killed.add(name)
        self.skips.append([PUBLISHES.get(name, ()), t - NS // 10, None])
        return t

    def restart(self, name):
        package, executable = PACKAGES[name]
        argv = [str(executable_path(package, executable)), '--ros-args', '--params-file', str(self.parameter_file)]
        t = now_ns()
        self.group.start(f'{name}_restarted', argv, env=self.env, log_dir=self.tmp)
        self.restarts.append((t, PUBLISHES.get(name, ())))
        open_skip = [k for k in self.skips if k[0] == PUBLISHES.get(name, ()) and k[2] is None]
        if open_skip:
            open_skip[-1][2] = t
        else:
            self.skips.append([PUBLISHES.get(name, ()), t, t])
        return t

    def stop_recorder(self, timeout=10.0):
        self.recorder.send_signal(signal.SIGINT)
        try:
            self.recorder_code = self.recorder.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.recorder.kill()
            self.recorder_code = self.recorder.wait()
        self.recorder_log.close()
        return self.recorder_code

    def close(self):
        if self.codes is None:
            self.watch.stop()
            if self.recorder_code is None:
                self.stop_recorder()
            self.codes = self.group.stop(grace=3.0)
            self.probe.close()
        return self.codes

    def log_tails(self, lines=8):
        out = []
        for path in sorted(self.tmp.glob('*.log')):
            out.append(f'--- {path.name}\n' + '\n'.join(path.read_text(errors='replace').splitlines()[-lines:]))
        return '\n'.join(out)


class StackFactory:
    """make_stack(params, label): a FaultStack of this test; `attempts(body)` runs the test body again
    when, and only when, a failed attempt carries the evidence its kind needs (heli_testing.retry_policy:
    starvation of the stack or the host in the failure's window, or the stack's own report of an unserved
    restart or a stuck clean-up)."""

    def __init__(self, domain_id, tmp_path, realtime_flight):
        self.domain_id, self.tmp_path = domain_id, tmp_path
        self.realtime_flight = realtime_flight      # SCHED_FIFO for the nodes and the probe (conftest.py)
        self.stacks = []
        self.attempt = 1

    def __call__(self, params, label='stack'):
        params = self.realtime_flight.parameters(params)
        stack = FaultStack(params, self.domain_id, self.tmp_path, f'{label}_attempt{self.attempt}',
                           self.realtime_flight.observer_priority)
        self.stacks.append(stack)
        return stack

    def close(self):
        for stack in self.stacks:
            stack.close()

    def attempts(self, body):
        """Run `body()` up to ATTEMPTS times: again only when heli_testing.retry_policy allows it (evidence of
        the failure's kind), every retry and a test not judged recorded (heli_testing.verdicts)."""
        verdicts.flying()
        for self.attempt in range(1, ATTEMPTS + 1):
            first = len(self.stacks)
            try:
                with self.realtime_flight.observer():
                    return body()
            except (UnservedRestart, StuckCleanUp, HeldAboveHorizon) as exc:
                cause = exc
                for stack in self.stacks[first:]:
                    stack.close()
                decision = decide(exc.kind, exc.evidence, self.attempt, ATTEMPTS, str(exc))
            except StallFailure as exc:
                cause = exc
                mine = self.stacks[first:]
                for stack in mine:
                    stack.close()
                samples = [s for stack in mine for s in stack.watch.samples]
                steal = [s for stack in mine for s in stack.watch.steal_samples]
                decision = decide_starved([exc.failure], samples, steal, self.attempt, ATTEMPTS)
                if decision.outcome == FAIL:
                    # A pause while the node's main thread slept in the kernel (not starved, not working): a
                    # block inside the process (seen after a participant joined), which no evidence of the
                    # host explains: named in the failure.
                    held = blocked(samples, exc.failure.start_ns, exc.failure.end_ns, exc.failure.processes)
                    if held:
                        decision = decision._replace(text=f'{decision.text}\n(blocked, not starved: {held})')
            verdicts.apply(decision, cause)
            time.sleep(5.0)
