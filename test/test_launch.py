"""
The launch file, built and its values fed to real nodes.

Neither launch nor launch_ros is installable here (no apt ROS, no wheels), so the launch file is
built against stand-ins of the Jazzy API it uses (:class:`JazzyLaunch`), each with the signature
and the evaluation rule read in the source, branch jazzy of ros2/launch (3.4) and
ros2/launch_ros (0.26): ``LaunchConfiguration`` (the argument's value, else its default),
``IfElseSubstitution`` (the condition typed as a bool), ``EqualsSubstitution`` (booleans and
floats compared as such, else the text), ``FileContent``, ``IfCondition`` ('true'/'1',
'false'/'0', else an error), ``ParameterValue(value_type=str)`` (the text), and launch_ros's rule
for the other values of a parameter dict (``yaml.safe_load`` of the text; a list of one type).
A keyword that the Jazzy signature does not have is a TypeError, as it would be there. The
values each node gets are then checked against the nodes' declared parameters and given to a
real kinematics_node. Where launch_ros is installed (apt Jazzy), the real launch description is
also built.
"""

from __future__ import annotations

from collections.abc import Iterator
import importlib.util
import math
from pathlib import Path
import py_compile
import sys
import types
from typing import Any

from manip_kinematics.model.description import RigidBody
from manip_kinematics.ros.demo import JointStateDemo
from manip_kinematics.ros.lifecycle_node import KinematicsLifecycleNode
from manip_kinematics.ros.node import KinematicsNode
from manip_kinematics.ros.params import OUTPUT_SPECS, payload_specs, SOURCE_SPECS, stream_specs
from manip_kinematics.stream.joint_stream import StreamConfig
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
import yaml

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / 'launch' / 'kinematics.launch.py'
PARAMS_FILE = ROOT / 'config' / 'kinematics_node.params.yaml'
UR5E_URDF = ROOT / 'urdf' / 'ur5e.urdf'

#: robot_state_publisher's parameters (src/robot_state_publisher.cpp, 3.3.3: Jazzy's release).
RSP_PARAMETERS = {
    'robot_description',
    'publish_frequency',
    'frame_prefix',
    'ignore_timestamp',
    'use_sim_time',
}
#: rviz2's: only ROS's own (rviz_common/src/rviz_common/ros_integration/ros_node_abstraction.cpp
#: declares none); its configuration comes by ``-d FILE``.
RVIZ_PARAMETERS = {'use_sim_time'}
REQUIRED_ARGUMENTS = {
    'params_file', 'description', 'urdf_path', 'robot_description_topic', 'base_link',
    'tip_link', 'tip_offset', 'off_chain_links', 'namespace', 'use_sim_time', 'frame_prefix',
    'echo_period', 'demo', 'rsp', 'urdf', 'rviz', 'rviz_config', 'lifecycle',
}


# --- the Jazzy API the file uses, as read in launch and launch_ros (branch jazzy) ------------


def perform(value: Any, context: dict[str, str]) -> str:
    """Return the text of ``value``: a str, a substitution, or a list of them (concatenated)."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return ''.join(perform(v, context) for v in value)
    return value.perform(context)


def _is_bool(text: str) -> bool:
    return text.lower() in ('true', 'false', '1', '0')


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class JazzyLaunch:
    """Stand-ins of the launch and launch_ros names the file imports (see the module doc)."""

    def __init__(self, share: Path) -> None:
        self.share = share
        self.used: set[str] = set()  # every LaunchConfiguration's name
        self.made: list[Any] = []  # every DeclareLaunchArgument and Node, as made
        jazzy = self

        class LaunchConfiguration:

            def __init__(self, variable_name: str, *, default: Any = None) -> None:
                self.name, self.default = variable_name, default
                jazzy.used.add(variable_name)

            def perform(self, context: dict[str, str]) -> str:
                if self.name in context:
                    return context[self.name]
                if self.default is None:
                    raise KeyError(f'launch configuration {self.name!r} does not exist')
                return perform(self.default, context)

        class EqualsSubstitution:

            def __init__(self, left: Any, right: Any) -> None:
                self.left, self.right = left, right

            def perform(self, context: dict[str, str]) -> str:
                left, right = perform(self.left, context), perform(self.right, context)
                if _is_bool(left) and _is_bool(right):
                    same = (left.lower() in ('true', '1')) == (right.lower() in ('true', '1'))
                elif _is_float(left) and _is_float(right):
                    same = math.isclose(float(left), float(right))
                else:
                    same = left == right
                return str(same).lower()

        class IfElseSubstitution:

            def __init__(self, condition: Any, if_value: Any = '', else_value: Any = '') -> None:
                if if_value == else_value == '':
                    raise RuntimeError('One of if_value and else_value must be specified')
                self.condition, self.if_value, self.else_value = condition, if_value, else_value

            def perform(self, context: dict[str, str]) -> str:
                condition = yaml.safe_load(perform(self.condition, context))
                if not isinstance(condition, bool):
                    raise ValueError(f'condition {condition!r} is not a bool')
                return perform(self.if_value if condition else self.else_value, context)

        class FileContent:

            def __init__(self, path: Any) -> None:
                self.path = path

            def perform(self, context: dict[str, str]) -> str:
                return Path(perform(self.path, context)).read_text()

        class IfCondition:

            def __init__(self, predicate_expression: Any) -> None:
                self.expression = predicate_expression

            def evaluate(self, context: dict[str, str]) -> bool:
                text = perform(self.expression, context).strip().lower()
                if text not in ('true', '1', 'false', '0'):
                    raise ValueError(f'invalid condition expression {text!r}')
                return text in ('true', '1')

        class ParameterValue:

            def __init__(self, value: Any, *, value_type: Any = None) -> None:
                assert value_type is str, 'only value_type=str is emulated'
                self.value = value

            def evaluate(self, context: dict[str, str]) -> str:
                return perform(self.value, context)

        class DeclareLaunchArgument:

            def __init__(self, name: str, *, default_value: Any = None,
                         description: str | None = None, choices: list[str] | None = None
                         ) -> None:
                self.name, self.default_value, self.choices = name, default_value, choices
                jazzy.made.append(self)

        class Node:

            def __init__(self, *, executable: Any, package: str | None = None,
                         name: str | None = None, namespace: Any = None,
                         exec_name: Any = None, parameters: list[Any] | None = None,
                         remappings: Any = None, ros_arguments: Any = None,
                         arguments: list[Any] | None = None, output: str = 'log',
                         condition: Any = None) -> None:
                self.executable, self.package, self.name = executable, package, name
                self.namespace, self.parameters = namespace, parameters or []
                self.arguments, self.condition = arguments or [], condition
                jazzy.made.append(self)

        class LaunchDescription:

            def __init__(self, initial_entities: Any = None, *,
                         deprecated_reason: str | None = None) -> None:
                self.entities = list(initial_entities or [])

        self.names = {
            'launch': {'LaunchDescription': LaunchDescription},
            'launch.actions': {'DeclareLaunchArgument': DeclareLaunchArgument},
            'launch.conditions': {'IfCondition': IfCondition},
            'launch.substitutions': {
                'EqualsSubstitution': EqualsSubstitution, 'FileContent': FileContent,
                'IfElseSubstitution': IfElseSubstitution,
                'LaunchConfiguration': LaunchConfiguration,
            },
            'launch_ros': {},
            'launch_ros.actions': {'Node': Node},
            'launch_ros.parameter_descriptions': {'ParameterValue': ParameterValue},
            'ament_index_python': {},
            'ament_index_python.packages': {
                'get_package_share_directory': self._share_directory},
        }
        self.Node, self.ParameterValue = Node, ParameterValue

    def _share_directory(self, package: str) -> str:
        assert package == 'manip_kinematics', package
        return str(self.share)

    def modules(self) -> dict[str, types.ModuleType]:
        out = {}
        for name, attributes in self.names.items():
            module = types.ModuleType(name)
            module.__dict__.update(attributes)
            out[name] = module
        return out


class Built:
    """The launch description built for some argument values (:func:`build`)."""

    def __init__(self, jazzy: JazzyLaunch, description: Any, arguments: dict[str, str]) -> None:
        self.jazzy = jazzy
        self.entities = list(description.entities)
        self.declared = {e.name: e for e in description.entities
                         if type(e).__name__ == 'DeclareLaunchArgument'}
        unknown = set(arguments) - set(self.declared)
        assert not unknown, f'not launch arguments: {unknown}'
        self.context: dict[str, str] = {}
        for name, argument in self.declared.items():  # in order, as launch declares them
            if name in arguments:
                self.context[name] = arguments[name]
            elif argument.default_value is not None:
                self.context[name] = perform(argument.default_value, self.context)
        self.nodes = {perform(e.executable, self.context): e for e in description.entities
                      if isinstance(e, jazzy.Node)}

    def starts(self, executable: str) -> bool:
        condition = self.nodes[executable].condition
        return condition is None or condition.evaluate(self.context)

    def namespace(self, executable: str) -> str:
        return perform(self.nodes[executable].namespace, self.context)

    def arguments(self, executable: str) -> list[str]:
        return [perform(a, self.context) for a in self.nodes[executable].arguments]

    def parameters(self, executable: str) -> tuple[list[str], dict[str, Any]]:
        """Return the parameter files and the parameter values ``executable`` gets, in order."""
        files, values = [], {}
        for entry in self.nodes[executable].parameters:
            if not isinstance(entry, dict):
                files.append(perform(entry, self.context))
                continue
            for name, value in entry.items():
                values[name] = self._value(name, value)
        return files, values

    def _value(self, name: str, value: Any) -> Any:
        """launch_ros's evaluate_parameter_dict (utilities/evaluate_parameters.py, jazzy)."""
        if isinstance(value, self.jazzy.ParameterValue):
            return value.evaluate(self.context)
        if isinstance(value, (bool, int, float)):
            return value
        text = perform(value, self.context) or "''"
        loaded = yaml.safe_load(text)
        if isinstance(loaded, list):
            if not loaded or any(type(v) is not type(loaded[0]) for v in loaded):
                raise TypeError(f'{name}: expected a non-empty sequence of items of one type')
            return tuple(loaded)
        assert type(loaded) in (bool, int, float, str), (name, loaded)
        return loaded


@pytest.fixture
def build(monkeypatch) -> Iterator[Any]:
    """Return a builder: keyword arguments (launch argument values) to the built description."""
    jazzy = JazzyLaunch(ROOT)
    with monkeypatch.context() as patch:  # the stand-ins only while the file imports them
        for name, stand_in in jazzy.modules().items():
            patch.setitem(sys.modules, name, stand_in)
        spec = importlib.util.spec_from_file_location('kinematics_launch_under_test', LAUNCH_FILE)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)

    def built(**arguments: str) -> Built:
        return Built(jazzy, module.generate_launch_description(), arguments)

    yield built


def kinematics_parameter_names() -> set[str]:
    specs = (
        SOURCE_SPECS
        + OUTPUT_SPECS
        + stream_specs(StreamConfig)
        + payload_specs(RigidBody.massless())
    )
    return {s.name for s in specs} | {'use_sim_time'}


def start_node(ros: Any, launched: Built) -> KinematicsNode:
    """Start a real kinematics_node with what the launch file gives it (file, then values)."""
    files, values = launched.parameters('kinematics_node')
    cli = ['--ros-args'] + [arg for f in files for arg in ('--params-file', f)]
    return ros.add(KinematicsNode(
        context=ros.context, namespace=ros.namespace, cli_args=cli,
        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))


def test_launch_file_compiles_and_returns_every_argument_and_node_it_makes(build, tmp_path):
    """
    Check what ``ros2 launch`` runs: ``generate_launch_description()``, called with no argument.

    It returns the launch description that is run; a DeclareLaunchArgument or Node made
    anywhere but in the returned LaunchDescription's list would do nothing.
    """
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    built = build()
    made = built.jazzy.made
    assert any(isinstance(m, built.jazzy.Node) for m in made), 'no Node made'
    assert len(made) > len(built.nodes), 'no DeclareLaunchArgument made'
    missing = [m for m in made if not any(m is e for e in built.entities)]
    assert missing == [], 'made but not returned'
    assert len(built.entities) == len(made)


# --- the description itself -------------------------------------------------------------------


def test_every_argument_is_declared_used_and_has_a_default(build):
    launched = build()
    assert REQUIRED_ARGUMENTS <= set(launched.declared), REQUIRED_ARGUMENTS - set(
        launched.declared)
    assert launched.jazzy.used == set(launched.declared)  # none that does nothing, none unknown
    assert all(a.default_value is not None for a in launched.declared.values())


def test_by_default_only_the_node_starts_on_the_bundled_arm_with_the_shipped_parameters(build):
    launched = build()
    assert set(launched.nodes) == {
        'kinematics_node', 'joint_state_demo', 'robot_state_publisher', 'rviz2'}
    assert [e for e in launched.nodes if launched.starts(e)] == ['kinematics_node']
    files, values = launched.parameters('kinematics_node')
    assert files == [str(PARAMS_FILE)]
    assert values['description'] == 'angular_3dof' and values['urdf_path'] == ''


def test_every_node_takes_the_namespace_and_its_parameters_exist(build, ros):
    launched = build(namespace='left', demo='true', rsp='true', rviz='true')
    assert all(launched.starts(e) for e in launched.nodes)
    assert {launched.namespace(e) for e in launched.nodes} == {'left'}
    given = set(launched.parameters('kinematics_node')[1])
    assert given <= kinematics_parameter_names(), given - kinematics_parameter_names()
    demo = ros.add(JointStateDemo(context=ros.context, namespace=ros.namespace))
    assert set(launched.parameters('joint_state_demo')[1]) <= set(
        demo.list_parameters([], 0).names)
    assert set(launched.parameters('robot_state_publisher')[1]) <= RSP_PARAMETERS
    assert set(launched.parameters('rviz2')[1]) <= RVIZ_PARAMETERS


def test_robot_state_publisher_reads_the_bundled_urdf_or_the_nodes_file(build):
    bundled = build(description='ur5e', rsp='true')
    rsp = bundled.parameters('robot_state_publisher')[1]
    assert rsp['robot_description'] == UR5E_URDF.read_text()
    own = build(urdf_path=str(ROOT / 'test' / 'data' / 'urdf' / 'features.urdf'), rsp='true')
    assert own.parameters('robot_state_publisher')[1]['robot_description'] == (
        ROOT / 'test' / 'data' / 'urdf' / 'features.urdf').read_text()
    explicit = build(urdf_path=str(UR5E_URDF), urdf=str(ROOT / 'urdf' / 'angular_3dof.urdf'))
    assert explicit.parameters('robot_state_publisher')[1]['robot_description'] == (
        ROOT / 'urdf' / 'angular_3dof.urdf').read_text()


def test_robot_state_publisher_and_rviz_take_the_same_prefix_and_clock(build):
    launched = build(frame_prefix='left/', use_sim_time='true', rsp='true', rviz='true')
    node = launched.parameters('kinematics_node')[1]
    rsp = launched.parameters('robot_state_publisher')[1]
    assert node['frame_prefix'] == rsp['frame_prefix'] == 'left/'
    assert node['use_sim_time'] is rsp['use_sim_time'] is True
    assert launched.parameters('rviz2')[1] == {'use_sim_time': True}


def test_rviz_opens_the_shipped_configuration_or_the_one_given_fixed_on_the_base(build):
    assert build(rviz='true').arguments('rviz2') == [
        '-d', str(ROOT / 'rviz' / 'manip_kinematics.rviz'), '-f', 'base']
    assert (ROOT / 'rviz' / 'manip_kinematics.rviz').is_file()
    assert build(rviz_config='my.rviz', base_link='base_link', frame_prefix='left/').arguments(
        'rviz2') == ['-d', 'my.rviz', '-f', 'left/base_link']


def test_a_tip_offset_with_an_integer_is_refused_as_launch_ros_would(build):
    with pytest.raises(TypeError, match='tip_offset: expected a non-empty sequence'):
        build(tip_offset='[0, 0, 0.1, 0, 0, 0]').parameters('kinematics_node')


# --- launch values into a real node -----------------------------------------------------------


@pytest.mark.parametrize(
    'arguments',
    [
        {},
        {'echo_period': '1', 'use_sim_time': 'true', 'description': 'ur5e'},
        {'frame_prefix': '1', 'description': 'cartesian_3dof'},  # YAML would make 1 an int
        {'frame_prefix': 'true'},
    ],
)
def test_launch_argument_values_start_the_node_on_a_description(build, ros, arguments):
    node = start_node(ros, build(**arguments))
    assert node.robot.name == arguments.get('description', 'angular_3dof')
    assert node.get_parameter('frame_prefix').value == arguments.get('frame_prefix', '')
    assert node.get_parameter('echo_period').value == float(arguments.get('echo_period', '0'))
    assert node.get_parameter('use_sim_time').value is (
        arguments.get('use_sim_time', 'false') == 'true')


def test_launch_arguments_start_the_node_on_a_urdf_file_with_a_tip_offset(build, ros):
    node = start_node(ros, build(
        urdf_path=str(UR5E_URDF), base_link='base', tip_link='tool0',
        tip_offset='[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]', frame_prefix='arm1/'))
    robot = node.robot
    assert robot.joint_names[0] == 'shoulder_pan_joint' and robot.dof == 6
    assert robot.gripper.name == 'tool0_gripper'
    assert list(node.get_parameter('tip_offset').value) == [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]
    frames = {t.name: t.frame_id for t in node.published_topics}
    assert frames['gripper/twist_local_stamped'] == 'arm1/tool0_gripper'


def test_launch_arguments_start_the_node_on_the_robot_description_topic(build, ros):
    """The usual bringup: robot_state_publisher latches the URDF on robot_description."""
    node = start_node(ros, build(robot_description_topic='robot_description',
                                 base_link='base', tip_link='tool0'))
    assert node.robot is None  # waits for the topic
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    rsp = ros.node('robot_state_publisher').create_publisher(String, 'robot_description', latched)
    rsp.publish(String(data=UR5E_URDF.read_text()))
    assert ros.wait_for(lambda: node.robot is not None)
    assert node.robot.dof == 6 and node.robot.gripper.name == 'tool0'


def test_lifecycle_true_runs_the_managed_node_with_the_same_values(build, ros):
    launched = build(lifecycle='true', urdf_path=str(UR5E_URDF), base_link='base',
                     tip_link='tool0')
    assert 'kinematics_lifecycle_node' in launched.nodes
    assert 'kinematics_node' not in launched.nodes
    files, values = launched.parameters('kinematics_lifecycle_node')
    node = ros.add(KinematicsLifecycleNode(
        context=ros.context, namespace=ros.namespace,
        cli_args=['--ros-args'] + [a for f in files for a in ('--params-file', f)],
        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))
    assert node.configured_robot is None  # unconfigured until a manager says configure
    node.trigger_configure()
    assert node.configured_robot.dof == 6


@pytest.mark.skipif(
    importlib.util.find_spec('launch_ros') is None, reason='launch_ros is not installed here'
)
def test_launch_description_builds_with_launch_ros():
    spec = importlib.util.spec_from_file_location('kinematics_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    from launch_ros.actions import Node

    description = module.generate_launch_description()
    assert len([e for e in description.entities if isinstance(e, Node)]) == 4


# --- the RViz configuration -------------------------------------------------------------------

#: The display classes rviz/manip_kinematics.rviz uses, as ros2/rviz (branch jazzy) names them in
#: rviz_default_plugins/plugins_description.xml (and rviz_common's Group), with the message type
#: each subscribes to.
RVIZ_DISPLAYS = {
    'rviz_default_plugins/Grid': None,
    'rviz_default_plugins/RobotModel': None,
    'rviz_default_plugins/TF': None,
    'rviz_default_plugins/TwistStamped': 'geometry_msgs/msg/TwistStamped',
    'rviz_default_plugins/AccelStamped': 'geometry_msgs/msg/AccelStamped',
    'rviz_default_plugins/Wrench': 'geometry_msgs/msg/WrenchStamped',
    'rviz_common/Group': None,
}


def rviz_displays(displays: list[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    for display in displays:
        yield display
        yield from rviz_displays(display.get('Displays', []))


def test_the_rviz_configuration_shows_the_outputs_on_their_topics_and_types():
    from manip_kinematics.model.description import load_description
    from manip_kinematics.wire.output_table import external_topics, output_topics

    config = yaml.safe_load((ROOT / 'rviz' / 'manip_kinematics.rviz').read_text())
    displays = list(rviz_displays(config['Visualization Manager']['Displays']))
    assert {d['Class'] for d in displays} <= set(RVIZ_DISPLAYS)
    types = {}
    for name in ('angular_3dof', 'ur5e'):
        robot = load_description(name)
        types.update({'/' + t.name: t.type
                      for t in output_topics(robot) + external_topics(robot)})
    shown = {}
    for display in displays:
        wanted = RVIZ_DISPLAYS[display['Class']]
        if wanted is not None:
            topic = display['Topic']['Value']
            assert types.get(topic) == wanted, (display['Name'], topic)
            shown[topic] = display['Class']
    assert {'/gripper/twist_stamped', '/gripper/accel_stamped', '/gripper/external_wrench',
            '/reactions/theta1', '/reactions/wrist_3_joint'} <= set(shown)
    model = next(d for d in displays if d['Class'] == 'rviz_default_plugins/RobotModel')
    assert model['Description Topic']['Value'] == '/robot_description'
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'
