"""
Start kinematics_node on a bundled arm or on a real robot's URDF; optionally the demo, RSP, RViz.

A bundled arm (YAML description), with the demo publisher and robot_state_publisher:

    ros2 launch manip_kinematics kinematics.launch.py description:=ur5e demo:=true rsp:=true

A real robot, beside its bringup (which runs robot_state_publisher and publishes the URDF on
``robot_description``, transient local), in RViz:

    ros2 launch manip_kinematics kinematics.launch.py robot_description_topic:=robot_description \
        base_link:=base_link tip_link:=tool0 rviz:=true

A URDF file (robot_state_publisher reads the same file with ``rsp:=true``), a tool 0.1 m along
the flange's z axis, two arms side by side:

    ros2 launch manip_kinematics kinematics.launch.py urdf_path:=my_arm.urdf base_link:=base \
        tip_link:=flange tip_offset:='[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]' rsp:=true
    ros2 launch manip_kinematics kinematics.launch.py namespace:=left frame_prefix:=left/ ...

Launch arguments override the parameters file (``params_file``), each with the node's own
default, so a source set here and in the file is the one set here. The URDF source is
``urdf_path`` (a file) or ``robot_description_topic`` (a topic, ``robot_description`` beside a
robot_state_publisher), each with ``base_link`` and ``tip_link``; with neither, ``description``
(a YAML file or bundled name). ``tip_offset`` is ``[x, y, z, roll, pitch, yaw]``, every number
with a decimal point (launch_ros refuses a list that mixes ints and floats). ``off_chain_links``:
``error``, ``ignore`` or ``lump`` for links that hang off the chain on moving joints (fingers).
``namespace`` puts every node (and their relative topics) under it; ``use_sim_time`` and
``frame_prefix`` go to every node that takes them (robot_state_publisher prefixes its frames the
same way, so every frame_id the node publishes is in the TF tree). With ``rsp:=true``,
robot_state_publisher reads ``urdf``: by default ``urdf_path`` when given, else the bundled
``urdf/<description>.urdf``. ``rviz:=true`` opens RViz with ``rviz_config`` (by default the
shipped ``rviz/manip_kinematics.rviz``, whose topics are those of the empty namespace), its fixed
frame ``frame_prefix`` + ``base_link`` (``base`` for a YAML description). ``lifecycle:=true``
runs the managed ``kinematics_lifecycle_node`` instead, with the same parameters: it waits,
unconfigured, for ``ros2 lifecycle set /<namespace>/manip_kinematics configure`` and
``activate``. Names are passed as
strings (``tip_link:=1`` stays the link ``'1'``); other values are typed by YAML
(``echo_period:=1`` is an integer, which the node takes as 1.0).

Written against launch 3.4 and launch_ros 0.26 (Jazzy) by reading their source, branch jazzy of
ros2/launch and ros2/launch_ros (neither is installable here without apt ROS):
``launch_ros.actions.Node(package, executable, name, namespace, output, parameters, arguments,
condition)``, ``launch_ros.parameter_descriptions.ParameterValue(value, value_type=str)``,
``launch.substitutions.FileContent``, ``IfElseSubstitution(condition, if_value, else_value)`` and
``EqualsSubstitution(left, right)``. ``test/test_launch.py`` checks the arguments and the node
parameters statically and feeds the values they give to a real node.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import (
    EqualsSubstitution,
    FileContent,
    IfElseSubstitution,
    LaunchConfiguration,
)
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

#: The launch arguments: name, default, description (a default of None is set below).
ARGUMENTS = (
    ('params_file', None, 'Parameters file of kinematics_node (keyed /**).'),
    ('description', 'angular_3dof',
     'YAML description path or bundled name; unused with urdf_path or robot_description_topic.'),
    ('urdf_path', '', "The robot's URDF file ('' = unused)."),
    ('robot_description_topic', '',
     "Topic of the robot's URDF, e.g. robot_description (robot_state_publisher latches it "
     "there); '' = unused."),
    ('base_link', '', 'URDF: first link of the chain (required with a URDF source).'),
    ('tip_link', '', 'URDF: last link of the chain; its origin (+ tip_offset) is M.'),
    ('tip_offset', '[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]',
     'URDF: gripper frame in the tip link, [x, y, z, roll, pitch, yaw], each with a decimal '
     'point.'),
    ('off_chain_links', 'error', 'URDF: links off the chain on moving joints: error|ignore|lump.'),
    ('namespace', '', "Namespace of every node started here ('' = none)."),
    ('use_sim_time', 'false', 'Use /clock time in every node started here.'),
    ('frame_prefix', '', 'Prefix of every frame_id (node, robot_state_publisher), e.g. left/.'),
    ('echo_period', '0.0', 'Log a one-line summary of the outputs this often (s); 0 = off.'),
    ('demo', 'false', 'Also run joint_state_demo for the same description.'),
    ('rsp', 'false', 'Also run robot_state_publisher with the URDF (for RViz, Foxglove).'),
    ('urdf', None, 'URDF for robot_state_publisher (default: urdf_path, else the bundled one).'),
    ('lifecycle', 'false',
     'Run kinematics_lifecycle_node (unconfigured until ros2 lifecycle set ... configure).'),
    ('rviz', 'false', 'Also open RViz with rviz_config.'),
    ('rviz_config', None, 'RViz configuration (default: the shipped manip_kinematics.rviz).'),
)


def generate_launch_description():
    share = get_package_share_directory('manip_kinematics')
    description = LaunchConfiguration('description')
    urdf_path = LaunchConfiguration('urdf_path')
    namespace = LaunchConfiguration('namespace')
    use_sim_time = LaunchConfiguration('use_sim_time')
    frame_prefix = ParameterValue(LaunchConfiguration('frame_prefix'), value_type=str)
    description_name = ParameterValue(description, value_type=str)
    bundled_urdf = [os.path.join(share, 'urdf', ''), description, '.urdf']
    base_link = LaunchConfiguration('base_link')
    # RViz's fixed frame: the chain's base (the bundled descriptions' is base), prefixed
    fixed_frame = [LaunchConfiguration('frame_prefix'),
                   IfElseSubstitution(EqualsSubstitution(base_link, ''), 'base', base_link)]
    defaults = {
        'params_file': os.path.join(share, 'config', 'kinematics_node.params.yaml'),
        'urdf': IfElseSubstitution(EqualsSubstitution(urdf_path, ''), bundled_urdf, urdf_path),
        'rviz_config': os.path.join(share, 'rviz', 'manip_kinematics.rviz'),
    }
    arguments = [
        DeclareLaunchArgument(name, default_value=defaults[name] if default is None else default,
                              description=text)
        for name, default, text in ARGUMENTS
    ]
    return LaunchDescription(
        arguments + [
            Node(
                package='manip_kinematics',
                executable=IfElseSubstitution(LaunchConfiguration('lifecycle'),
                                              'kinematics_lifecycle_node', 'kinematics_node'),
                name='manip_kinematics',
                namespace=namespace,
                output='screen',
                parameters=[
                    LaunchConfiguration('params_file'),
                    {
                        'description': description_name,
                        'urdf_path': ParameterValue(urdf_path, value_type=str),
                        'robot_description_topic': ParameterValue(
                            LaunchConfiguration('robot_description_topic'), value_type=str),
                        'base_link': ParameterValue(base_link, value_type=str),
                        'tip_link': ParameterValue(LaunchConfiguration('tip_link'),
                                                   value_type=str),
                        'tip_offset': LaunchConfiguration('tip_offset'),
                        'off_chain_links': ParameterValue(LaunchConfiguration('off_chain_links'),
                                                          value_type=str),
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
            Node(
                package='rviz2',
                executable='rviz2',
                name='rviz2',
                namespace=namespace,
                output='screen',
                arguments=['-d', LaunchConfiguration('rviz_config'), '-f', fixed_frame],
                parameters=[{'use_sim_time': use_sim_time}],
                condition=IfCondition(LaunchConfiguration('rviz')),
            ),
        ]
    )
