"""heli_launch: start the four nodes of the stack as separate processes (what `ros2 launch heli_bringup
heli_stack.launch.py` does on a full ROS 2 install; `launch` is not installable from PyPI).

Each node runs its installed executable lib/<package>/<executable> with `--ros-args --params-file`, the
parameters generated from a scenario (the same mapping as the one-process harness) or given as a file.
`--namespace NAME` puts every node under NAME, with the vehicle's own /clock (NAME/clock) and its own
command key, so that several vehicles share one DDS domain (heli_bringup.vehicles, docs/vehicles.md);
`--record DIR` records the stack (heli_record, started first, under the same namespace) into the bag DIR.
SIGINT (Ctrl-C) or SIGTERM stops every child with SIGINT, then SIGTERM, then SIGKILL after a grace period.
heli_launch installs its own handlers for both signals, so it stops also when started in the background
from a script, where the shell starts it with SIGINT ignored; the children start with the default
dispositions (a handled signal is reset on exec) and the nodes install their own.
"""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from heli_control.laws.registry import DEFAULT_LAW
from heli_offline.key_paths import format_value
from heli_offline.run_outputs import CliParser, guarded
from heli_offline.scenario import load_scenario
from heli_runtime.namespaces import check_namespace
from heli_runtime.param_schema import declared
from heli_runtime.signing import create_key_file

from heli_bringup.stack_parameters import (
    KEY_HOLDERS,
    READERS,
    STACK_NODES,
    as_ros_parameter_file,
    node_declarations,
    stack_parameters,
)
from heli_bringup.vehicles import parameter_sections, plant_settings, ros_arguments

# (package, executable, node name), in start order: the plant last, so that its first lockstep tick
# finds its peers already subscribed.
EXECUTABLES = (
    ('heli_sim', 'sensor_noise', 'sensor_noise'),
    ('heli_control', 'reference_generator', 'reference_generator'),
    ('heli_control', 'rise_controller', 'rise_controller'),
    ('heli_sim', 'plant_simulator', 'plant_simulator'),
)


def executable_path(package, executable):
    from ament_index_python.packages import get_package_prefix
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not path.exists():
        raise ValueError(f'executable {package}/{executable} not found at {path}: build the workspace '
                         f'(scripts/setup.sh)')
    return path


def with_command_auth(parameters, auth):
    """`parameters` with every reader's command_auth `auth` ('on' or 'off')."""
    return {node: {**values, 'command_auth': auth} if node in READERS else values
            for node, values in parameters.items()}


def with_command_key(parameters, directory, key_file=None):
    """`parameters` with the stack's key for every node (each signs what it writes and verifies what it
    reads): `key_file`, or a fresh one made in `directory` (mode 0600; removed with it). Unchanged when the
    plant opts out (command_auth off) or already names a key."""
    plant = parameters['plant_simulator']
    if plant.get('command_auth', 'on') == 'off' or plant.get('command_key_file'):
        return parameters
    key_file = launch_key_file(directory, key_file)
    return {node: {**values, 'command_key_file': key_file} if node in KEY_HOLDERS
            else values for node, values in parameters.items()}


def launch_key_file(directory, key_file=None):
    """`key_file`, or a fresh key made in `directory` (mode 0600; removed with it): the stack's key."""
    if key_file is None:
        key_file = str(Path(directory) / 'command.key')
        create_key_file(key_file)
    return key_file


def write_parameter_file(parameters, directory):
    path = Path(directory) / 'heli_stack_parameters.yaml'
    path.write_text(yaml.safe_dump(as_ros_parameter_file(parameters), sort_keys=False))
    return path


class ProcessGroup:
    """Child processes started together and stopped together. `children`: (name, Popen, log file or None)
    in start order. `label` begins the lines stop() writes (the program using the group)."""

    def __init__(self, label='heli_launch'):
        self.label = label
        self.children = []

    def start(self, name, argv, env=None, log_dir=None, prefix=()):
        """Start `argv` as child `name`, its output in <log_dir>/<name>.log if `log_dir` is given. `prefix`
        goes before the command, e.g. ('ip', 'netns', 'exec', NAMESPACE): a prefix that execs the command
        (as `ip netns exec` does) leaves the child's process the node's, which the stop signals reach."""
        out = open(Path(log_dir) / f'{name}.log', 'w') if log_dir else None
        # A child inherits the launcher's scheduling: started from a SCHED_FIFO thread it runs its start-up
        # there too (docs/realtime.md: why normal scheduling at start-up is not used, and the livelock
        # inheriting allows, which the test session's fifo guard catches).
        proc = subprocess.Popen([*prefix, *argv], env=env, stdout=out or None,
                                stderr=subprocess.STDOUT if out else None)
        self.children.append((name, proc, out))
        return proc

    def poll_failed(self):
        return [(name, proc.returncode) for name, proc, _ in self.children if proc.poll() not in (None, 0)]

    def stop(self, grace=5.0):
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [(n, p) for n, p, _ in self.children if p.poll() is None]
            if not alive:
                break
            if sig != signal.SIGINT:
                print(f'{self.label}: {", ".join(n for n, _ in alive)} still running {grace:g} s after the last '
                      f'signal: sending {sig.name}', file=sys.stderr)
            for _, proc in alive:
                proc.send_signal(sig)
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline and any(p.poll() is None for _, p in alive):
                time.sleep(0.05)
        for _, _, out in self.children:
            if out:
                out.close()
        return {name: proc.returncode for name, proc, _ in self.children}


def stuck_in_clean_up(codes, log_dir):
    """The nodes of `codes` ({name: exit status}) that ended themselves because their clean-up after the
    stop signal was stuck: status 1, and the stack heli_runtime.node_main.StallDump wrote in their log
    (`log_dir`/<name>.log) headed as its clean-up dump is."""
    from heli_runtime.node_main import STOP_DUMP_S, dump_header
    header = dump_header(STOP_DUMP_S)
    stuck = []
    for name, code in codes.items():
        log = Path(log_dir) / f'{name}.log'
        if code == 1 and log.exists() and header in log.read_text(errors='replace'):
            stuck.append(name)
    return sorted(stuck)


def launch(parameter_file, env=None, log_dir=None, executables=EXECUTABLES, namespace='', node_arguments=None,
           group=None):
    """Start the nodes with `parameter_file`, under `namespace` (checked: heli_bringup.vehicles) with the
    vehicle's /clock; `node_arguments`: {node name: further ROS arguments, after the file's}. Into `group`
    (a ProcessGroup) if given, e.g. after its recorder."""
    group = ProcessGroup() if group is None else group
    placed = ros_arguments(check_namespace(namespace))
    for package, executable, name in executables:
        argv = [str(executable_path(package, executable)), '--ros-args', *placed, '--params-file',
                str(parameter_file), *(node_arguments or {}).get(name, ())]
        group.start(name, argv, env=env, log_dir=log_dir)
    return group


def recorder_argv(output, namespace='', timing='realtime', stream_reliability='reliable', scenario=None):
    """heli_record's command line for the bag folder `output` of the stack under `namespace`: its streams,
    the vehicle's /clock (log times from it in lockstep, deterministic), /diagnostics and
    /parameter_events."""
    argv = [str(executable_path('heli_bags', 'heli_record')), '-o', str(output), '--timing', timing]
    if timing == 'lockstep':
        argv += ['--stamp-source', 'clock']
    if scenario:
        argv += ['--scenario', str(scenario)]
    # In lockstep tick 0 waits for the recorder's true_state subscription: made last, the bag holds every
    # stream from tick 0.
    return argv + ['--ros-args', *ros_arguments(check_namespace(namespace)),
                   '-p', f'stream_reliability:={stream_reliability}',
                   '-p', f"true_state_last:={'true' if timing == 'lockstep' else 'false'}"]


def live_argv(namespace='', host='127.0.0.1', port=8765, stream_reliability='reliable'):
    """heli_foxglove's command line (heli_viz: the live Foxglove server) for the stack under `namespace`."""
    return [str(executable_path('heli_viz', 'heli_foxglove')), '--ros-args', *ros_arguments(check_namespace(namespace)),
            '-p', f'host:={host}', '-p', f'port:={int(port)}', '-p', f'stream_reliability:={stream_reliability}']


def add_realtime_options(parser):
    """The real-time settings of every node (docs/realtime.md); per node: a --params-file."""
    # Each defaults to None, "not given": the nodes' declared default, or a --params-file's own value.
    parser.add_argument('--rt-priority', type=int,
                        help='SCHED_FIFO priority of every node (1-99); 0 (default): normal scheduling')
    parser.add_argument('--cpu-affinity', help="CPUs of every node, like '1' or '0-1'")
    parser.add_argument('--lock-memory', action='store_true', default=None, help='mlockall every node\'s memory')
    parser.add_argument('--gc-mode', choices=('auto', 'freeze'),
                        help='freeze: gc.freeze() after start-up, collection only between callbacks (default auto)')
    parser.add_argument('--executor', choices=('events', 'single'),
                        help='the executor of every node (default: HELI_EXECUTOR, else events)')
    reliability = declared('heli_sim', 'plant_simulator')['stream_reliability']
    parser.add_argument('--stream-reliability', choices=reliability.choices,
                        help='QoS reliability of the data streams of every node (docs/timing_and_qos.md; default '
                             f'{reliability.default})')


def given_realtime_settings(args):
    """{parameter: value} of the real-time options given on the command line (add_realtime_options)."""
    settings = {'rt_priority': args.rt_priority, 'cpu_affinity': args.cpu_affinity,
                'lock_memory': args.lock_memory, 'gc_mode': args.gc_mode,
                'stream_reliability': args.stream_reliability}
    return {name: value for name, value in settings.items() if value is not None}


def with_realtime_settings(parameters, args):
    """`parameters` with the real-time options given to every stack node, checked against the
    declarations (a bad value is refused naming the parameter)."""
    settings = given_realtime_settings(args)
    return {node: node_declarations(package, node, parameters[node].get('law', DEFAULT_LAW)).check_values(
            {**parameters[node], **settings}) for package, node in STACK_NODES if node in parameters}


def _ros_value(value):
    """A parameter value as a `-p name:=value` argument writes it (YAML; the empty string quoted)."""
    return "''" if value == '' else format_value(value)


def file_overrides(parameter_file, args, directory):
    """{node: ROS arguments} that heli_launch puts after a given parameter file (--params-file), whose own
    values stand otherwise: --command-auth where given; the stack's key for every node unless the file's
    plant names one or opts out (--command-key-file, else a fresh key in `directory`, removed with it); the
    real-time options given. Values are checked against the declarations (a bad one is refused by name)."""
    sections = parameter_sections(parameter_file)
    plant = sections.get('plant_simulator', {})
    per_node = {node: {} for _, node in STACK_NODES}
    if args.command_auth is not None:
        for node in READERS:
            per_node[node]['command_auth'] = args.command_auth
    auth = args.command_auth or plant.get('command_auth', 'on')
    if auth == 'on' and (args.command_key_file or not plant.get('command_key_file')):
        key_file = launch_key_file(directory, args.command_key_file or None)
        for node in KEY_HOLDERS:
            per_node[node]['command_key_file'] = key_file
    settings = given_realtime_settings(args)
    arguments = {}
    for package, node in STACK_NODES:
        values = {**per_node[node], **settings}
        if not values:
            continue
        law = sections.get(node, {}).get('law', DEFAULT_LAW)
        checked = node_declarations(package, node, law).check_values(values)
        arguments[node] = [a for name, value in checked.items() for a in ('-p', f'{name}:={_ros_value(value)}')]
    return arguments


@guarded
def main(argv=None):
    parser = CliParser(prog='heli_launch', description=__doc__)
    parser.add_argument('scenario', nargs='?', default='paper', help='scenario name or YAML path')
    parser.add_argument('--timing', choices=('lockstep', 'realtime'), default='realtime')
    parser.add_argument('--params-file', help='use this ROS parameter file instead of one made from the scenario')
    parser.add_argument('--duration', type=float, help='stop after this many seconds (wall clock); '
                        'default: run until Ctrl-C')
    parser.add_argument('--log-dir', help='write each node\'s output to <log-dir>/<node>.log')
    parser.add_argument('--command-auth', choices=('on', 'off'),
                        help='on (default): servo commands signed and verified; off: unauthenticated, the plant '
                             'obeys any writer (it warns)')
    parser.add_argument('--command-key-file', help='the command key (mode 0600; ./heli keygen PATH); default: '
                        'one made for this launch and removed when it stops')
    parser.add_argument('--namespace', default='', help='every node under this namespace (e.g. veh1), with its '
                        'own /clock (NAME/clock) and command key: one vehicle of several on a domain')
    parser.add_argument('--record', metavar='DIR', help='record the stack into the bag folder DIR (must not exist)')
    parser.add_argument('--live', action='store_true',
                        help='serve the stack live to Foxglove (heli_foxglove, docs/visualization.md)')
    parser.add_argument('--live-host', default='127.0.0.1',
                        help='address the live server binds to (default 127.0.0.1: this machine only)')
    parser.add_argument('--live-port', type=int, default=8765, help='TCP port of the live server (default 8765)')
    add_realtime_options(parser)
    args = parser.parse_args(argv)
    namespace = check_namespace(args.namespace, '--namespace')
    if args.record and os.path.exists(args.record):
        raise ValueError(f'--record {args.record}: exists (the bag folder must be new)')
    with tempfile.TemporaryDirectory(prefix='heli_launch_') as tmp:
        node_arguments = {}
        if args.params_file:
            parameter_file = Path(args.params_file)
            if not parameter_file.exists():
                raise ValueError(f'--params-file {parameter_file}: no such file')
            node_arguments = file_overrides(parameter_file, args, tmp)
        else:
            scenario = load_scenario(args.scenario)
            sim_duration = 0.0 if args.timing == 'realtime' else scenario.duration
            parameters = stack_parameters(scenario, args.timing, sim_duration)
            # The stack's key: each node signs what it writes and verifies what it reads. Unless one is given,
            # a key for this launch (the temporary directory is private to this user), removed with it when
            # the stack stops.
            parameters = with_command_auth(parameters, args.command_auth or 'on')
            parameters = with_command_key(parameters, tmp, args.command_key_file)
            parameters = with_realtime_settings(parameters, args)
            parameter_file = write_parameter_file(parameters, tmp)
        if args.log_dir:
            os.makedirs(args.log_dir, exist_ok=True)
        stopping = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, _frame: stopping.append(signum))
        env = dict(os.environ, HELI_EXECUTOR=args.executor) if args.executor else None
        group = ProcessGroup()
        plant = plant_settings(parameter_file)
        reliability = args.stream_reliability or plant.get('stream_reliability', 'reliable')
        # The observers first (recorder, live server); in lockstep tick 0 waits until each subscribes to
        # true_state beside the noise node, so that the bag and the live view hold the run from its start.
        observers = 1 + bool(args.record) + bool(args.live)
        if observers > 1:
            node_arguments['plant_simulator'] = [*node_arguments.get('plant_simulator', ()),
                                                 '-p', f'lockstep_start_subscribers:={observers}']
        if args.record:
            group.start('heli_record', recorder_argv(args.record, namespace, plant.get('timing_mode', args.timing),
                                                     reliability, None if args.params_file else args.scenario),
                        env=env, log_dir=args.log_dir)
        if args.live:
            group.start('heli_foxglove', live_argv(namespace, args.live_host, args.live_port, reliability),
                        env=env, log_dir=args.log_dir)
        launch(parameter_file, env=env, log_dir=args.log_dir, namespace=namespace, node_arguments=node_arguments,
               group=group)
        print(f'heli_launch: started {", ".join(n for _, _, n in EXECUTABLES)} ({args.timing})'
              + (f' under {namespace}' if namespace else '') + (f', recording {args.record}' if args.record else '')
              + (f', live on ws://{args.live_host}:{args.live_port}' if args.live else '')
              + '; Ctrl-C stops', file=sys.stderr)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while not stopping and (deadline is None or time.monotonic() < deadline):
            failed = group.poll_failed()
            if failed:
                print(f'heli_launch: {failed[0][0]} exited with status {failed[0][1]}; stopping the stack',
                      file=sys.stderr)
                break
            time.sleep(0.1)
        if stopping:
            print(f'heli_launch: {signal.Signals(stopping[0]).name}: stopping the stack', file=sys.stderr)
        codes = group.stop()
    print('heli_launch: stopped; exit status ' + ', '.join(f'{n} {c}' for n, c in codes.items()), file=sys.stderr)
    if args.log_dir:
        for name in stuck_in_clean_up(codes, args.log_dir):
            print(f'heli_launch: {name} was stuck in its clean-up and ended itself; its stack is in '
                  f'{Path(args.log_dir) / (name + ".log")}', file=sys.stderr)
    return 0 if all(c in (0, -signal.SIGINT) for c in codes.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
