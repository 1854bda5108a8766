"""ros2 launch heli_bringup heli_stack.launch.py [timing:=realtime|lockstep] [params_file:=...]
                                              [command_auth:=on|off] [command_key_file:=PATH]
                                              [use_sim_time:=true|false] [log_level:=info|...]
                                              [stream_reliability:=reliable|best_effort]
                                              [rt_priority:=N] [gc_mode:=auto|freeze]

The four nodes of the heli stack as separate processes. Their parameters come from one ROS parameter file:
by default the paper's scenario in the chosen timing mode, config/stack_<timing>.yaml of this package
(realtime: runs until stopped; lockstep: the plant owns /clock and stops after the scenario's 100
simulated seconds). `params_file:=` replaces that file, and then the file alone decides the timing mode
(`timing` only picks the default file); a params_file that is not a file is refused before any node
starts (launch_ros itself would only warn and start the nodes on their built-in defaults).

Servo commands are authenticated by default: with `command_auth:=on` and no `command_key_file`, the launch
makes a key for this launch only (a private directory, the file mode 0600), gives it to the controller
(which signs) and the plant (which verifies), and removes it when the launch shuts down. `command_auth:=off`
is the explicit opt-out: the plant obeys any writer and says so (WARN at start and on /diagnostics).
`heli_launch` (or `./heli launch`) starts the same processes without the launch tools.
"""

import atexit
import os
import shutil

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnShutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from heli_runtime.param_schema import declared
from heli_runtime.signing import create_run_key
from launch import LaunchDescription

# Launch arguments that set one parameter on every node, over the parameter file: (name, description).
STACK_WIDE = (
    ('stream_reliability', 'QoS reliability of the data streams: reliable or best_effort'),
    ('rt_priority', 'SCHED_FIFO priority 1-99 (0: normal scheduling; docs/realtime.md)'),
    ('gc_mode', 'auto, or freeze: gc.freeze() after start-up, collection between callbacks'),
)
# (package, executable), in start order: the plant last, so that its first lockstep tick finds its peers
# subscribed (it retransmits an unanswered tick anyway).
EXECUTABLES = (('heli_sim', 'sensor_noise'), ('heli_control', 'reference_generator'),
               ('heli_control', 'rise_controller'), ('heli_sim', 'plant_simulator'))
# The nodes that hold the command key: the controller signs, the plant verifies.
KEY_HOLDERS = ('rise_controller', 'plant_simulator')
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


def _launch_key():
    """A fresh key for this launch: (its file, the action that removes it at shutdown). The directory is
    private (0700); removed at shutdown, and at exit should the shutdown event not come."""
    directory, key_file = create_run_key('heli_launch_key_')
    atexit.register(shutil.rmtree, directory, True)
    remove = RegisterEventHandler(OnShutdown(on_shutdown=lambda event, context: shutil.rmtree(directory, True)))
    return key_file, remove


def _nodes(context):
    params_file = LaunchConfiguration('params_file').perform(context)
    if not os.path.isfile(params_file):
        raise ValueError(f'params_file: not a file: {params_file!r}')
    overrides = _stack_wide(context)
    log_level = _argument(context, 'log_level', LOG_LEVELS)
    auth = _argument(context, 'command_auth', ('on', 'off'))
    key_file = _argument(context, 'command_key_file')
    actions, keyed = [], {}
    if auth == 'on':
        if not key_file:
            key_file, remove = _launch_key()
            actions.append(remove)
        keyed = {'command_key_file': key_file}
    per_node = {'plant_simulator': {**keyed, 'command_auth': auth}, 'rise_controller': keyed}
    for package, executable in EXECUTABLES:
        given = {**overrides, **per_node.get(executable, {})}
        actions.append(Node(package=package, executable=executable, name=executable, output='screen',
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
                              description='on: servo commands signed and verified (a key per launch unless '
                                          'command_key_file is given); off: unauthenticated (the plant warns)'),
        DeclareLaunchArgument('command_key_file', default_value='',
                              description='the command key (mode 0600, 32 bytes; ./heli keygen PATH); empty: '
                                          'one made for this launch and removed at shutdown'),
        DeclareLaunchArgument('use_sim_time', default_value='',
                              description='true or false on every node (default: as the parameter file says)'),
        DeclareLaunchArgument('log_level', default_value='info', description='log level of every node: '
                                                                             + ', '.join(LOG_LEVELS)),
        *(DeclareLaunchArgument(name, default_value='', description=f'{text} on every node (default: as the '
                                                                     'parameter file says)')
          for name, text in STACK_WIDE),
        OpaqueFunction(function=_nodes),
    ])
