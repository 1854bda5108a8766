"""ros2 launch heli_bringup heli_stack.launch.py [timing:=realtime|lockstep] [params_file:=...]
                                              [command_auth:=on|off] [command_key_file:=PATH]
                                              [use_sim_time:=true|false] [log_level:=info|...]
                                              [stream_reliability:=reliable|best_effort]
                                              [rt_priority:=N] [gc_mode:=auto|freeze] [cpu_affinity:=CPUS]
                                              [namespace:=NAME] [record:=true [record_dir:=DIR]]
                                              [live:=true [live_host:=ADDR] [live_port:=PORT]]

The four nodes of the heli stack as separate processes. Their parameters come from one ROS parameter file:
by default the paper's scenario in the chosen timing mode, config/stack_<timing>.yaml of this package
(realtime: runs until stopped; lockstep: the plant owns /clock and stops after the scenario's 100
simulated seconds). `params_file:=` replaces that file, and then the file alone decides the timing mode
(`timing` only picks the default file); a params_file that is not a file is refused before any node
starts (launch_ros itself would only warn and start the nodes on their built-in defaults).

Every stream of the loop (servo_command, true_state, measured_state, reference) is authenticated by default:
with `command_auth:=on` and no `command_key_file`, the launch makes a key for this launch only (a private
directory, the file mode 0600), gives it to all four nodes (each signs what it writes and verifies what it
reads), and removes it when the launch shuts down. `command_auth:=off` is the explicit opt-out: the readers
use any writer's samples and say so (WARN at start and on /diagnostics).

`namespace:=NAME` puts every node under NAME: one vehicle of several on one DDS domain, each launched with
its own namespace (docs/vehicles.md). Its nodes remap /clock to NAME/clock, so that a lockstep vehicle's
simulated time reaches its own nodes only, and the launch makes the vehicle a key of its own. A namespace
that ROS would refuse is refused before any node starts, naming the value and the rule
(heli_bringup.vehicles). `record:=true` also starts heli_record under the same namespace, first, into
`record_dir` (default: bags/heli_<namespace>_<date>_<time>, relative to the working directory); in
lockstep the plant's tick 0 then waits for it (lockstep_start_subscribers 2). `live:=true` starts the
live Foxglove server (heli_viz's heli_foxglove) beside it, on ws://live_host:live_port (default
127.0.0.1:8765, this machine only; docs/visualization.md).
`heli_launch` (or `./heli launch`) starts the same processes without the launch tools.
"""

import atexit
import os
import shutil
from datetime import datetime

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnShutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from heli_runtime.namespaces import check_namespace
from heli_runtime.param_schema import declared
from heli_runtime.signing import create_run_key
from launch import LaunchDescription

from heli_bringup.stack_parameters import KEY_HOLDERS, READERS  # hold the key; verify what they read
from heli_bringup.vehicles import plant_settings, remappings

# Launch arguments that set one parameter on every node, over the parameter file: (name, description).
STACK_WIDE = (
    ('stream_reliability', 'QoS reliability of the data streams: reliable or best_effort'),
    ('rt_priority', 'SCHED_FIFO priority 1-99 (0: normal scheduling; docs/realtime.md)'),
    ('gc_mode', 'auto, or freeze: gc.freeze() after start-up, collection between callbacks'),
    ('cpu_affinity', "CPUs of every node, like '1' or '0-1' ('': every CPU)"),
)
# (package, executable), in start order: the plant last, so that its first lockstep tick finds its peers
# subscribed (it retransmits an unanswered tick anyway).
EXECUTABLES = (('heli_sim', 'sensor_noise'), ('heli_control', 'reference_generator'),
               ('heli_control', 'rise_controller'), ('heli_sim', 'plant_simulator'))
LOG_LEVELS = ('debug', 'info', 'warn', 'error', 'fatal')


def _argument(context, name, choices=None):
    """A launch argument's text, checked against `choices` (one line naming the argument and the value)."""
    text = LaunchConfiguration(name).perform(context)
    if choices is not None and text not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(choices)}, got {text!r}")
    return text


def _stack_wide(context):
    """The stack-wide parameter values given as launch arguments, checked against the declarations."""
    overrides = {}
    for name, _ in STACK_WIDE:
        text = LaunchConfiguration(name).perform(context)
        if not text:
            continue
        spec = declared('heli_sim', 'plant_simulator')[name]
        value = int(text) if spec.type == 'integer' and text.lstrip('-').isdigit() else text
        reason = spec.check(value)
        if reason:
            raise ValueError(reason)
        overrides[name] = value
    sim_time = _argument(context, 'use_sim_time', ('', 'true', 'false'))
    if sim_time:
        overrides['use_sim_time'] = sim_time == 'true'
    return overrides


def _launch_key(namespace=''):
    """A fresh key for this launch, the vehicle's: (its file, the action that removes it at shutdown). The
    directory is private (0700); removed at shutdown, and at exit should the shutdown event not come."""
    tag = namespace.strip('/').replace('/', '_')
    directory, key_file = create_run_key(f'heli_launch_key_{tag + "_" if tag else ""}')
    atexit.register(shutil.rmtree, directory, True)
    remove = RegisterEventHandler(OnShutdown(on_shutdown=lambda event, context: shutil.rmtree(directory, True)))
    return key_file, remove


def _recorder(context, namespace, timing, reliability, log_level):
    """heli_record under the vehicle's namespace and clock, matching the stack's timing and stream
    reliability."""
    output = _argument(context, 'record_dir')
    if not output:
        tag = namespace.strip('/').replace('/', '_')
        output = f"bags/heli_{tag + '_' if tag else ''}{datetime.now().strftime('%Y%m%d_%H%M%S')}"
    if os.path.exists(output):
        raise ValueError(f'record_dir: exists (the bag folder must be new): {output!r}')
    arguments = ['-o', output, '--timing', timing] + (['--stamp-source', 'clock'] if timing == 'lockstep' else [])
    return Node(package='heli_bags', executable='heli_record', name='heli_recorder', namespace=namespace or None,
                output='screen', remappings=remappings(namespace), arguments=arguments,
                parameters=[{'stream_reliability': reliability, 'true_state_last': timing == 'lockstep'}],
                ros_arguments=['--log-level', log_level])


def _live_viewer(context, namespace, reliability, log_level):
    """heli_foxglove under the vehicle's namespace and clock, subscribing with the stack's reliability."""
    port = _argument(context, 'live_port')
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f'live_port: expected a TCP port 0-65535, got {port!r}')
    return Node(package='heli_viz', executable='heli_foxglove', name='heli_foxglove', namespace=namespace or None,
                output='screen', remappings=remappings(namespace),
                parameters=[{'host': _argument(context, 'live_host'), 'port': int(port),
                             'stream_reliability': reliability}],
                ros_arguments=['--log-level', log_level])


def _nodes(context):
    # Everything is checked before the first action: a bad argument starts nothing.
    namespace = check_namespace(_argument(context, 'namespace'))
    params_file = LaunchConfiguration('params_file').perform(context)
    if not os.path.isfile(params_file):
        raise ValueError(f'params_file: not a file: {params_file!r}')
    overrides = _stack_wide(context)
    log_level = _argument(context, 'log_level', LOG_LEVELS)
    auth = _argument(context, 'command_auth', ('on', 'off'))
    key_file = _argument(context, 'command_key_file')
    record = _argument(context, 'record', ('true', 'false')) == 'true'
    live = _argument(context, 'live', ('true', 'false')) == 'true'
    # Observers of the stack, started before its nodes, with its timing and stream reliability (the
    # parameter file's, or the launch arguments').
    plant = plant_settings(params_file) if record or live else {}
    timing = plant.get('timing_mode') or _argument(context, 'timing')
    reliability = overrides.get('stream_reliability') or plant.get('stream_reliability', 'reliable')
    observers = ([_recorder(context, namespace, timing, reliability, log_level)] if record else []) + (
        [_live_viewer(context, namespace, reliability, log_level)] if live else [])
    actions, keyed = [], {}
    if auth == 'on':
        if not key_file:
            key_file, remove = _launch_key(namespace)
            actions.append(remove)
        keyed = {'command_key_file': key_file}
    # Observed: in lockstep, tick 0 waits for each observer's subscription beside the noise node's.
    per_node = {node: {**keyed, **({'command_auth': auth} if node in READERS else {})} for node in KEY_HOLDERS}
    if observers:
        per_node['plant_simulator']['lockstep_start_subscribers'] = 1 + len(observers)
    actions += observers
    for package, executable in EXECUTABLES:
        given = {**overrides, **per_node.get(executable, {})}
        actions.append(Node(package=package, executable=executable, name=executable, output='screen',
                            namespace=namespace or None, remappings=remappings(namespace),
                            parameters=[params_file] + ([given] if given else []),
                            ros_arguments=['--log-level', log_level]))
    return actions


def generate_launch_description():
    config = os.path.join(get_package_share_directory('heli_bringup'), 'config')
    # A launch argument's default is a list of text and substitutions that are concatenated.
    default_params = [os.path.join(config, 'stack_'), LaunchConfiguration('timing'), '.yaml']
    return LaunchDescription([
        DeclareLaunchArgument('timing', default_value='realtime', choices=['realtime', 'lockstep'],
                              description='timing mode of the default parameter file config/stack_<timing>.yaml'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS parameter file of the four nodes '
                                          '(default: config/stack_<timing>.yaml)'),
        DeclareLaunchArgument('command_auth', default_value='on', choices=['on', 'off'],
                              description='on: every stream signed and verified (a key per launch unless '
                                          'command_key_file is given); off: unauthenticated (the readers warn)'),
        DeclareLaunchArgument('command_key_file', default_value='',
                              description='the command key (mode 0600, 32 bytes; ./heli keygen PATH); empty: '
                                          'one made for this launch and removed at shutdown'),
        DeclareLaunchArgument('use_sim_time', default_value='',
                              description='true or false on every node (default: as the parameter file says)'),
        DeclareLaunchArgument('log_level', default_value='info', description='log level of every node: '
                                                                             + ', '.join(LOG_LEVELS)),
        DeclareLaunchArgument('namespace', default_value='',
                              description='every node under this namespace (e.g. veh1), with its own /clock '
                                          '(<namespace>/clock) and command key: one vehicle of several on a '
                                          'domain; empty: the root namespace'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='true: record the stack (heli_record, same namespace) into record_dir'),
        DeclareLaunchArgument('record_dir', default_value='',
                              description='the bag folder record:=true creates (must not exist); empty: '
                                          'bags/heli_<namespace>_<date>_<time>'),
        DeclareLaunchArgument('live', default_value='false', choices=['true', 'false'],
                              description='true: serve the stack live to Foxglove (heli_foxglove) on '
                                          'ws://live_host:live_port'),
        DeclareLaunchArgument('live_host', default_value='127.0.0.1',
                              description='address the live server binds to (127.0.0.1: this machine only)'),
        DeclareLaunchArgument('live_port', default_value='8765', description='TCP port of the live server'),
        *(DeclareLaunchArgument(name, default_value='', description=f'{text} on every node (default: as the '
                                                                     'parameter file says)')
          for name, text in STACK_WIDE),
        OpaqueFunction(function=_nodes),
    ])
