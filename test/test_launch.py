"""
The launch file.

launch_ros is not installable here (no apt ROS), so it is checked statically: its AST against the
Jazzy API of launch_ros and launch, as read in their source (branch jazzy of ros2/launch_ros and
ros2/launch), and its node parameters against the nodes' declarations. The values a launch argument
gives a node are emulated with launch_ros's rule and fed to a real node. Where launch_ros is
installed (apt Jazzy), the launch description is also built.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path
import py_compile

from manip_kinematics.model.description import RigidBody
from manip_kinematics.ros.demo import JointStateDemo
from manip_kinematics.ros.node import KinematicsNode
from manip_kinematics.ros.params import OUTPUT_SPECS, payload_specs, SOURCE_SPECS, stream_specs
from manip_kinematics.stream.joint_stream import StreamConfig
import pytest
from rclpy.parameter import Parameter
import yaml

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / 'launch' / 'kinematics.launch.py'
PARAMS_FILE = ROOT / 'config' / 'kinematics_node.params.yaml'

#: launch_ros.actions.Node.__init__ on jazzy: its own keywords, plus those of ExecuteProcess
#: (``output``) and Action (``condition``) that this file uses.
NODE_KEYWORDS = {
    'executable',
    'package',
    'name',
    'namespace',
    'exec_name',
    'parameters',
    'remappings',
    'ros_arguments',
    'arguments',
    'output',
    'condition',
}
#: What the file may import, as found on jazzy (launch 3.4, launch_ros 0.26).
JAZZY_NAMES = {
    'launch': {'LaunchDescription'},
    'launch.actions': {'DeclareLaunchArgument'},
    'launch.conditions': {'IfCondition'},
    'launch.substitutions': {'LaunchConfiguration', 'FileContent', 'PathJoinSubstitution'},
    'launch_ros.actions': {'Node'},
    'launch_ros.parameter_descriptions': {'ParameterValue'},
    'ament_index_python.packages': {'get_package_share_directory'},
    'os': None,
}
#: robot_state_publisher's parameters (src/robot_state_publisher.cpp, 3.3.3: Jazzy's release).
RSP_PARAMETERS = {
    'robot_description',
    'publish_frequency',
    'frame_prefix',
    'ignore_timestamp',
    'use_sim_time',
}
REQUIRED_ARGUMENTS = {
    'params_file',
    'description',
    'namespace',
    'use_sim_time',
    'frame_prefix',
    'echo_period',
    'demo',
    'rsp',
    'urdf',
}


def tree() -> ast.Module:
    return ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))


def calls(module: ast.AST, name: str) -> list[ast.Call]:
    return [
        n
        for n in ast.walk(module)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == name
    ]


def string_argument(call: ast.Call) -> str:
    assert (
        call.args
        and isinstance(call.args[0], ast.Constant)
        and isinstance(call.args[0].value, str)
    ), ast.dump(call)
    return call.args[0].value


def keyword(call: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def declared_arguments() -> dict[str, ast.expr | None]:
    return {
        string_argument(c): keyword(c, 'default_value')
        for c in calls(tree(), 'DeclareLaunchArgument')
    }


def nodes() -> dict[str, ast.Call]:
    out = {}
    for call in calls(tree(), 'Node'):
        executable = keyword(call, 'executable')
        assert isinstance(executable, ast.Constant)
        out[executable.value] = call
    return out


def local_assignments() -> dict[str, ast.expr]:
    return {
        n.targets[0].id: n.value
        for n in ast.walk(tree())
        if isinstance(n, ast.Assign) and len(n.targets) == 1 and isinstance(n.targets[0], ast.Name)
    }


def resolve(expr: ast.expr) -> ast.expr:
    """Follow a local variable to the expression assigned to it."""
    assigned = local_assignments()
    while isinstance(expr, ast.Name) and expr.id in assigned:
        expr = assigned[expr.id]
    return expr


def parameter_dict(call: ast.Call) -> dict[str, ast.expr]:
    parameters = keyword(call, 'parameters')
    assert isinstance(parameters, ast.List)
    dicts = [p for p in parameters.elts if isinstance(p, ast.Dict)]
    assert len(dicts) == 1
    return {k.value: resolve(v) for k, v in zip(dicts[0].keys, dicts[0].values)}


def kinematics_parameter_names() -> set[str]:
    specs = (
        SOURCE_SPECS
        + OUTPUT_SPECS
        + stream_specs(StreamConfig)
        + payload_specs(RigidBody.massless())
    )
    return {s.name for s in specs} | {'use_sim_time'}


# --- static checks ----------------------------------------------------------------------------


def test_launch_file_compiles_and_returns_every_argument_and_node_it_makes(tmp_path):
    """
    Check what ``ros2 launch`` runs: ``generate_launch_description()``, called with no argument.

    It returns the launch description that is run; a DeclareLaunchArgument or Node made
    anywhere but in the returned LaunchDescription's list would do nothing.
    """
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    module = tree()
    entry = [n for n in module.body
             if isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description']
    assert len(entry) == 1, 'no top-level generate_launch_description()'
    arguments = entry[0].args
    assert not (arguments.posonlyargs or arguments.args or arguments.vararg
                or arguments.kwonlyargs or arguments.kwarg), 'it must take no argument'
    returns = [n for n in ast.walk(entry[0]) if isinstance(n, ast.Return)]
    assert len(returns) == 1 and returns[0].value is not None
    returned = resolve(returns[0].value)
    assert isinstance(returned, ast.Call) and isinstance(returned.func, ast.Name)
    assert returned.func.id == 'LaunchDescription' and len(returned.args) == 1
    entities = resolve(returned.args[0])
    assert isinstance(entities, ast.List)
    listed = [resolve(e) for e in entities.elts]
    for kind in ('DeclareLaunchArgument', 'Node'):
        made = calls(module, kind)
        assert made, kind
        assert all(any(call is e for e in listed) for call in made), f'a {kind} not returned'
    assert len(listed) == len(calls(module, 'DeclareLaunchArgument')) + len(nodes())


def test_launch_file_imports_only_what_jazzy_has():
    for node in ast.walk(tree()):
        if isinstance(node, ast.ImportFrom):
            assert node.module in JAZZY_NAMES, node.module
            allowed = JAZZY_NAMES[node.module]
            assert allowed is not None and {a.name for a in node.names} <= allowed, node.module
        elif isinstance(node, ast.Import):
            assert all(a.name in JAZZY_NAMES for a in node.names)


def test_launch_arguments_are_declared_and_every_configuration_is_one_of_them():
    declared = declared_arguments()
    assert REQUIRED_ARGUMENTS <= set(declared), REQUIRED_ARGUMENTS - set(declared)
    used = {string_argument(c) for c in calls(tree(), 'LaunchConfiguration')}
    assert used <= set(declared), used - set(declared)
    assert set(declared) <= used, set(declared) - used  # no argument that does nothing


def test_nodes_use_only_jazzy_keywords_and_all_take_the_namespace():
    found = nodes()
    assert set(found) == {'kinematics_node', 'joint_state_demo', 'robot_state_publisher'}
    for executable, call in found.items():
        assert {k.arg for k in call.keywords} <= NODE_KEYWORDS, executable
        namespace = resolve(keyword(call, 'namespace'))
        assert (
            isinstance(namespace, ast.Call) and string_argument(namespace) == 'namespace'
        ), executable


def test_kinematics_node_parameters_exist_in_params_py():
    given = set(parameter_dict(nodes()['kinematics_node']))
    assert given <= kinematics_parameter_names(), given - kinematics_parameter_names()
    assert {'description', 'frame_prefix', 'echo_period', 'use_sim_time'} <= given


def test_demo_parameters_are_declared_by_the_demo(ros):
    given = set(parameter_dict(nodes()['joint_state_demo']))
    demo = ros.add(JointStateDemo(context=ros.context, namespace=ros.namespace))
    assert given <= set(demo.list_parameters([], 0).names), given


def test_robot_state_publisher_gets_the_urdf_and_the_same_frame_prefix():
    rsp = nodes()['robot_state_publisher']
    given = parameter_dict(rsp)
    assert set(given) <= RSP_PARAMETERS
    assert ast.dump(given['frame_prefix']) == ast.dump(
        parameter_dict(nodes()['kinematics_node'])['frame_prefix']
    )
    urdf = given['robot_description']
    assert (
        ast.unparse(urdf)
        == "ParameterValue(FileContent(LaunchConfiguration('urdf')), value_type=str)"
    )
    default = declared_arguments()['urdf']
    assert "'urdf'" in ast.unparse(default) and "'.urdf'" in ast.unparse(default)
    assert (ROOT / 'urdf' / 'angular_3dof.urdf').is_file()  # the default description's
    condition = ast.unparse(keyword(rsp, 'condition'))
    assert condition == "IfCondition(LaunchConfiguration('rsp'))"


# --- launch values into a real node -----------------------------------------------------------


def launch_values(arguments: dict[str, str]) -> dict[str, object]:
    """
    Return what kinematics_node gets from the launch file for these argument values.

    What kinematics_node gets from the launch file's parameter dict for these argument values
    (defaults for the others): launch_ros (utilities/evaluate_parameters.py) ``yaml.safe_load``s a
    substitution's text, and ``ParameterValue(..., value_type=str)`` keeps it a string.
    """
    defaults = {
        k: (v.value if isinstance(v, ast.Constant) else None)
        for k, v in declared_arguments().items()
    }
    values = {}
    for name, expr in parameter_dict(nodes()['kinematics_node']).items():
        text_type = isinstance(expr, ast.Call) and expr.func.id == 'ParameterValue'
        inner = resolve(expr.args[0]) if text_type else expr
        argument = string_argument(inner)
        text = arguments.get(argument, defaults[argument])
        values[name] = text if text_type else yaml.safe_load(text or "''")
    return values


@pytest.mark.parametrize(
    'arguments',
    [
        {},
        {'echo_period': '1', 'use_sim_time': 'true', 'description': 'ur5e'},
        {
            'frame_prefix': '1',
            'description': 'cartesian_3dof',
        },  # a string that YAML would make an int
        {'frame_prefix': 'true'},
    ],
)
def test_launch_argument_values_start_the_node(ros, arguments):
    values = launch_values(arguments)
    node = ros.add(
        KinematicsNode(
            context=ros.context,
            namespace=ros.namespace,
            cli_args=['--ros-args', '--params-file', str(PARAMS_FILE)],
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
    )
    assert node.robot.name == values['description']
    assert node.get_parameter('frame_prefix').value == arguments.get('frame_prefix', '')
    assert node.get_parameter('echo_period').value == float(arguments.get('echo_period', '0'))


@pytest.mark.skipif(
    importlib.util.find_spec('launch_ros') is None, reason='launch_ros is not installed here'
)
def test_launch_description_builds_with_launch_ros():
    spec = importlib.util.spec_from_file_location('kinematics_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    from launch_ros.actions import Node

    description = module.generate_launch_description()
    assert len([e for e in description.entities if isinstance(e, Node)]) == 3
