"""Start kinematics_node with the shipped parameters file, optionally with the demo publisher.

    ros2 launch manip_kinematics kinematics.launch.py
    ros2 launch manip_kinematics kinematics.launch.py description:=ur5e demo:=true
    ros2 launch manip_kinematics kinematics.launch.py params_file:=/path/to/my.params.yaml

``description`` overrides the one in the parameters file; the demo publishes on the same
``joint_states`` for the same description.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("manip_kinematics")
    default_params = os.path.join(share, "config", "kinematics_node.params.yaml")
    description = LaunchConfiguration("description")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="Parameters file of kinematics_node."),
        DeclareLaunchArgument("description", default_value="angular_3dof",
                              description="YAML description path or bundled name."),
        DeclareLaunchArgument("demo", default_value="false",
                              description="Also run joint_state_demo for the same description."),
        DeclareLaunchArgument("echo_period", default_value="0.0",
                              description="Log a one-line summary of the outputs this often (s); 0 = off."),
        Node(
            package="manip_kinematics",
            executable="kinematics_node",
            name="manip_kinematics",
            output="screen",
            parameters=[LaunchConfiguration("params_file"),
                        {"description": description, "echo_period": LaunchConfiguration("echo_period")}],
        ),
        Node(
            package="manip_kinematics",
            executable="joint_state_demo",
            name="joint_state_demo",
            output="screen",
            parameters=[{"description": description}],
            condition=IfCondition(LaunchConfiguration("demo")),
        ),
    ])
