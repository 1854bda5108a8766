"""A publisher's publish() held up while a peer process is SIGKILLed and restarted beside it (Fast DDS shared memory).

Three bare rclpy processes on a DDS domain of their own, as the noise-kill fault test has them: a source
publishing std_msgs/String at 250 Hz (as the plant its true state), a relay that republishes each message
(as the noise node), and a sink (as the controller). The relay is SIGKILLed and a new one started `--kills`
times, `--life` seconds apart. Printed per run: the source's slowest publish() calls (those over 20 ms) and
the sink's largest gap per relay. Each process takes Fast DDS's own settings, or with `--heli-profile`
heli's Fast DDS profile (heli_runtime/fastdds_profile.xml), or the profile file the environment names
(FASTRTPS_DEFAULT_PROFILES_FILE); `--hog N` spins N more processes meanwhile.

    ./heli bench shm_restart [--runs 3] [--kills 12] [--life 4] [--hog 0] [--heli-profile] [--domain-id N]

Figures (docs/timing_and_qos.md, "A restarted process and Fast DDS's shared memory"): with Fast DDS's own
settings publish() calls of about 334 ms in 5 of 10 runs of 10-12 kills, none over 20 ms in the others.
"""

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time

RATE_HZ = 250.0
SLOW_S = 0.02


def _source(seconds, out_path):
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    rclpy.init()
    node = Node('shm_restart_source')
    publisher = node.create_publisher(String, 'shm_restart_source', 10)
    message, slow = String(), []
    period, end = 1.0 / RATE_HZ, time.monotonic() + seconds
    due = time.monotonic()
    while time.monotonic() < end:
        due += period
        message.data = repr(time.monotonic())
        start = time.monotonic()
        publisher.publish(message)
        took = time.monotonic() - start
        if took > SLOW_S:
            slow.append(round(took * 1e3, 1))
        pause = due - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    with open(out_path, 'w') as out:
        json.dump(slow, out)


def _relay(tag):
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    rclpy.init()
    node = Node('shm_restart_relay')
    publisher = node.create_publisher(String, 'shm_restart_relay', 10)

    def forward(message):
        message.data = f'{tag} {message.data}'
        publisher.publish(message)
    node.create_subscription(String, 'shm_restart_source', forward, 10)
    rclpy.spin(node)


def _sink(seconds, out_path):
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    rclpy.init()
    node = Node('shm_restart_sink')
    last, gaps = {}, {}

    def take(message):
        tag, now = message.data.split(' ', 1)[0], time.monotonic()
        if tag in last:
            gaps[tag] = max(gaps.get(tag, 0.0), now - last[tag])
        last[tag] = now
    node.create_subscription(String, 'shm_restart_relay', take, 10)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    with open(out_path, 'w') as out:
        json.dump({tag: round(gap * 1e3, 1) for tag, gap in gaps.items()}, out)


def _hog(seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def one_run(kills, life, hogs, workdir):
    """(the source's publish() calls over SLOW_S in ms, {relay: the sink's largest gap ms})."""
    seconds = 1.0 + kills * life + 2.0
    source_out, sink_out = os.path.join(workdir, 'source.json'), os.path.join(workdir, 'sink.json')
    steady = [multiprocessing.Process(target=_source, args=(seconds, source_out)),
              multiprocessing.Process(target=_sink, args=(seconds, sink_out))]
    steady += [multiprocessing.Process(target=_hog, args=(seconds,)) for _ in range(hogs)]
    for proc in steady:
        proc.start()
    time.sleep(1.0)
    for k in range(kills):
        relay = multiprocessing.Process(target=_relay, args=(f'relay{k}',))
        relay.start()
        time.sleep(life)
        relay.kill()
        relay.join()
    for proc in steady:
        proc.join()
    with open(source_out) as source, open(sink_out) as sink:
        return json.load(source), json.load(sink)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli bench shm_restart', description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--kills', type=int, default=12, help='relays SIGKILLed and restarted per run')
    parser.add_argument('--life', type=float, default=4.0, help='seconds each relay runs')
    parser.add_argument('--hog', type=int, default=0, help='processes spinning on a CPU meanwhile')
    parser.add_argument('--heli-profile', action='store_true', help="heli's Fast DDS profile for every process")
    parser.add_argument('--domain-id', type=int, default=140 + os.getpid() % 40)
    args = parser.parse_args(argv)
    if args.heli_profile:
        from heli_runtime.node_main import DDS_PROFILE, DDS_PROFILE_VARIABLES
        for name in DDS_PROFILE_VARIABLES:
            os.environ[name] = DDS_PROFILE
    os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    multiprocessing.set_start_method('spawn')
    profile = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', "Fast DDS's own settings")
    print(f'{args.runs} runs of {args.kills} relay kills, {args.life:g} s apart, {args.hog} hog(s); profile: {profile}')
    blocked = 0
    for run in range(1, args.runs + 1):
        with tempfile.TemporaryDirectory(prefix='heli_shm_restart_') as workdir:
            slow, gaps = one_run(args.kills, args.life, args.hog, workdir)
        blocked += bool(slow)
        worst_gap = max(gaps.values(), default=float('nan'))
        print(f'  run {run}: publish() over {SLOW_S * 1e3:.0f} ms: {slow or "none"}; sink heard '
              f'{len(gaps)} of {args.kills} relays, largest gap {worst_gap} ms', flush=True)
    print(f'{blocked} of {args.runs} runs had a publish() over {SLOW_S * 1e3:.0f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
