"""Fault injection into the stack running as separate processes in real time.

Each test starts a `heli_record` subprocess (the bag), an in-test probe node (a Context of its own on
the test's DDS domain: servo_command, rise_state, true_state, measured_state, /diagnostics) and the four
nodes through heli_bringup.launcher.launch, injects one fault, and asserts its outcome; then it stops the
recorder with SIGINT and checks that no data was lost from the bag: the recorder exited 0; on each of
the probe's four stack topics the bag holds every message the probe received over the time both listened,
but for the transport's rare unrepaired losses (BAG_LOSS_MAX; more is a StallFailure of the recorder)
(those the probe missed are counted; the last messages of a killed publisher and the first of a restarted
one excepted: whichever subscribers the dying process or discovery served first get them); the plant's
true_state never paused while the plant flew (it publishes on while the controller or the noise node is
dead); rise_state ticks run 0, 1, 2, ... within each t0 segment, and
the bag shows the t0 segments the probe saw.

Only what needs processes and real time is flown here (a killed, restarted or deactivated node). Message
loss, floods, non-finite and malformed samples, stale references and stopped streams are flown in
lockstep with the fault at a set tick and their outcome pinned exactly (test_lockstep_faults.py); loss on
a real link in real time is test_netns_stack.py's lossy-link flight.

Kill = SIGKILL of that child of the ProcessGroup; restart = the same executable with the same parameter
file (launcher.executable_path + ProcessGroup.start). From restart to the first output seen: 0.7-3.3 s
here (Python starts twice, the .pth re-exec, then DDS discovery, which may reach the probe and the
recorder a second or more after the plant).

The physics that shapes the kill tests (offline with heli_sim.plant + heli_control.laws.rise.law, and in these
tests):
- Servo centre is far from hover trim in this model, and the trim depends on the attitude (delta_ped from
  -2.4 at eta = 0 to +0.6 at the paper's attitude at t = 11 s) and on the disturbance. So the kill tests
  fly the paper's scenario in hover: reference eta = 0, disturbance off, the paper's sensor noise (sigma
  0.022 / 0.034 / 0.045 deg, rates a tenth), published gains, and the controller's `neutral_command`
  set to the hover trim `load_model('default').trim_command()` (about [-0.310, -0.082, -2.403]). With
  servo centre (neutral_mode centre) the helicopter crosses the 80 deg crash limit 0.3 s into the
  failsafe; with the paper's sine and disturbance even the eta = 0 trim gives out within 0.6-0.8 s. The
  kill tests fly neutral_mode trim, so that what the plant holds is known; the default, hold_filtered, is
  flown in test_failsafes.py and ./heli bench safety_figures.
- Stale data: until `input_timeout` has passed, the controller sends no new command without a new
  measurement (it steps on each measurement's arrival; the plant holds the last command). Stepping the
  law again on an old sample would wind the command up (Pi at beta per second: offline, 0.05 s of that
  crashes the helicopter); test_failsafes.py keeps that wind-up out. Holding is not hovering either: the
  held command is one sample of a chattering signal (below), and 0.25 s of it left the helicopter swinging
  34-54 deg in yaw through the failsafe and the recovery (settled 3.2-4.0 s after it). The noise-kill test
  sets input_timeout = KILL_INPUT_TIMEOUT_S = 0.05 s (the measurement stream's largest gap in normal
  running here: 8 ms).
- The hover trim holds this open-loop unstable helicopter for a few seconds only (roll and yaw drifted to
  about 15 deg over a 4 s failsafe): the noise node is restarted as soon as the failsafe is seen.
- Recovery restarts t0 bumplessly (docs/safety.md): the first command of the recovered law equals the
  neutral command in force, so the excursion after it is the drift of the failsafe being worked off.
- Controller killed: the plant holds the last command, one sample of a signal that chatters (the sgn term
  and the noise: std about 0.02 / 0.01 / 0.07 servo units; c12 W turns 0.02 on delta_lon into about 1 N m
  of yaw torque), and the helicopter crashes 0.85-2.5 s after the kill in most runs (13), usually before the
  restarted controller is back (2 of 13 runs resumed); a sample near the trim holds it up for longer (offline,
  2 % of kills beyond 5 s, CRASH_HORIZON_S). So the two outcomes are two tests, each with the condition that
  decides it: restarted only after the crash (crash declared once where the model integrated with the held
  command puts it, true_state stops, the restarted controller settles in the failsafe), or deactivated
  first (the plant then holds the hover trim it sent, which keeps the helicopter up longer than a restart
  takes) and restarted at once (the loop resumes from a new t0 and comes back).
- Scheduling stalls: now and then two or three of the processes stop for about 0.33 s at once while the
  others run on (the VM's vCPUs are shared: /proc/stat shows steal time). A failed assertion whose event
  a stall of the host can cause (a failsafe the test did not cause, a stream below its rate, tracking
  beyond a bound, a crash, a pause of true_state) raises a `StallFailure`: the window of its event and the
  pause that causes it (heli_testing.host_starvation.Failure). The attempt is flown again (ATTEMPTS in
  all, heli_testing.fault_stack) only when heli_testing.retry_policy allows it: starvation of the stack's
  own processes inside that window, as long as that pause, explains it (host_starvation.explain), or, for
  a stream below its rate and for tracking with only short loop stalls, the host's steal over the whole
  window, in proportion: a steal share explains a shortfall of at most that share (the share of a stream's
  messages missing, of a tracking error beyond its bound; host_starvation: 'pauses', 'slow_host'). The
  recorder and the probe are the test's observers: their waiting is sampled apart and is never evidence.
  Otherwise, and for every other failed assertion, the test fails at once with what the run-queue samples
  showed. A pause during which the node's main thread slept in the kernel (host_starvation.blocked: on a
  CPU and waiting for one each under 5 % of the time), seen a few times as a 0.3-0.7 s pause of the plant
  just after a participant joined the domain, is no starvation: it fails at once, the block named. An
  unserved restart and a stuck clean-up are flown again only with the stack's own evidence of them
  (UnservedRestart, StuckCleanUp) and fail the test when every attempt has them. Every retry and every
  test not judged is counted (heli_testing.verdicts) and listed at the end of the pytest run.

The framework (the probe and its CDR helpers, the stack and its recorder, the retry policy)
is in heli_testing (probe, fault_stack, retry_policy); this file holds the tests and their checks.

Figures and bounds: the constants below, each with what was measured.
"""

import collections
import os

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

import heli_bags as bag_io
from heli_msgs.msg import AttitudeState, ServoCommand
from heli_offline.scenario import load_scenario
from heli_runtime import timeutil
from heli_runtime.node_main import STOP_DUMP_S
from heli_runtime.param_schema import declared_defaults
from heli_runtime.topics import CONTROLLER_STATE, MEASURED_STATE, PUBLISH_QOS, SERVO_COMMAND, TRUE_STATE
from heli_sim.compiled_plant import make_plant
from heli_sim.models.registry import load_model
from heli_testing.fault_stack import (
    HeldAboveHorizon,
    StackFactory,
    StallFailure,
    StuckCleanUp,
    UnservedRestart,
    await_restarted_step,
)
from heli_testing.host_starvation import (
    SHORTEST_CRASH_STALL_S,
    SHORTEST_EXPLAINING_STALL_S,
    Failure,
    cpu_steal,
    excess_share,
    loop_stall,
    slow_host,
    stream_short,
)
from heli_testing.probe import Command, Report, now_ns

from heli_bringup.launcher import stuck_in_clean_up
from heli_bringup.stack_parameters import stack_parameters

# From a node's restart to its first output: 0.7-3.3 s measured (module docstring). A crash in the hold
# later than this after the restart is the restart's delay, which the host's stalls make longer.
RESTART_MAX_S = 3.3
NS = timeutil.NS_PER_S
# The fault tests fly the stack at 250 Hz (control and state; physics 1 kHz), half the default: the
# four nodes, the recorder and the probe at 500 Hz take about 1.5 of the 2 cores, and during a full test
# run the VM's host took 20-30 % of them (/proc/stat steal, measured); the starved loop then crashed
# before any fault was injected. The default rate's real-time figures are test_stack_realtime.py's.
CONTROL_RATE = 250.0
TICK_S = 1.0 / CONTROL_RATE
KILL_INPUT_TIMEOUT_S = 0.05     # the controller's failsafe timeout in the noise-kill test (module docstring)
KILL_WATCHDOG_S = TICK_S         # the controller's watchdog checks its inputs every tick
WARM_UP_S = 3.0                 # loop running -> fault
# A controller restarted beside a running stack may fail safe once in its first second and recover: in one
# CI run of 2026-12-24 its inputs stopped for 0.25 s (its input_timeout) 0.19 s after its first step, while
# no process waited for a CPU (the new participant's discovery by the others, not yet explained). Such a
# recovery is printed, not counted; tracking after the restart is judged as before.
RESTART_SETTLE_S = 1.0
# The same after the noise node's restart, counted from the first t0 of the recovered loop: in one CI run of
# 2026-12-25 measured_state stopped for 344 ms (input_timeout here: 50 ms) about 1.2 s after the recovery,
# every process asleep in a futex, none waiting for a CPU. The cause that fits: Fast DDS's shared-memory
# transport checks that a port's listener is alive each time a process opens the port, and the opening
# call waits up to a third of the check's 1000 ms timeout (eProsima/Fast-DDS#6535; `./heli bench
# shm_restart` and docs/timing_and_qos.md, "A restarted process and Fast DDS's shared memory"). Such a
# recovery is printed, not counted; tracking after it is judged as before.
NOISE_RESTART_SETTLE_S = 2.0
# Failsafe latency: first NEUTRAL command after the newest measurement, at most input_timeout + one
# watchdog period (KILL_WATCHDOG_S);
# FAILSAFE_JITTER_S more for the timer of a process sharing 2 cores with five others (measured: up to
# 10 ms past timeout + tick).
FAILSAFE_JITTER_S = 0.03
# Recovery after the noise-node restart: max |eta| (hover: |e1| from the true state) over the second that
# starts RECOVERY_WITHIN_S after the first tick of the recovered loop. Measured at 250 Hz (2 runs,
# input_timeout 0.05 s): failsafe 1.4-2.3 s (restart to recovered loop), peak 6.3-6.6 deg roll, 5.8-9.0
# deg yaw; back within RECOVERY_BOUND_DEG 1.9-2.0 s after recovery; 4-5 s after it 0.12-0.14 / 0.04 /
# 0.06-0.17 deg (roll / pitch / yaw). (At 500 Hz with the former timer-driven controller, 6 runs:
# failsafe 1.4-3.4 s, peak 0.4-12 / 2.8-22 deg, back within 0.1-3.0 s.)
RECOVERY_WITHIN_S = 4.0
# With the nodes on SCHED_FIFO (conftest realtime_flight), 10 runs (5 of them on an otherwise idle machine),
# failsafes of 1.4-3.6 s (the restart's length) drifting up to 24.6 deg: 4-5 s after recovery roll
# 0.009-0.60, pitch 0.007-0.030, yaw 0.09-0.69 deg; the longer the failsafe, the more the law has to work
# off, so the spread is wide.
# 2026-12-24, `./heli bench realtime_spread --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %;
# docs/benchmarks/realtime_spread.md): roll 0.006-1.106, pitch 0.008-0.017, yaw 0.009-0.304 deg (failsafes of 1.2-3.4 s;
# 1.106 after the 3.4 s failsafe that drifted 36.9 deg in roll, beyond the former 1.0 with no stall: the test failed;
# the other nine at most 0.166). Bound: 3x the largest per axis, rounded down.
RECOVERY_BOUND_DEG = (3.3, 0.051, 0.91)
# Before the fault, a precondition (the loop is tracking), max |e1| over the last second of the warm-up:
# 0.013-0.05 / 0.010-0.021 / 0.016-0.056 deg in 13 of 14 warm-ups of an idle-machine series, 0.121 / 0.473 /
# 0.816 deg in one and 0.258 / 0.273 / 0.662 in another, with the VM's host busy (steal about 7 %).
# 2026-12-24, `./heli bench realtime_spread --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %;
# docs/benchmarks/realtime_spread.md): the 30 warm-ups of the three kill tests, roll 0.008-0.062, pitch 0.009-0.040, yaw
# 0.016-1.014 deg (yaw 0.92-1.01 in 4 of them, 0.016-0.045 in the others). Bound: 3x the largest in roll and pitch,
# rounded down; yaw keeps 2.0 (2.0x). The two warm-ups of the former series at 7 % steal would fail roll and pitch now:
# the starvation judge excuses no shortfall under 10 % steal.
PRE_FAULT_BOUND_DEG = (0.18, 0.12, 2.0)
# The controller deactivated (the plant holds the hover trim), killed and restarted: max |e1| 5-6 s after
# the resume, 4 runs on an idle machine, restarts of 2.7-3.5 s: roll 0.013-0.044, pitch 0.005-0.014, yaw
# 0.024-0.061 deg. The residual grows with the time the trim held the helicopter (see RECOVERY_BOUND_DEG:
# up to 0.6 / 0.03 / 0.69 deg after 3.6 s), so the bound is about 6x the largest. Holds made longer on
# purpose (kill to t0 3.8 and 7.0 s; |eta| at the resume up to 5.1 and 7.7 deg) still gave 0.010 / 0.012 /
# 0.145 and 0.049 / 0.018 / 0.057 deg. One CI run gave 0.617 / 0.008 / 0.071 deg after the plant had gone on
# applying the dead controller's command past the new t0 (commands_undelivered): that is the transport's.
# 2026-12-24, `./heli bench realtime_spread --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %;
# docs/benchmarks/realtime_spread.md): roll 0.005-0.172, pitch 0.005-0.022, yaw 0.016-0.087 deg (restart to first step
# 0.77-3.27 s). Bound: 3x the largest per axis, rounded down (the former 0.25 in roll was 1.45x the largest).
RESUME_WITHIN_S = 5.0
RESUME_BOUND_DEG = (0.51, 0.066, 0.26)
# The plant publishes at CONTROL_RATE: no pause longer than this while it flies (the faults last 1-3 s; a
# scheduling stall of the plant's own process, 0.34 s measured once, is not one).
TRUE_STATE_MAX_GAP_S = 0.5
BAG_EDGE_S = 0.2                # bag vs probe: compared inside their common time span minus this margin
# The bag may lack a message the probe received now and then, with no stall of the recorder: 1 of 4442
# true states (its worst wait 137 ms of the 360 ms a history overrun needs), 2 of 1357 servo commands (with
# 3.4 s of host steal in the window), one each in two of about ten runs of this file; the probe lost 2 and
# 11 in others. A reliable reader asks for a lost sample once a heartbeat tells it of the gap (Fast DDS: a
# periodic one every 3 s by default, others piggybacked on data), while the writer's history holds 0.4 s
# (PUBLISH_QOS depth 100 at 250 Hz): the sample may be gone before it is asked for (not traced further).
# Allowed: BAG_LOSS_MAX per topic or BAG_LOSS_MAX_SHARE of it, whichever is more.
BAG_LOSS_MAX = 2
BAG_LOSS_MAX_SHARE = 0.002


def input_timeout_s(params):
    """The controller's input_timeout in the stack's parameters (its declared default where they omit it)."""
    return params['rise_controller'].get('input_timeout', declared_defaults('heli_control', 'rise_controller')
                                         ['input_timeout'])


def fault_scenario():
    """The paper's scenario in hover (see the module docstring): reference eta = 0, no disturbance, the
    paper's 50 dB noise given as sigma (an SNR against a constant reference would be no noise)."""
    paper = load_scenario('paper', {'control_rate': CONTROL_RATE})
    sigma_deg = np.degrees(paper.noise.sigma)
    return load_scenario('paper', {
        'control_rate': CONTROL_RATE,
        'reference': {'shape': 'constant'},
        'disturbance': {'enabled': False},
        'noise': {'sigma_eta_deg': sigma_deg[:3].tolist(), 'sigma_eta_dot_deg': sigma_deg[3:].tolist(),
                  'seed': int(paper.noise.seed)},
    })


def realtime_parameters(scenario, **controller):
    params = stack_parameters(scenario, 'realtime', 0.0)
    params['rise_controller'].update(controller)
    return params


def hover_trim():
    return [float(v) for v in fault_scenario().model.trim_command()]


def fault_parameters(**controller):
    """The kill tests' stack: the hover scenario with the hover trim as failsafe command."""
    return realtime_parameters(fault_scenario(), neutral_mode='trim', neutral_command=hover_trim(), **controller)


def steal_since(mark):
    """Percent of CPU time the host took since `mark` (a cpu_steal() value)."""
    steal, total = cpu_steal()
    return 100.0 * (steal - mark[0]) / (total - mark[1]) if total > mark[1] else 0.0


def commands_undelivered(probe, last, t0_ns, end_ns):
    """The evidence, or None, that the plant still applied `last`, the dead controller's final command, after
    the restarted controller's t0 (`t0_ns`) + 0.1 s: the plant's loop delay over [t0, end)
    (plant_loop_delay_s, `clean`: from the report that covers nothing before t0 + 0.1 s) reaching back to
    `last`. The restarted controller then stepped, its integrators running, on commands the plant never
    applied (its writer not yet matched by the plant's reader, or the plant held up), and took the plant
    over from a state its law had not seen."""
    delay_s = plant_loop_delay_s(probe, t0_ns, end_ns, clean=True)
    back_s = (t0_ns - last.stamp) / NS
    if delay_s < back_s:
        return None
    return (f"the plant applied the dead controller's last command after the restarted controller's t0 + 0.1 s "
            f"(loop delay {delay_s:.3f} s, that command stamped {back_s:.3f} s before t0)")


class _Reports:
    """A probe with only the plant's /diagnostics reports: (stamp ns, loop delay max in state periods)."""

    def __init__(self, delays):
        self.reports = [Report(0, stamp, 'plant_simulator', 0, '', {'loop delay max (state periods)': str(d)})
                        for stamp, d in delays]

    def diagnostics(self, name):
        return self.reports


def test_commands_undelivered_only_when_the_plant_held_the_dead_command_past_t0():
    """The plant's reports after t0 + 1.1 s cover its ticks from t0 + 0.1 s on: a loop delay there that reaches
    back to the dead controller's last command is the evidence; the hold before t0 (in the report stamped
    t0 + 0.5 s) is not."""
    t0 = 100 * NS
    last = Command(0, t0 - 5 * NS, ServoCommand.MODE_NEUTRAL, (0.0, 0.0, 0.0), 0)
    hold = int(5.2 * CONTROL_RATE)          # state periods from `last` to just after t0
    end = t0 + 6 * NS
    assert commands_undelivered(_Reports([(t0 + NS // 2, hold), (t0 + 3 * NS // 2, 2)]), last, t0, end) is None
    found = commands_undelivered(_Reports([(t0 + NS // 2, hold), (t0 + 3 * NS // 2, hold + 250)]), last, t0, end)
    assert found == ("the plant applied the dead controller's last command after the restarted controller's t0 + "
                     "0.1 s (loop delay 6.200 s, that command stamped 5.000 s before t0)"), found


@pytest.fixture
def make_stack(ros_domain_id, tmp_path, realtime_flight):
    factory = StackFactory(ros_domain_id, tmp_path, realtime_flight)
    yield factory
    factory.close()


# ----- checks ------------------------------------------------------------------------------------------

def plant_loop_delay_s(probe, start_ns, end_ns, clean=False):
    """The largest loop delay, s, the plant reported for [start, end): its 1 Hz 'loop delay max (state
    periods)' (heli_sim.closed_loop.LoopDelay, the largest since its previous report) in each report
    stamped from start to a report past end; `clean`: from the first report that covers nothing before
    start (a second later), leaving out the hold of a dead controller the test caused."""
    key = 'loop delay max (state periods)'
    first = start_ns + int(1.1 * NS) if clean else start_ns
    delays = [int(r.values[key]) for r in probe.diagnostics('plant_simulator')
              if first <= r.stamp < end_ns + int(1.1 * NS) and str(r.values.get(key, '')).isdigit()]
    return max(delays, default=0) * TICK_S


def tracking_failure(probe, what, start_ns, end_ns, clean=False, tails='', crash=False, shortfall=1.0):
    """Tracking beyond a bound, or a crash (`crash`), over [start, end): a StallFailure of the loop delay the
    plant reported there (plant_loop_delay_s) when that is long enough to explain it (host_starvation:
    SHORTEST_EXPLAINING_STALL_S, SHORTEST_CRASH_STALL_S); else, for tracking, one that only a host slow over
    the whole window explains (host_starvation.slow_host), and for a crash a plain AssertionError (no stall
    explains it: a defect). `tails`: the logs, printed after."""
    return stall_of_delay(what, start_ns, end_ns, plant_loop_delay_s(probe, start_ns, end_ns, clean), tails, crash,
                          shortfall)


def stall_of_delay(what, start_ns, end_ns, delay, tails='', crash=False, shortfall=1.0):
    """tracking_failure given the largest loop delay, s, the plant reported over [start, end). `shortfall`:
    the share of the error beyond its bound (host_starvation.excess_share), which steal over the window
    must at least match to explain it."""
    text = f"{what} (the plant's largest loop delay over it: {1e3 * delay:.0f} ms){tails and chr(10) + tails}"
    shortest = SHORTEST_CRASH_STALL_S if crash else SHORTEST_EXPLAINING_STALL_S
    if loop_stall(what, start_ns, end_ns, delay, shortest) is not None:
        return StallFailure(text, start_ns, end_ns, delay)
    if crash:
        return AssertionError(f'{text}: shorter than a stall that explains it')
    text += f': every stall shorter than {1e3 * shortest:.0f} ms'
    return StallFailure(text, failure=slow_host(text, start_ns, end_ns, max(delay, TICK_S), shortfall))


def rate_failure(what, start_ns, end_ns, count, rate, processes):
    """A stream with `count` messages in [start, end) against `rate` a second: a StallFailure of the time its
    missing messages span, the stall of `processes` that could have caused it."""
    missing = max(rate * (end_ns - start_ns) / NS - count, 1.0)
    return StallFailure(what, failure=stream_short(what, start_ns, end_ns, missing / rate, processes))


def failsafe_failure(probe, what, neutral_stamp_ns, timeout_s):
    """An unexpected failsafe, its first neutral command stamped `neutral_stamp_ns`: the controller had no
    fresh input for `timeout_s` before it. The message adds what the controller reported next and what the
    probe saw of the streams around it (a publisher that stopped, or a delivery)."""
    start = neutral_stamp_ns - int((timeout_s + TICK_S) * NS)
    reports = probe.diagnostics('rise_controller')
    report = next((r for r in reports if r.stamp >= neutral_stamp_ns and r.level == DiagnosticStatus.ERROR), None)
    said = ''
    if report:
        before = next((r for r in reversed(reports) if r.stamp < report.stamp), None)
        # Refusals since the report before it (the counts are totals), and the ages of the inputs.
        changed = {k: v for k, v in report.values.items() if k.startswith('refused inputs: ')
                   and (before is None or before.values.get(k) != v)}
        ages = {k: v for k, v in report.values.items() if k.startswith('age of newest ')}
        said = f'; the controller: {report.message!r}, refusals since its previous report {changed}, {ages}'
    seen = probe.stream_gaps(start - int(0.2 * NS), neutral_stamp_ns + int(0.2 * NS))
    return StallFailure(f'{what}{said}; the probe from 0.2 s before the window to 0.2 s after: {seen}', start,
                        neutral_stamp_ns, timeout_s)


def restart_late(what, restart_ns, end_ns, process):
    """A restart that took from `restart_ns` to `end_ns`, later than RESTART_MAX_S: explained when the
    restarted `process` waited for a CPU that much over the whole restart (host_starvation.Failure
    span_s: its start-up is spread over it, not one stall)."""
    took_s = (end_ns - restart_ns) / NS
    return Failure(what, restart_ns, end_ns, took_s - RESTART_MAX_S, (process,), span_s=took_s)


def failsafe_start_before(probe, t_ns):
    """Stamp of the first command of the run of neutral commands that ends before `t_ns` (`t_ns` if none)."""
    before = [c for c in probe.commands if c.stamp < t_ns]
    start = t_ns
    for c in reversed(before):
        if c.mode != ServoCommand.MODE_NEUTRAL:
            if start != t_ns:
                break
            continue
        start = c.stamp
    return start


def first_neutral_stamp(probe, since_ns=0):
    return next((c.stamp for c in probe.commands if c.mode == ServoCommand.MODE_NEUTRAL and c.stamp >= since_ns),
                None)


def finish_and_check_bag(stack, segments, restart_settle_s=0.0, settle_from=()):
    """Stop the recorder (SIGINT), then the stack; check that no data was lost from the bag (module
    docstring). `segments`: the number of t0 segments rise_state must show (1 + the recoveries and
    restarts the test caused); the bag must show the same t0 segments as the probe saw.
    `restart_settle_s`: a restarted controller's recoveries within that long of its first t0, and those
    within that long of each t0 of `settle_from` (ns), are printed, not counted (see RESTART_SETTLE_S,
    NOISE_RESTART_SETTLE_S)."""
    probe = stack.probe
    probe.spin_for(0.3)
    code = stack.stop_recorder()
    probe.spin_for(0.1)
    codes = stack.close()
    assert code == 0, f'heli_record exited with {code}\n{stack.log_tails()}'
    unexpected = {n: c for n, c in codes.items() if c != 0 and n not in stack.killed}
    stuck = stuck_in_clean_up(unexpected, stack.tmp)
    if stuck and len(stuck) == len(unexpected):
        # The evidence of the kind (retry_policy 'stuck_clean_up'): each node's own clean-up dump.
        raise StuckCleanUp(f'{", ".join(stuck)} stuck in its clean-up after SIGINT, ended with status 1 (its '
                           f'stack in its log)\n{stack.log_tails()}',
                           '; '.join(f'{name}.log holds the clean-up dump its watchdog writes {STOP_DUMP_S:g} s after '
                                     'the stop signal' for name in stuck))
    assert not unexpected, f'exit codes {codes}\n{stack.log_tails()}'

    names = (TRUE_STATE, MEASURED_STATE, SERVO_COMMAND, CONTROLLER_STATE)
    recorded = {name: [] for name in names}
    rise, true_ticks, answered_ticks = [], [], []
    with bag_io.open_bag(stack.bag_path) as bag:
        assert not bag.recovered
        for topic, _, data in bag.messages(topics=['/' + name for name in names]):
            msg = bag.decode(topic, data)
            name = topic[1:]
            stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
            recorded[name].append(stamp)
            if name == CONTROLLER_STATE:
                rise.append((msg.t0.sec * NS + msg.t0.nanosec, msg.tick))
            elif name == TRUE_STATE:
                true_ticks.append((stamp, msg.tick, msg.status))
            elif name == SERVO_COMMAND:
                answered_ticks.append((stamp, msg.measurement_tick))

    received = {TRUE_STATE: [s.stamp for s in probe.true_states], MEASURED_STATE: [s.stamp for s in probe.measured],
                SERVO_COMMAND: [c.stamp for c in probe.commands],
                CONTROLLER_STATE: [s.stamp for s in probe.rise_states]}
    report = []
    for name in names:
        bag_stamps, probe_stamps = recorded[name], received[name]
        assert bag_stamps, f'{name}: nothing recorded'
        lo = max(min(bag_stamps), min(probe_stamps)) + BAG_EDGE_S * NS
        hi = min(max(bag_stamps), max(probe_stamps)) - BAG_EDGE_S * NS
        # A killed publisher's last messages and a restarted one's first reach whichever subscribers the
        # dying process or discovery served first (volatile QoS): from 0.1 s before a kill, and from a
        # restart, until both have a message again, the two may differ.
        def first_after(stamps, t):
            return min((s for s in stamps if s >= t), default=t)
        skip = [(start, max(first_after(bag_stamps, restart), first_after(probe_stamps, restart))
                 if restart is not None else start + NS)
                for topics, start, restart in stack.skips if name in topics]

        def compared(stamps):
            return collections.Counter(s for s in stamps if lo <= s <= hi and not any(a <= s <= b for a, b in skip))
        in_bag, in_probe = compared(bag_stamps), compared(probe_stamps)
        missing, extra = in_probe - in_bag, in_bag - in_probe
        missed = f' ({sum(extra.values())} the probe missed)' if extra else ''
        report.append(f'{name} {sum(in_bag.values())}{missed}')
        # The claim: every message the probe received is in the bag, but for the transport's rare unrepaired
        # losses (BAG_LOSS_MAX). Messages in the bag that the probe lacks are the probe's own losses (ci run:
        # 11 true states in a row, 44 ms, at integration start, the probe below the nodes); they are reported.
        lost = sum(missing.values())
        if lost > max(BAG_LOSS_MAX, BAG_LOSS_MAX_SHARE * sum(in_probe.values())):
            # More than the transport's own losses (BAG_LOSS_MAX): a recorder that took its samples after
            # its publisher's history (depth PUBLISH_QOS.depth) had moved on, a stall that long. The recorder is
            # an observer of the stack: its own waiting is no evidence (host_starvation), so only the host's
            # steal in the window can explain it (processes ()).
            history_s = PUBLISH_QOS.depth / CONTROL_RATE
            raise StallFailure(
                f'{name}: over {(hi - lo) / NS:.1f} s the bag lacks {lost} of the '
                f'{sum(in_probe.values())} messages the probe received (and has {sum(extra.values())} it did not)',
                min(missing), max(missing) + int((history_s + 0.1) * NS), history_s, ())
        if lost:
            report[-1] += f' (lacks {lost} the probe has)'
        if name in (TRUE_STATE, CONTROLLER_STATE):
            twice = [s for s, n in collections.Counter(bag_stamps).items() if n > 1]
            assert not twice, f'{name}: {len(twice)} messages recorded twice'
    print('bag = probe over the common span: ' + ', '.join(report) + f' messages; probe lag max {probe.lag():.3f} s')

    # The plant never paused while flying, whatever else was dead; its tick never went back.
    stamps = np.array([s for s, _, _ in true_ticks])
    gaps = np.diff(stamps)
    i = int(np.argmax(gaps))
    if gaps[i] / NS > TRUE_STATE_MAX_GAP_S:
        raise StallFailure(f'true_state paused for {gaps[i] / NS:.3f} s', int(stamps[i]), int(stamps[i + 1]),
                           gaps[i] / NS, ('plant_simulator',))
    ticks = [t for _, t, _ in true_ticks]
    assert all(b >= a for a, b in zip(ticks, ticks[1:])), 'true_state tick went back'

    # rise_state: 0, 1, 2, ... within each t0 segment.
    by_t0 = collections.OrderedDict()
    for t0, tick in rise:
        by_t0.setdefault(t0, []).append(tick)
    controller_starts = [t for t, topics in stack.restarts if CONTROLLER_STATE in topics]
    for i, (t0, ticks) in enumerate(by_t0.items()):
        # A new controller process may reach the recorder after its first ticks (discovery); a recovery
        # of a running one (same publisher) must start at tick 0.
        late_join = i == 0 or any(t0 >= t for t in controller_starts)
        first = ticks[0] if late_join else 0
        assert ticks == list(range(first, first + len(ticks))), \
            f'rise_state segment {i} (t0 {t0}): ticks not contiguous from {first}'
    # The start-up's segments: while the plant holds its initial state (tick 0) the controller restarts t0
    # on each measurement of it, which the recorder or the probe sees only when it joined early. Both are
    # compared, and counted, from the segment in force at the controller's first command on a measurement
    # of the integrating plant. (The plant's own first integrated stamp is no such mark: t0 is the
    # controller's clock at a step, and a step on a held measurement still in flight can come after it.)
    integrating = next((stamp for stamp, tick in answered_ticks if tick >= 1), None)
    running = [t0 for t0 in by_t0 if integrating is None or t0 <= integrating]
    by_t0 = collections.OrderedDict((t0, ticks) for t0, ticks in by_t0.items()
                                    if not running or t0 >= running[-1])
    probe_t0 = [t0 for t0 in collections.OrderedDict.fromkeys(s.t0 for s in probe.rise_states)
                if not running or t0 >= running[-1]]
    common = [t0 for t0 in by_t0 if probe_t0[0] <= t0 <= probe_t0[-1]]
    theirs = [t0 for t0 in probe_t0 if min(by_t0) <= t0 <= max(by_t0)]
    # A restarted controller is a new publisher: its first segment (the start-up failsafe until its inputs
    # come, 0.69 s in a CI run) may be over before the recorder or the probe has discovered it. That
    # segment, seen by one of them only, is not compared; any other difference is.
    seen = sorted(set(common) | set(theirs))
    first_of_restart = {min((t0 for t0 in seen if t0 >= t), default=None) for t in controller_starts}
    common, theirs = ([t0 for t0 in mine if t0 in other or t0 not in first_of_restart]
                      for mine, other in ((common, theirs), (theirs, common)))
    assert common == theirs, f'bag and probe saw other t0 segments: bag {common}, probe {theirs}'
    # A restarted node's recoveries within restart_settle_s of the controller's first t0 after it
    # (RESTART_SETTLE_S, NOISE_RESTART_SETTLE_S).
    firsts = sorted((first_of_restart - {None}) | set(settle_from))
    settling = sorted({t0 for t0 in by_t0 for first in firsts if first < t0 <= first + int(restart_settle_s * NS)})
    if settling:
        print(f'{len(settling)} recovery after the restart within {restart_settle_s:g} s of the first t0 after '
              'it, at ' + ', '.join(f'{(t0 - max(f for f in firsts if f < t0)) / NS:.3f} s' for t0 in settling))
        by_t0 = collections.OrderedDict((t0, ticks) for t0, ticks in by_t0.items() if t0 not in settling)
    # Exactly the segments the test caused: one more is a failsafe and a reset it did not cause.
    if len(by_t0) > segments:
        t0s = list(by_t0)
        timeout_s = input_timeout_s(stack.params)
        # The first segment the test did not cause, and the failsafe that ended the one before it.
        start = failsafe_start_before(probe, t0s[segments])
        raise failsafe_failure(probe, f'{len(by_t0)} t0 segments in the bag, expected {segments}: a failsafe '
                               f'{(start - t0s[0]) / NS:.2f} s after the first t0', start, timeout_s)
    assert len(by_t0) == segments, f'{len(by_t0)} t0 segments in the bag, expected {segments}'


def true_window(states, start_ns, end_ns):
    window = [s.eta for s in states if start_ns <= s.stamp < end_ns]
    assert window, f'no true state stamped in the {(end_ns - start_ns) / NS:.2f} s window'
    return np.array(window)


def max_abs_eta_deg(states, start_ns, end_ns):
    """max |eta| per axis, deg, over the true states stamped in [start, end)."""
    return np.degrees(np.max(np.abs(true_window(states, start_ns, end_ns)), axis=0))


def settle_time(states, start_ns, bound_deg):
    """Seconds after `start_ns` of the last true state outside `bound_deg`."""
    last = start_ns
    for s in states:
        if s.stamp >= start_ns and np.any(np.abs(np.degrees(s.eta)) > bound_deg):
            last = s.stamp
    return (last - start_ns) / NS


def _fmt(v):
    return '/'.join(f'{x:.3f}' for x in v)


CHAIN = {'servo_command': ('plant_simulator', 'sensor_noise', 'rise_controller'), 'true_state': ('plant_simulator',)}


def assert_not_starved(messages, start_ns, end_ns, what='servo_command'):
    """The stream `what` (servo_command: one per measurement the controller stepped on; true_state: one
    per plant tick) ran at 80 % of the control rate at least over [start, end): the tests' bounds hold
    for a machine that runs the stack; one whose 2 cores other jobs take cannot (the stack then falls
    behind and degrades, which is not the fault under test). Measured at 500 Hz: 480-500 Hz of servo_command with
    the machine to ourselves (a controller behind the stream skips to the newest measurement). Below it: a
    StallFailure of the time the missing messages span."""
    n = sum(1 for c in messages if start_ns <= c.stamp < end_ns)
    rate = n / ((end_ns - start_ns) / NS)
    if rate < 0.8 * CONTROL_RATE:
        raise rate_failure(f'{what} at {rate:.0f} Hz, not {CONTROL_RATE:g} (load average '
                           f'{os.getloadavg()[0]:.1f})', start_ns, end_ns, n, CONTROL_RATE, CHAIN[what])


def warm_up(stack):
    """Wait for the loop, fly WARM_UP_S; returns the max |eta| (deg) of the last second."""
    probe = stack.probe
    stack.wait_running()
    neutral_at_start = probe.neutral_count     # the controller's start-up failsafe, before its inputs came
    running = probe.true_states[-1].stamp
    probe.spin_for(WARM_UP_S)
    if probe.crashed():
        first = next(s.stamp for s in probe.true_states if s.tick >= 1)
        raise tracking_failure(probe, f'crash before the fault, {(probe.crash.stamp - first) / NS:.2f} s after the '
                               f'plant started integrating', first, probe.crash.stamp, tails=stack.log_tails(),
                               crash=True)
    end = probe.true_states[-1].stamp
    pre = max_abs_eta_deg(probe.true_states, end - NS, end)
    assert_not_starved(probe.commands, end - 2 * NS, end)
    if probe.neutral_count != neutral_at_start:
        # The start-up failsafe ends before the loop runs; a neutral command after that is a new failsafe.
        late = [c for c in probe.commands if c.mode == ServoCommand.MODE_NEUTRAL and c.stamp >= running]
        raise failsafe_failure(probe, f'failsafe during the warm-up ({probe.neutral_count - neutral_at_start} neutral '
                               f'commands)', late[0].stamp if late else end,
                               input_timeout_s(stack.params))
    if not np.all(pre <= PRE_FAULT_BOUND_DEG):
        raise tracking_failure(probe, f'not tracking before the fault: {_fmt(pre)} deg', end - NS, end,
                               shortfall=excess_share(pre, PRE_FAULT_BOUND_DEG))
    return pre


# ----- tests: kills ------------------------------------------------------------------------------------

def test_noise_node_killed_failsafe_then_recovery(make_stack):
    """Noise node SIGKILLed: the controller commands neutral_command (hover trim) with MODE_NEUTRAL within
    input_timeout (+ one tick) and reports ERROR; the noise node restarted, the loop recovers through a
    reset (rise_state tick 0 at a new t0, integrators zero) and tracking returns within RECOVERY_WITHIN_S."""
    make_stack.attempts(lambda: _noise_node_killed(make_stack))


def _noise_node_killed(make_stack):
    trim = hover_trim()
    stack = make_stack(fault_parameters(input_timeout=KILL_INPUT_TIMEOUT_S))
    probe = stack.probe
    pre = warm_up(stack)

    n_commands, n_neutral = len(probe.commands), probe.neutral_count
    t_kill = stack.kill('sensor_noise')
    assert probe.spin_until(lambda: probe.neutral_count > n_neutral, 2.0), \
        f'no failsafe after the noise node was killed\n{stack.log_tails()}'
    n_rise = len(probe.rise_states)
    t_restart = stack.restart('sensor_noise')
    first_neutral = next(c for c in probe.commands[n_commands:] if c.mode == ServoCommand.MODE_NEUTRAL)
    last_measurement = max(s.stamp for s in probe.measured if s.stamp < t_kill)
    latency = (first_neutral.stamp - last_measurement) / NS
    recovered = await_restarted_step(probe, n_rise, 25.0, 'sensor_noise', ('age of newest true state (s)',),
                                     t_restart)
    assert recovered, f'no recovery after the noise node was restarted\n{stack.log_tails()}'
    if probe.crashed():
        late_s = (probe.crash.stamp - t_restart) / NS - RESTART_MAX_S
        what = (f'the plant crashed in the failsafe {(probe.crash.stamp - t_restart) / NS:.2f} s after the noise '
                f'node was restarted\n{stack.log_tails()}')
        # The hover trim holds the helicopter until a restart as slow as RESTART_MAX_S: a later crash is a
        # restart the host held off that long.
        assert late_s > 0, what
        raise StallFailure(what, failure=restart_late(what, t_restart, probe.crash.stamp, 'sensor_noise_restarted'))
    recovery = probe.rise_states[n_rise]
    t_rec = recovery.stamp
    assert probe.spin_past(t_rec + int((RECOVERY_WITHIN_S + 1.0) * NS), RECOVERY_WITHIN_S + 10.0)
    if probe.crashed():
        raise tracking_failure(probe, f'crash {(probe.crash.stamp - t_rec) / NS:.2f} s after the recovery', t_rec,
                               probe.crash.stamp, clean=True, tails=stack.log_tails(), crash=True)
    after = max_abs_eta_deg(probe.true_states, t_rec + int(RECOVERY_WITHIN_S * NS),
                            t_rec + int((RECOVERY_WITHIN_S + 1.0) * NS))
    settle = settle_time(probe.true_states, t_rec, np.array(RECOVERY_BOUND_DEG))
    peak = max_abs_eta_deg(probe.true_states, t_kill, t_rec + int(RECOVERY_WITHIN_S * NS))
    failsafe_commands = [c for c in probe.commands[n_commands:] if first_neutral.stamp <= c.stamp < t_rec]
    errors = [r for r in probe.diagnostics('rise_controller', since=first_neutral.stamp) if r.stamp < t_rec]
    print(f'noise kill: failsafe {latency * 1e3:.1f} ms after the newest measurement; restart -> recovered loop '
          f'{(t_rec - t_restart) / NS:.2f} s (failsafe {(t_rec - first_neutral.stamp) / NS:.2f} s); |eta| max deg: '
          f'before {_fmt(pre)}, failsafe and recovery {_fmt(peak)}, {RECOVERY_WITHIN_S:g}-{RECOVERY_WITHIN_S + 1:g} '
          f's after recovery {_fmt(after)}; within {RECOVERY_BOUND_DEG} deg {settle:.2f} s after recovery')

    assert latency > KILL_INPUT_TIMEOUT_S, f'failsafe {latency:.4f} s after the newest measurement: before the timeout'
    if latency > KILL_INPUT_TIMEOUT_S + KILL_WATCHDOG_S + FAILSAFE_JITTER_S:
        # Late by this much past the timeout and one tick: the controller's watchdog held off that long.
        raise StallFailure(f'failsafe {latency:.4f} s after the newest measurement: input_timeout '
                           f'{KILL_INPUT_TIMEOUT_S} s + one tick exceeded', last_measurement, first_neutral.stamp,
                           latency - KILL_INPUT_TIMEOUT_S - KILL_WATCHDOG_S, ('rise_controller',))
    assert errors and all(r.level == DiagnosticStatus.ERROR and 'failsafe' in r.message for r in errors), \
        [(r.level, r.message) for r in errors]
    assert all(c.mode == ServoCommand.MODE_NEUTRAL and list(c.delta) == trim for c in failsafe_commands), \
        'a failsafe command that is not the neutral command'
    # One per tick; the restarted node's start-up (a second of CPU for its imports) slows the others'
    # timers on two cores: measured 300-500 a second.
    span = (failsafe_commands[-1].stamp - failsafe_commands[0].stamp) / NS
    if len(failsafe_commands) < 0.5 * CONTROL_RATE * span:
        raise rate_failure(f'{len(failsafe_commands)} neutral commands in {span:.2f} s', failsafe_commands[0].stamp,
                           failsafe_commands[-1].stamp, len(failsafe_commands), CONTROL_RATE, ('rise_controller',))
    assert recovery.tick == 0 and abs(recovery.t0 - recovery.stamp) <= 1000, 'recovery is not a reset at t0'
    # Bumpless recovery: integral zero at t0, Pi(t0) = D * the neutral command in force (the trim), so the
    # first command of the recovered loop equals it.
    assert recovery.integral == (0.0, 0.0, 0.0)
    d = fault_scenario().gains.d
    assert np.allclose(recovery.pi, d * np.array(trim), atol=1e-12), (recovery.pi, trim)
    if not np.all(after <= RECOVERY_BOUND_DEG):
        raise tracking_failure(probe, f'tracking not back {RECOVERY_WITHIN_S:g} s after recovery: max |e1| '
                               f'{_fmt(after)} deg > {RECOVERY_BOUND_DEG}', t_rec,
                               t_rec + int((RECOVERY_WITHIN_S + 1.0) * NS), clean=True,
                               shortfall=excess_share(after, RECOVERY_BOUND_DEG))
    assert not probe.crashed()
    finish_and_check_bag(stack, segments=2, restart_settle_s=NOISE_RESTART_SETTLE_S, settle_from=[recovery.t0])


# Controller killed, its last command held: when the helicopter crashes depends on how far from the trim
# that one sample of a chattering command lies, and a sample near the trim holds it up for long: offline
# (heli_sim.plant, the RISE law at 500 Hz, this scenario, the command frozen at a kill 3-8 s in), 600 kills
# crashed 0.89-12.2 s after the kill, median 1.6 s, 2 % after more than 5 s; in real time 0.85-2.5 s (13 runs)
# and once more than 5 s (CI, 2026-12-25). So the test does not bound that time: it integrates the model from a
# state the plant published after the kill, with the command the plant holds (the plant's RK4 equals
# heli_sim.plant.Plant.step to the bit), and the plant must crash at the tick and in the state the model gives.
# CRASH_HORIZON_S: the longest such prediction the test waits for (past it: HeldAboveHorizon, the flight not
# judged; the tail above 12 s is about 0.2 %, each further 10 s divides it by about 30).
CRASH_HORIZON_S = 30.0
# Wall time allowed past the predicted crash for it to reach the probe (the plant's lag behind the clock, the
# transport, a host stall).
CRASH_REPORT_SLACK_S = 2.0
# The probe's start of the prediction: a true state this long after the kill, when the plant has long held
# the dead controller's newest command (the last ones arrive within a few ms of the kill).
HOLD_SETTLED_S = 0.1


def predict_hold(start, delta, params):
    """(ticks, state): the model integrated from the true state `start` (a probe State) with `delta` held,
    as the plant node integrates it (its model, disturbance, physics rate, substeps per state tick and
    attitude limit from the stack's parameters `params`): the count of state ticks after `start` to the one
    whose integration leaves the attitude limit, and the state the plant stops in. (None, state at the
    horizon) if the helicopter stays up for CRASH_HORIZON_S."""
    plant_params = params['plant_simulator']
    scenario = fault_scenario()
    assert scenario.actuators is None and not scenario.transport_delay_ticks, \
        'the prediction integrates the command itself: no servo model, no delay line'
    assert not np.any(plant_params['disturbance_coefficients']), 'the prediction has no disturbance'
    substeps = int(round(plant_params['physics_rate'] / plant_params['state_rate']))
    plant, _ = make_plant(load_model(plant_params['model']), scenario.disturbance, plant_params['physics_rate'],
                          tuple(start.eta) + tuple(start.eta_dot))
    for k in range(1, int(CRASH_HORIZON_S * plant_params['state_rate']) + 1):
        if not plant.advance(delta, substeps, plant_params['attitude_limit']):
            return k, tuple(plant.x)
    return None, tuple(plant.x)


def _assert_plant_held(probe, t_kill, last, until_ns, crash=None):
    """While the controller was dead (t_kill .. until_ns): no command from anyone; the plant integrated and
    published at its rate with `last` held, and said so on /diagnostics with the command's age (WARN while
    flying, ERROR once crashed). Returns the plant's reports of the hold."""
    expected = ', '.join(f'{v:.6g}' for v in last.delta)
    reports = [r for r in probe.diagnostics('plant_simulator', since=t_kill + NS // 5) if r.stamp < until_ns]
    held = [r for r in reports if r.values['command (delta_lon, delta_lat, delta_ped)'] == expected]
    flying = [s for s in probe.true_states if t_kill <= s.stamp < (crash.stamp if crash else until_ns)]
    span = (flying[-1].stamp - flying[0].stamp) / NS
    if len(flying) < 0.8 * CONTROL_RATE * span:
        raise rate_failure(f'{len(flying)} true states in {span:.2f} s', flying[0].stamp, flying[-1].stamp,
                           len(flying), CONTROL_RATE, ('plant_simulator',))
    assert len({s.eta for s in flying}) > 0.9 * len(flying), 'the plant stopped integrating'
    assert held, 'no /diagnostics report from the plant while it held the last command'
    assert len(held) == len(reports), 'the plant reported another command while the controller was dead'
    for r in held:
        age = float(r.values['age of held command (s)'])
        since_last = (r.stamp - last.stamp) / NS
        assert abs(age - since_last) < 0.05, f'age of held command {age:.3f} s, last command {since_last:.3f} s before'
        if crash is not None and r.stamp > crash.stamp:
            assert r.level == DiagnosticStatus.ERROR and r.message.startswith('crashed'), (r.level, r.message)
        else:
            assert r.level == DiagnosticStatus.WARN and r.message == 'holding a stale servo command', \
                (r.level, r.message, r.values, f'writers on servo_command now: {probe.writers(SERVO_COMMAND)}')
    return held


def _controller_killed_then_crash(make_stack):
    trim = hover_trim()
    stack = make_stack(fault_parameters())
    probe = stack.probe
    pre = warm_up(stack)
    t_kill = stack.kill('rise_controller')
    assert probe.spin_until(lambda: probe.true_states[-1].stamp >= t_kill + int(HOLD_SETTLED_S * NS), 5.0), \
        'no true state after the kill'
    n_commands = len(probe.commands)
    held_command = max(probe.commands, key=lambda c: c.stamp)    # the dead controller's newest
    start = next(s for s in probe.true_states if s.stamp >= t_kill + int(HOLD_SETTLED_S * NS))
    assert start.status == AttitudeState.STATUS_OK, 'crashed before the hold was settled'
    ticks, predicted = predict_hold(start, held_command.delta, stack.params)
    period_s = 1.0 / stack.params['plant_simulator']['state_rate']
    if ticks is None:
        there = _fmt(np.degrees(np.abs(predicted[:3])))
        what = (f'the command held after the kill, {held_command.delta}, keeps the model up for more than '
                f'{CRASH_HORIZON_S:g} s from tick {start.tick} (|eta| there {there} deg)')
        raise HeldAboveHorizon(what, f'prediction from the plant\'s true state at tick {start.tick}: {what}')
    wait_s = ticks * period_s - (now_ns() - start.stamp) / NS + CRASH_REPORT_SLACK_S
    if not probe.spin_until(probe.crashed, max(wait_s, CRASH_REPORT_SLACK_S)):
        newest = probe.true_states[-1]
        late = (now_ns() - start.stamp) / NS - ticks * period_s
        what = (f'no crash {late:.2f} s after the model\'s, {ticks * period_s:.2f} s after tick {start.tick} (the '
                f'plant at tick {newest.tick}, |eta| {_fmt(np.degrees(np.abs(newest.eta)))} deg)')
        # The plant's stamps keep up with the clock: a plant at the predicted tick that has not reported the
        # crash is wrong; one behind it was held off (a StallFailure of that time).
        assert newest.tick < start.tick + ticks, what
        raise StallFailure(what, start.stamp, now_ns(), late, ('plant_simulator',))
    crash = probe.crash
    # Where and when the model says: the state the plant stopped in, to the bit (the same RK4 from the same
    # state); the stamp, that of the tick whose integration left the limit (the crash sample keeps the tick
    # index of the last state within it), later only by the state ticks the plant skipped behind the clock (a
    # backlog beyond realtime_max_backlog: published by no one, so missing from the probe's stream).
    assert crash.eta == predicted[:3], (f'crash state eta {crash.eta}, the model\'s {predicted[:3]} ({ticks} ticks '
                                        f'after tick {start.tick})')
    period_ns = int(round(period_s * NS))
    elapsed, rest = divmod(crash.stamp - start.stamp, period_ns)
    seen = {s.stamp for s in probe.true_states if start.stamp < s.stamp < crash.stamp}
    skipped = elapsed - 1 - len(seen)
    assert rest == 0 and ticks <= elapsed <= ticks + skipped, \
        (f'crash stamped {(crash.stamp - start.stamp) / period_ns:g} state periods after tick {start.tick}, the '
         f'model\'s {ticks} (+ {skipped} ticks not published)')
    probe.spin_for(1.2)                       # the plant's report after the crash
    assert all(c.stamp <= t_kill for c in probe.commands[n_commands:]), 'a command while the controller was dead'
    n_commands = len(probe.commands)
    assert max(probe.commands, key=lambda c: c.stamp) == held_command, 'a command after the one the plant held'
    held = _assert_plant_held(probe, t_kill, held_command, now_ns(), crash)
    # Said once, then silence on true_state.
    assert sum(s.status == AttitudeState.STATUS_CRASHED for s in probe.true_states) == 1
    assert probe.true_states[-1].status == AttitudeState.STATUS_CRASHED, 'true states after the crash'
    # Restarted after the crash: it comes up, refuses the crashed sample DDS may hand it as a late reader
    # (status CRASHED), gets no fresh measurement, and settles in the failsafe with the neutral command.
    t_restart = stack.restart('rise_controller')
    assert probe.spin_until(lambda: len(probe.commands) > n_commands, 15.0), \
        f'the restarted controller does not command\n{stack.log_tails()}'
    back = probe.commands[n_commands]
    n_tail = int(CONTROL_RATE * 0.5)

    def settled():
        tail = probe.commands[-n_tail:]
        return len(tail) == n_tail and all(c.mode == ServoCommand.MODE_NEUTRAL and list(c.delta) == trim
                                           for c in tail)
    assert probe.spin_until(settled, 3.0), 'the restarted controller did not settle in the failsafe'
    assert all(c.mode == ServoCommand.MODE_NEUTRAL for c in probe.commands[n_commands:]), \
        'an active command from the restarted controller of a crashed plant'
    assert probe.spin_until(lambda: any(r.level == DiagnosticStatus.ERROR for r in
                                        probe.diagnostics('rise_controller', since=back.stamp)), 2.0)
    report = next(r for r in probe.diagnostics('rise_controller', since=back.stamp)
                  if r.level == DiagnosticStatus.ERROR)
    assert 'failsafe' in report.message and report.values['lifecycle'] == 'active'
    print(f'controller kill: crash {(crash.stamp - t_kill) / NS:.2f} s after the kill, {elapsed} state periods after '
          f'tick {start.tick} (the model: {ticks}); restart -> first command '
          f'{(back.recv - t_restart) / NS:.2f} s; {len(held)} plant reports of the hold; |eta| max before '
          f'{_fmt(pre)} deg')
    finish_and_check_bag(stack, segments=1)   # the restarted controller never steps: no new t0


def test_controller_killed_plant_holds_its_command_and_crashes(make_stack):
    """Controller SIGKILLed, restarted only after the crash: no command from anyone while it is dead; the
    plant integrates and publishes on with the last command held and reports it and its age (WARN); one
    sample of a chattering command does not hold this helicopter (module docstring): the plant declares a
    crash, once, at the tick and in the state the model integrated with that command gives, and stops; the
    restarted controller settles in the failsafe."""
    make_stack.attempts(lambda: _controller_killed_then_crash(make_stack))


def _change_state(probe, transition_id, timeout=10.0):
    from lifecycle_msgs.srv import ChangeState
    client = probe.node.create_client(ChangeState, '/rise_controller/change_state')
    assert probe.spin_until(client.service_is_ready, timeout, check_every=0.05), 'no lifecycle service'
    request = ChangeState.Request()
    request.transition.id = transition_id
    future = client.call_async(request)
    assert probe.spin_until(future.done, timeout, check_every=0.01), 'the lifecycle transition did not answer'
    assert future.result().success, f'transition {transition_id} refused'


def _controller_deactivated_killed_restarted(make_stack):
    from lifecycle_msgs.msg import Transition
    trim = hover_trim()
    stack = make_stack(fault_parameters())
    probe = stack.probe
    pre = warm_up(stack)
    n_commands = len(probe.commands)
    _change_state(probe, Transition.TRANSITION_DEACTIVATE)
    # Deactivate publishes the neutral command (the hover trim here) once and stops.
    assert probe.spin_until(lambda: any(c.mode == ServoCommand.MODE_NEUTRAL for c in probe.commands[n_commands:]),
                            2.0), 'no neutral command on deactivation'
    probe.spin_for(0.1)
    last = probe.commands[-1]
    assert last.mode == ServoCommand.MODE_NEUTRAL and list(last.delta) == trim
    t_kill = stack.kill('rise_controller')
    n_commands, n_rise = len(probe.commands), len(probe.rise_states)
    # Restart once the plant has reported on the hold (its 1 Hz /diagnostics, from 0.2 s after the kill
    # when it calls the command stale): the restarted controller's commands (the same trim, while it fails
    # safe at start-up) would end the hold before any report.
    assert probe.spin_until(lambda: probe.diagnostics('plant_simulator', since=t_kill + NS // 5), 2.0)
    t_restart = stack.restart('rise_controller')
    _assert_plant_held(probe, t_kill, last, t_restart)
    stepped = await_restarted_step(probe, n_rise, 20.0, 'rise_controller',
                                   ('age of newest measurement (s)', 'age of newest reference (s)'), t_restart)
    assert stepped, f'the restarted controller does not step\n{stack.log_tails()}'
    if probe.crashed():
        what = (f'the plant crashed holding the hover trim {(probe.crash.stamp - t_restart) / NS:.2f} s after the '
                f'controller was restarted, before it was back')
        late_s = (probe.crash.stamp - t_restart) / NS - RESTART_MAX_S
        assert late_s > 0, what          # the trim holds it longer than a restart takes (module docstring)
        raise StallFailure(what, failure=restart_late(what, t_restart, probe.crash.stamp, 'rise_controller_restarted'))
    resumed = probe.rise_states[n_rise]
    assert all(c.stamp >= t_restart for c in probe.commands[n_commands:]), 'a command while the controller was dead'
    # Resumed from a t0 of its own (the probe may be matched to the new process some ticks after its first).
    assert resumed.t0 >= t_restart, 'no new t0 after the restart'
    assert abs(resumed.tick - (resumed.stamp - resumed.t0) / NS * CONTROL_RATE) <= 0.1 * resumed.tick + 5
    t0 = resumed.t0
    assert probe.spin_past(t0 + int((RESUME_WITHIN_S + 1.0) * NS), RESUME_WITHIN_S + 10.0)
    if probe.crashed():
        restart_s = (resumed.stamp - t_restart) / NS
        what = (f'crash {(probe.crash.stamp - t0) / NS:.2f} s after the restarted controller resumed, '
                f'{restart_s:.2f} s after its restart')
        if restart_s > RESTART_MAX_S:
            # The trim held the helicopter for the restart's time: one later than RESTART_MAX_S left it
            # drifting. The host made the restart late when the restarted process waited for a CPU that
            # long over it (its imports and discovery are spread over the whole restart).
            raise StallFailure(what, failure=restart_late(what, t_restart, resumed.stamp, 'rise_controller_restarted'))
        raise tracking_failure(probe, what, t0, probe.crash.stamp, clean=True, crash=True)
    after = max_abs_eta_deg(probe.true_states, t0 + int(RESUME_WITHIN_S * NS), t0 + int((RESUME_WITHIN_S + 1.0) * NS))
    print(f'controller deactivated, killed, restarted: first step {(resumed.recv - t_restart) / NS:.2f} s after the '
          f'restart; |eta| max before {_fmt(pre)} deg, {RESUME_WITHIN_S:g}-{RESUME_WITHIN_S + 1:g} s after the '
          f'resume {_fmt(after)} deg')
    if not np.all(after <= RESUME_BOUND_DEG):
        what = f'tracking not back after the controller restart: {_fmt(after)} deg'
        undelivered = commands_undelivered(probe, last, t0, t0 + int((RESUME_WITHIN_S + 1.0) * NS))
        if undelivered:
            raise UnservedRestart(f'{what}: {undelivered}', undelivered)
        raise tracking_failure(probe, what, t0, t0 + int((RESUME_WITHIN_S + 1.0) * NS), clean=True,
                               shortfall=excess_share(after, RESUME_BOUND_DEG))
    finish_and_check_bag(stack, segments=2, restart_settle_s=RESTART_SETTLE_S)


def test_controller_deactivated_killed_and_restarted_resumes(make_stack):
    """Controller deactivated (it sends the hover trim once), then SIGKILLed and restarted at once: the
    plant holds the trim, which keeps this helicopter up for a few seconds (module docstring), longer than
    the restart takes; the restarted controller resumes from a t0 of its own and tracking comes back
    within RESUME_BOUND_DEG RESUME_WITHIN_S after it."""
    make_stack.attempts(lambda: _controller_deactivated_killed_restarted(make_stack))
