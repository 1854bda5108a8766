"""scripts/netns_stack.py: the realtime stack with each node and the recorder in a network namespace of
its own, over DDS on a bridge (discovery range SUBNET, UDPv4 only). Skipped where namespaces cannot be
made (not root, no CAP_SYS_ADMIN).

- a realtime flight with the nodes on SCHED_FIFO (`--rt-priority`; the script runs as root anyway):
  every stream at 500 Hz by its stamps and the loop tracks (RMS |e1| of the true state against the
  reference over the second half of the flight below TRACK_BOUND_DEG, per axis); the bounds and what
  they rest on are with the constants;
- over a lossy link (2 % of the datagrams dropped) the reliable loop on heli's Fast DDS profile tracks
  (docs/across_hosts.md); skipped without nftables (`nft`), which the script's --drop-percent needs;
- lockstep across the namespaces (every sample over UDP through the bridge) equals the offline
  simulation to 1e-9 rad, whatever the load;
- nothing stays behind: no namespace of the run exists after it, also when it is stopped by SIGTERM.

A failed realtime attempt is flown again (ATTEMPTS in all) only when the script's figures name evidence
that the host starved one of the four nodes (`starved`: run-queue wait of a main thread over 15 % of a
0.5 s interval, CPU steal), or, where the only failure is a stream short of its rate by stamp, the
recorder that counted the stamps; when every attempt was starved the test is skipped as not judged,
with the evidence; any other failure fails it.
"""

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from heli_runtime.node_main import DDS_PROFILE_VARIABLES

SCRIPT = Path(__file__).resolve().parents[4] / 'scripts' / 'netns_stack.py'
# The realtime flight: 12 s after the start gate opens, the four nodes SCHED_FIFO 40 (the recorder 30).
# Measured across the namespaces at load average 5-9.5 (docs/across_hosts.md; 10 runs of 12-20 s):
# - rates by stamp 493.8-500.0 Hz (the plant and the controller skip to the newest tick after a stall);
# - RMS |e1| over the second half 0.003-0.04 deg per axis, and 0.107 deg of yaw in one run at load 9.5;
# - latency p99 1.39-1.93 ms in most runs, 5.8 and 9.5 ms in two: a timing figure, printed and
#   documented, not asserted.
# With nothing else running (5 runs, load average 1-7): rates by stamp 496.8-500.0 Hz, RMS |e1| over the
# second half roll 0.002-0.013, pitch 0.007-0.017, yaw 0.005-0.032 deg, latency p99 1.43-4.87 ms.
# Without SCHED_FIFO at that load the loop crashed. RATE_TOLERANCE_HZ takes the loaded runs' 6.2 Hz.
# 2026-12-24, `./heli bench realtime_spread --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %;
# docs/benchmarks/realtime_spread.md): RMS |e1| over the second half roll 0.0023-0.0059, pitch 0.0081-0.0158, yaw
# 0.0062-0.0163 deg. TRACK_BOUND_DEG (roll, pitch, yaw) is 3x the largest per axis, rounded down (the former
# bound was 0.1 on every axis; the loaded run at 0.107 deg above is beyond it, the quiet runs' 0.032 yaw within).
FLIGHT_S = 12
RT_PRIORITY = 40
TRACK_BOUND_DEG = (0.017, 0.047, 0.048)
RATE_TOLERANCE_HZ = 10.0
ATTEMPTS = 2
STREAMS = ('true_state', 'measured_state', 'reference', 'servo_command')


def _netns_unavailable():
    if os.geteuid() != 0:
        return 'network namespaces need root (ip netns add)'
    probe = f'hprobe{os.getpid()}'
    done = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if done.returncode != 0:
        return f'ip netns add failed: {done.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True)
    return None


REASON = _netns_unavailable()
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or '')


def _namespaces_of(tag):
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout.split('\n')
    return [line.split()[0] for line in listed if line.startswith(f'h{tag}')]


def _tag(suffix):
    return f't{os.getpid() % 100000}{suffix}'   # unique per test process (the names carry it)


def _fly_across(ros_domain_id, out, tag):
    """One realtime run of the script with SCHED_FIFO nodes: (problems, the nodes' starvation evidence,
    figures)."""
    proc = subprocess.Popen([sys.executable, str(SCRIPT), '--duration', str(FLIGHT_S), '--out', str(out),
                             '--domain-id', str(ros_domain_id), '--tag', tag, '--rt-priority', str(RT_PRIORITY)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    output, _ = proc.communicate(timeout=240)
    assert _namespaces_of(tag) == []
    figures_file = out / 'figures.json'
    assert figures_file.exists(), output
    figures = json.loads(figures_file.read_text())
    assert figures['mode'] == 'namespaces, discovery subnet'
    rate_problems = [f'{stream} at {figures["rates_hz_by_stamp"][stream]:.1f} Hz by stamp' for stream in STREAMS
                     if not abs(figures['rates_hz_by_stamp'][stream] - 500.0) <= RATE_TOLERANCE_HZ]
    problems = ['the plant crashed'] if figures['plant_crashed'] else []
    problems += [f'{stream} at {figures["rates_hz"][stream]:.1f} Hz at the recorder' for stream in STREAMS
                 if not figures['rates_hz'][stream] > 100.0]
    problems += [f'{axis} RMS |e1| {rms:.4f} deg over the second half' for (axis, rms), bound in
                 zip(figures['rms_e1_deg_second_half'].items(), TRACK_BOUND_DEG) if not rms < bound]
    if not problems and not rate_problems and proc.returncode != 0:
        problems.append(f'exit status {proc.returncode}: {output[-2000:]}')
    print(f'{tag}: rates by stamp {figures["rates_hz_by_stamp"]}, RMS |e1| second half '
          f'{figures["rms_e1_deg_second_half"]} deg, latency {figures["latency_ms"]} ms, run-queue wait (worst '
          f'0.5 s) {figures["run_queue_wait_worst"]}, load {figures["load_average"][0]:.1f}; starved: '
          f'{", ".join(figures["starved"]) or "no"}')
    # The nodes' wait for a CPU explains any failure. The recorder's explains only a short rate by stamp:
    # the stamps are counted in its bag, and a recorder held off the CPU loses samples there (its reader
    # history overflows) while the loop runs on; it explains no crash and no tracking error.
    starved = [line for line in figures['starved'] if not line.startswith('rec ')]
    if rate_problems and not problems:
        starved += [line for line in figures['starved'] if line.startswith('rec ')]
    return problems + rate_problems, starved, figures


@pytest.mark.wallclock
def test_streams_cross_the_namespaces_and_the_loop_tracks(ros_domain_id, tmp_path):
    for attempt in range(1, ATTEMPTS + 1):
        problems, starved, figures = _fly_across(ros_domain_id, tmp_path / f'attempt{attempt}', _tag(f'a{attempt}'))
        if not problems:
            return
        if not starved:
            pytest.fail('; '.join(problems) + f' (the host did not starve the nodes): {figures}')
        print(f'attempt {attempt} failed and was starved ({", ".join(starved)}): ' + '; '.join(problems))
        time.sleep(5.0)
    pytest.skip(f'not judged: the host starved all {ATTEMPTS} attempts ({", ".join(starved)}): '
                + '; '.join(problems))


# A lossy link (docs/across_hosts.md): 2 % of the UDP datagrams each namespace receives dropped (the script's
# --drop-percent, nftables), the nodes on SCHED_FIFO as above, every node and the recorder reliable (the
# default; --stream-reliability). The loop flies LOSSY_FLIGHT_S after the start gate and its RMS |e1| over
# the second half stays below LOSSY_TRACK_BOUND_DEG per axis (the start transient, the reference moving while
# the plant waits for the gate, is not over in so short a flight: the bound is that of this flight, not of
# the clean one). It tracks because of heli's Fast DDS profile (a heartbeat every 10 ms,
# heli_runtime/fastdds_profile.xml): a reliable reader holds every later sample behind a lost one until its
# repair, which Fast DDS's own timing (a heartbeat every 3 s) brings too late.
# 2026-12-25, `./heli bench lossy_timing --runs 3`: reliable on heli's profile RMS |e1| roll 0.018-0.042,
# pitch 0.033-0.055, yaw 0.060-0.095 deg, latency p99 10.0-10.7 ms, 3 of 3 within the bound; on Fast DDS's
# timing 0 of 3 (all crashed). With the profile's response delays at Fast DDS's 5 ms (as shipped), `--runs 2`:
# 2 of 2 within the bound, p99 17.4-17.9 ms.
# 2026-12-24, `./heli bench realtime_spread --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %;
# docs/benchmarks/realtime_spread.md): best effort RMS |e1| roll 0.0097-0.027, pitch 0.017-0.049, yaw 0.055-0.094
# deg (streams 467-494 Hz by stamp), never crashed; LOSSY_TRACK_BOUND_DEG is 3x the largest per axis, rounded down.
# Reliable on Fast DDS's timing: crashed in 7 of the 10 3 s flights; in the other three the
# recorder got no true state after the start in one, and the loop was 3.2-3.6 / 4.9-12.8 / 3.5-38 deg RMS off in
# two: 12x the bound and more every time. Best effort and reliable on both timings side by
# side: `./heli bench lossy_timing` (docs/across_hosts.md).
# The flight: 12 s, judged over its second half. With 8 s (judged from 4 s on) one CI run of 2026-12-25 12:29
# gave 0.215 / 0.342 / 0.434 deg over the second half, not crashed, latency p99 16.7 ms, no node starved: the
# RMS of the whole flight, 0.95 / 1.7 / 3.9 deg, was that of a start transient larger than usual (the
# reference runs on while the plant waits for its start gate, for longer or shorter), and the law works
# such an error off over seconds (e1 decays at about alpha = 1 /s), so its residue still weighed on the
# window. From 6 s on it weighs about e^-2 as much. Seven 12 s flights here (2026-12-25 12:38, the test on
# its own): roll 0.018-0.064, pitch 0.037-0.086, yaw 0.064-0.140 deg; the bound stays that of the 8 s
# best-effort flights.
LOSSY_DROP_PERCENT = 2
LOSSY_FLIGHT_S = 12
LOSSY_TRACK_BOUND_DEG = (0.081, 0.14, 0.28)
NO_COMMAND = 'no servo command reached the recorder'   # scripts/netns_stack.py's error
NFT_MISSING = None if shutil.which('nft') else 'nft (nftables) not installed: --drop-percent needs it'


def _fly_lossy(ros_domain_id, out, tag, reliability, duration):
    """One realtime run of the script over the lossy link: its figures (figures.json). Every process takes
    heli's Fast DDS profile itself (heli_runtime.node_main.middleware_defaults), not one of the caller's."""
    env = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_VARIABLES}
    proc = subprocess.Popen([sys.executable, str(SCRIPT), '--duration', str(duration), '--out', str(out),
                             '--domain-id', str(ros_domain_id), '--tag', tag, '--rt-priority', str(RT_PRIORITY),
                             '--drop-percent', str(LOSSY_DROP_PERCENT), '--stream-reliability', reliability],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    output, _ = proc.communicate(timeout=240)
    assert _namespaces_of(tag) == []
    figures_file = out / 'figures.json'
    if not figures_file.exists() and NO_COMMAND in output:
        # The loop never closed: not one servo command reached the recorder (the script has no figures).
        print(f'{tag}: {reliability}, {LOSSY_DROP_PERCENT} % dropped, {duration:g} s: {NO_COMMAND}')
        return {'plant_crashed': None, 'rms_e1_deg_second_half': {'roll': math.inf, 'pitch': math.inf,
                                                                  'yaw': math.inf}, 'starved': [], 'output': output}
    assert figures_file.exists(), output
    figures = json.loads(figures_file.read_text())
    assert figures['drop_percent'] == LOSSY_DROP_PERCENT and figures['stream_reliability'] == reliability
    print(f'{tag}: {reliability}, {LOSSY_DROP_PERCENT} % dropped, {duration:g} s: crashed {figures["plant_crashed"]}, '
          f'rates by stamp {figures["rates_hz_by_stamp"]}, RMS |e1| second half {figures["rms_e1_deg_second_half"]} '
          f'deg, latency {figures["latency_ms"]} ms, load {figures["load_average"][0]:.1f}; starved: '
          f'{", ".join(figures["starved"]) or "no"}')
    return figures


def _tracks(figures):
    return figures['plant_crashed'] is False and all(
        rms < bound for rms, bound in zip(figures['rms_e1_deg_second_half'].values(), LOSSY_TRACK_BOUND_DEG))


@pytest.mark.wallclock
@pytest.mark.skipif(NFT_MISSING is not None, reason=NFT_MISSING or '')
def test_lossy_link_reliable_on_heli_profile_tracks(ros_domain_id, tmp_path):
    """docs/across_hosts.md: with 2 % of the datagrams dropped the reliable loop, every process on heli's
    Fast DDS profile (the default), tracks within the bound of the best-effort flights (on Fast DDS's own
    timing it crashes, and best effort tracks too: the figures above and `./heli bench lossy_timing`). The
    flight is flown again (ATTEMPTS in all) only when the host starved a node (the script's `starved`)."""
    for attempt in range(1, ATTEMPTS + 1):
        figures = _fly_lossy(ros_domain_id, tmp_path / f'reliable{attempt}', _tag(f'p{attempt}'), 'reliable',
                             LOSSY_FLIGHT_S)
        if _tracks(figures):
            return
        starved = [line for line in figures['starved'] if not line.startswith('rec ')]
        what = (f'reliable over the lossy link: crashed {figures["plant_crashed"]}, RMS |e1| second half '
                f'{figures["rms_e1_deg_second_half"]} deg (bound {LOSSY_TRACK_BOUND_DEG})')
        if not starved:
            pytest.fail(f'{what} (the host did not starve the nodes): {figures}')
        print(f'attempt {attempt} failed and was starved ({", ".join(starved)}): {what}')
        if attempt == ATTEMPTS:
            pytest.skip(f'not judged: the host starved all {ATTEMPTS} attempts ({", ".join(starved)}): {what}')
        time.sleep(5.0)


# The recorder's subscriptions but true_state may be matched a little after the plant starts: on the
# writers' side discovery can lag the recorder's. How many ticks that costs is the lag times the lockstep
# speed, so the bound is half the 1 s run, not a figure of one machine: one CI run beside the first pass's
# other worker recorded from tick 145 (2026-12-25); others from the first few ticks.
LATE_RECORDER_TICKS = 250


@pytest.mark.wallclock
def test_lockstep_across_namespaces_equals_offline(ros_domain_id, tmp_path):
    tag = _tag('c')
    done = subprocess.run([sys.executable, str(SCRIPT), '--timing', 'lockstep', '--sim-duration', '1',
                           '--duration', '120', '--out', str(tmp_path), '--domain-id', str(ros_domain_id),
                           '--tag', tag], capture_output=True, text=True, timeout=240)
    assert _namespaces_of(tag) == []
    figures = json.loads((tmp_path / 'figures.json').read_text())
    # Every tick from the first recorded one to the end, each equal to offline. The plant starts once the
    # noise node and the recorder subscribe to true_state (lockstep_start_subscribers 2); the recorder's
    # other subscriptions are matched by discovery too and may still join a few ticks late.
    assert figures['ticks_offline'] == 500, figures
    assert figures['ticks_contiguous'], figures
    assert figures['first_tick_recorded'] <= LATE_RECORDER_TICKS, figures
    assert figures['first_tick_recorded'] + figures['ticks_recorded'] == 500, figures
    for name, diff in figures['max_abs_difference'].items():
        assert diff <= 1e-9, (name, figures)
    assert done.returncode == 0, done.stdout + done.stderr


def test_sigterm_removes_every_namespace(ros_domain_id, tmp_path):
    tag = _tag('b')
    proc = subprocess.Popen([sys.executable, str(SCRIPT), '--duration', '60', '--out', str(tmp_path),
                             '--domain-id', str(ros_domain_id), '--tag', tag], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while len(_namespaces_of(tag)) < 6 and time.monotonic() < deadline:
        time.sleep(0.1)
    made = _namespaces_of(tag)
    assert len(made) == 6, made   # the switch and five nodes
    while not (tmp_path / 'rec.log').exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    # SIGTERM as soon as the recorder's log exists: while the script may still be starting the recorder.
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    assert proc.returncode != 0
    assert _namespaces_of(tag) == []
    # No process of the run is left: a child that the signal caught being started is stopped too.
    left = [p.info for p in psutil.process_iter(['pid', 'cmdline'])
            if str(tmp_path) in ' '.join(p.info['cmdline'] or ())]
    assert left == [], left


def test_a_stop_signal_while_a_child_is_started_exits_once_it_is_recorded():
    """netns_stack.StopSignals: outside `deferred()` the handler exits at once; inside, the exit waits for
    the block's end, so the child being started is in the list that the clean-up stops."""
    import importlib.util
    spec = importlib.util.spec_from_file_location('netns_stack_under_test', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    signals = module.StopSignals()
    with pytest.raises(SystemExit) as now:
        signals(signal.SIGINT, None)
    assert now.value.code == 128 + signal.SIGINT
    children = []
    with pytest.raises(SystemExit) as later:
        with signals.deferred():
            signals(signal.SIGTERM, None)
            children.append('rec')
    assert later.value.code == 128 + signal.SIGTERM and children == ['rec']
    with signals.deferred():       # nothing pending: no exit
        children.append('plant')
    assert children == ['rec', 'plant']
