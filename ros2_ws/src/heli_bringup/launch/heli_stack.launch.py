"""ros2 launch heli_bringup heli_stack.launch.py [params_file:=...] [timing:=realtime|lockstep]

The four nodes of the heli stack as separate processes, on a full ROS 2 install. Parameters come from a
ROS parameter file (default: config/stack_realtime.yaml, the paper's scenario; config/stack_lockstep.yaml
for lockstep). Here, without `launch`, `heli_launch` does the same.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('heli_bringup'), 'config')
    params_file = LaunchConfiguration('params_file')
    timing = LaunchConfiguration('timing')
    default_params = PathJoinSubstitution([config, ['stack_', timing, '.yaml']])
    nodes = [
        Node(package=package, executable=executable, name=executable, output='screen',
             parameters=[params_file])
        for package, executable in (('heli_sim', 'sensor_noise'), ('heli_control', 'reference_generator'),
                                    ('heli_control', 'rise_controller'), ('heli_sim', 'plant_simulator'))
    ]
    return LaunchDescription([
        DeclareLaunchArgument('timing', default_value='realtime', choices=['realtime', 'lockstep'],
                              description='timing mode: picks config/stack_<timing>.yaml'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS parameter file for the four nodes'),
        *nodes,
    ])
