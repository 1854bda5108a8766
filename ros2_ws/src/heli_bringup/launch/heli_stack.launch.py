"""ros2 launch heli_bringup heli_stack.launch.py [timing:=realtime|lockstep] [params_file:=...]
                                              [stream_reliability:=reliable|best_effort]
                                              [rt_priority:=N] [gc_mode:=auto|freeze]

The four nodes of the heli stack as separate processes. Their parameters come from one ROS parameter file:
by default the paper's scenario in the chosen timing mode, config/stack_<timing>.yaml of this package
(realtime: runs until stopped; lockstep: the plant owns /clock and stops after the scenario's 100
simulated seconds). `params_file:=` replaces that file, and then the file alone decides the timing mode
(`timing` only picks the default file); a params_file that is not a file is refused before any node
starts (launch_ros itself would only warn and start the nodes on their built-in defaults).
`heli_launch` (or `./heli launch`) starts the same processes without the launch tools.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from heli_runtime.param_schema import declared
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


def _nodes(context):
    params_file = LaunchConfiguration('params_file').perform(context)
    if not os.path.isfile(params_file):
        raise ValueError(f'params_file: not a file: {params_file!r}')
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
    parameters = [params_file] + ([overrides] if overrides else [])
    return [Node(package=package, executable=executable, name=executable, output='screen',
                 parameters=parameters)
            for package, executable in EXECUTABLES]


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
        *(DeclareLaunchArgument(name, default_value='', description=f'{text} on every node (default: as the '
                                                                     'parameter file says)')
          for name, text in STACK_WIDE),
        OpaqueFunction(function=_nodes),
    ])
