"""ros2 launch heli_bringup heli_stack.launch.py [timing:=realtime|lockstep] [params_file:=...]
                                              [stream_reliability:=reliable|best_effort]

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

from heli_common.param_schema import declared
from launch import LaunchDescription

STREAM_RELIABILITY = declared('heli_sim', 'plant_simulator')['stream_reliability'].choices
# (package, executable), in start order: the plant last, so that its first lockstep tick finds its peers
# subscribed (it retransmits an unanswered tick anyway).
EXECUTABLES = (('heli_sim', 'sensor_noise'), ('heli_control', 'reference_generator'),
               ('heli_control', 'rise_controller'), ('heli_sim', 'plant_simulator'))


def _nodes(context):
    params_file = LaunchConfiguration('params_file').perform(context)
    if not os.path.isfile(params_file):
        raise ValueError(f'params_file: not a file: {params_file!r}')
    parameters = [params_file]
    reliability = LaunchConfiguration('stream_reliability').perform(context)
    if reliability:
        if reliability not in STREAM_RELIABILITY:
            raise ValueError(f'stream_reliability: {reliability!r} is not one of {", ".join(STREAM_RELIABILITY)}')
        parameters.append({'stream_reliability': reliability})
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
        DeclareLaunchArgument('stream_reliability', default_value='',
                              description='QoS reliability of the data streams of every node: reliable or '
                                          'best_effort (default: as the parameter file says)'),
        OpaqueFunction(function=_nodes),
    ])
