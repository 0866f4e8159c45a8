"""
Start kinematics_node with the shipped parameters file.

Optionally also the demo publisher, and robot_state_publisher with the arm's URDF so that RViz
or Foxglove show the arm and its frames.

    ros2 launch manip_kinematics kinematics.launch.py
    ros2 launch manip_kinematics kinematics.launch.py description:=ur5e demo:=true rsp:=true
    ros2 launch manip_kinematics kinematics.launch.py \
        namespace:=left frame_prefix:=left/ demo:=true rsp:=true
    ros2 launch manip_kinematics kinematics.launch.py params_file:=my.params.yaml echo_period:=1

Launch arguments override the parameters file. ``description`` names the arm for every node: the
demo publishes its joints on the same ``joint_states``, and with ``rsp:=true``
robot_state_publisher reads ``urdf`` (by default the bundled ``urdf/<description>.urdf``) and
publishes TF with the same ``frame_prefix`` as the node, so every frame_id the node publishes is
in the TF tree. ``namespace`` puts all three nodes (and their relative topics) under it;
``use_sim_time`` goes to all three. Values arrive typed by YAML (``echo_period:=1`` is an integer,
which the node takes as 1.0); names are passed as strings.

Written against launch_ros and launch on Jazzy by reading their source (launch_ros is not
installable without apt ROS): ``launch_ros.actions.Node(package, executable, name, namespace,
output, parameters, condition)``, ``launch_ros.parameter_descriptions.ParameterValue(value,
value_type=str)``, ``launch.substitutions.FileContent``. ``test/test_launch.py`` checks the
argument names and node parameters statically.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import FileContent, LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    share = get_package_share_directory('manip_kinematics')
    default_params = os.path.join(share, 'config', 'kinematics_node.params.yaml')
    description = LaunchConfiguration('description')
    namespace = LaunchConfiguration('namespace')
    use_sim_time = LaunchConfiguration('use_sim_time')
    frame_prefix = ParameterValue(LaunchConfiguration('frame_prefix'), value_type=str)
    description_name = ParameterValue(description, value_type=str)
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=default_params,
                description='Parameters file of kinematics_node (keyed /**).',
            ),
            DeclareLaunchArgument(
                'description',
                default_value='angular_3dof',
                description='YAML description path or bundled name.',
            ),
            DeclareLaunchArgument(
                'namespace',
                default_value='',
                description="Namespace of every node started here ('' = none).",
            ),
            DeclareLaunchArgument(
                'use_sim_time',
                default_value='false',
                description='Use /clock time in every node started here.',
            ),
            DeclareLaunchArgument(
                'frame_prefix',
                default_value='',
                description='Prefix of every frame_id (node, robot_state_publisher), e.g. left/.',
            ),
            DeclareLaunchArgument(
                'echo_period',
                default_value='0.0',
                description='Log a one-line summary of the outputs this often (s); 0 = off.',
            ),
            DeclareLaunchArgument(
                'demo',
                default_value='false',
                description='Also run joint_state_demo for the same description.',
            ),
            DeclareLaunchArgument(
                'rsp',
                default_value='false',
                description='Also run robot_state_publisher with the URDF (for RViz, Foxglove).',
            ),
            DeclareLaunchArgument(
                'urdf',
                default_value=[os.path.join(share, 'urdf', ''), description, '.urdf'],
                description="URDF for robot_state_publisher (default: the bundled arm's).",
            ),
            Node(
                package='manip_kinematics',
                executable='kinematics_node',
                name='manip_kinematics',
                namespace=namespace,
                output='screen',
                parameters=[
                    LaunchConfiguration('params_file'),
                    {
                        'description': description_name,
                        'frame_prefix': frame_prefix,
                        'echo_period': LaunchConfiguration('echo_period'),
                        'use_sim_time': use_sim_time,
                    },
                ],
            ),
            Node(
                package='manip_kinematics',
                executable='joint_state_demo',
                name='joint_state_demo',
                namespace=namespace,
                output='screen',
                parameters=[{'description': description_name, 'use_sim_time': use_sim_time}],
                condition=IfCondition(LaunchConfiguration('demo')),
            ),
            Node(
                package='robot_state_publisher',
                executable='robot_state_publisher',
                name='robot_state_publisher',
                namespace=namespace,
                output='screen',
                parameters=[
                    {
                        'robot_description': ParameterValue(
                            FileContent(LaunchConfiguration('urdf')), value_type=str
                        ),
                        'frame_prefix': frame_prefix,
                        'use_sim_time': use_sim_time,
                    }
                ],
                condition=IfCondition(LaunchConfiguration('rsp')),
            ),
        ]
    )
