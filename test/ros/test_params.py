"""
Parameters that work anywhere: the params file under any name, integers for doubles.

The params file under any node name and namespace, and integer values for double parameters
(YAML types ``1`` as an integer: ``-p max_age:=1``, ``max_age: 1`` in a params file,
``echo_period:=1`` from a launch argument, ``ros2 param set ... 1``).
"""

from __future__ import annotations

import math
from pathlib import Path

from conftest import run_node_process
from manip_kinematics.ros.node import KinematicsNode
from manip_kinematics.ros.params import (
    integer_widening,
    LONGEST_DURATION_S,
    OUTPUT_SPECS,
    ParameterError,
    ParameterSpec,
    PROCESS_NOISE,
    SOURCE_SPECS,
    stream_specs,
    widened,
)
from manip_kinematics.stream.joint_stream import StreamConfig
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
import yaml

ROOT = Path(__file__).resolve().parents[2]
PARAMS_FILE = ROOT / 'config' / 'kinematics_node.params.yaml'
RENAMED = ['-r', '__ns:=/arm', '-r', '__node:=other']
PLACEMENT_ROUNDING = 1e-12  # m: a sum of two placements, to rounding


def flatten(mapping, prefix=''):
    for key, value in mapping.items():
        if isinstance(value, dict):
            yield from flatten(value, f'{prefix}{key}.')
        else:
            yield f'{prefix}{key}', value


def shipped_values() -> dict:
    ((key, body),) = yaml.safe_load(PARAMS_FILE.read_text()).items()
    return dict(flatten(body['ros__parameters']))


def plain_node(ros, params_file: Path):
    """
    Return a plain rclpy node, renamed and namespaced on its command line.

    That declares whatever parameters the file gives it (so it has only those that applied to it).
    """
    from rclpy.node import Node

    return ros.add(
        Node(
            'kinematics',
            context=ros.context,
            automatically_declare_parameters_from_overrides=True,
            cli_args=['--ros-args', '--params-file', str(params_file), *RENAMED],
        )
    )


def test_shipped_params_file_applies_to_a_renamed_namespaced_node(ros):
    node = plain_node(ros, PARAMS_FILE)
    assert node.get_fully_qualified_name() == '/arm/other'
    values = shipped_values()
    assert len(values) > 20
    for name, value in values.items():
        assert node.has_parameter(name), name
        got = node.get_parameter(name).value
        assert (list(got) if isinstance(value, list) else got) == value, name


def test_a_params_file_keyed_by_node_name_does_not_apply_to_a_renamed_node(ros, tmp_path):
    """
    Positive control for the test above: the old key is ignored under another name.

    The old key (the node's default name) is ignored under another name and namespace, so the
    parameters never arrive.
    """
    body = yaml.safe_load(PARAMS_FILE.read_text())['/**']
    old = tmp_path / 'old.params.yaml'
    old.write_text(yaml.safe_dump({'manip_kinematics': body}))
    node = plain_node(ros, old)
    assert not node.has_parameter('description') and not node.has_parameter('estimator.window')


def test_kinematics_node_renamed_and_namespaced_uses_the_params_file(ros, tmp_path):
    data = yaml.safe_load(PARAMS_FILE.read_text())
    data['/**']['ros__parameters'].update(
        description='ur5e', echo_period=2.5, frame_prefix='arm1/'
    )
    path = tmp_path / 'arm.params.yaml'
    path.write_text(yaml.safe_dump(data))
    node = ros.add(
        KinematicsNode(
            context=ros.context, cli_args=['--ros-args', '--params-file', str(path), *RENAMED]
        )
    )
    assert node.get_fully_qualified_name() == '/arm/other'
    assert node.robot.name == 'ur5e'
    assert node.get_parameter('echo_period').value == 2.5
    assert {t.frame_id for t in node.published_topics if t.frame_id} >= {'arm1/base', 'arm1/tool0'}


# --- integers for doubles ---------------------------------------------------------------------

INTEGER_OVERRIDES = {
    'echo_period': 1,
    'max_age': 1,
    'reset_gap': 2,
    'diagnostics_period': 3,
    'limits.max_abs_velocity': 100,
    'payload.mass': 2,
    'payload.com': [0, 0, 1],
    'payload.inertia.ixx': 1,
    'payload.inertia.iyy': 1,
    'payload.inertia.izz': 1,
}


def assert_doubles(node, values: dict) -> None:
    for name, value in values.items():
        parameter = node.get_parameter(name)
        expected = (
            ParameterType.PARAMETER_DOUBLE_ARRAY
            if isinstance(value, list)
            else ParameterType.PARAMETER_DOUBLE
        )
        assert parameter.type_.value == expected, name
        got = list(parameter.value) if isinstance(value, list) else parameter.value
        assert got == (list(map(float, value)) if isinstance(value, list) else float(value)), name


def test_integer_values_of_double_parameters_on_the_command_line(ros):
    arguments = ['--ros-args']
    for name, value in INTEGER_OVERRIDES.items():
        text = '[' + ', '.join(map(str, value)) + ']' if isinstance(value, list) else str(value)
        arguments += ['-p', f'{name}:={text}']
    node = ros.add(
        KinematicsNode(context=ros.context, namespace=ros.namespace, cli_args=arguments)
    )
    assert_doubles(node, INTEGER_OVERRIDES)
    assert node._config.max_age == 1.0 and node._config.reset_gap == 2.0
    assert node.payload.mass == 2.0 and list(node.payload.com) == [0.0, 0.0, 1.0]


def test_integer_values_of_double_parameters_in_a_params_file(ros, tmp_path):
    path = tmp_path / 'ints.params.yaml'
    body = {'max_age': 1, 'echo_period': 1, 'payload': {'mass': 2, 'com': [0, 0, 1]}}
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': body}}))
    assert 'max_age: 1\n' in path.read_text()  # written as an integer
    node = ros.add(
        KinematicsNode(
            context=ros.context,
            namespace=ros.namespace,
            cli_args=['--ros-args', '--params-file', str(path)],
        )
    )
    assert_doubles(
        node, {'max_age': 1, 'echo_period': 1, 'payload.mass': 2, 'payload.com': [0, 0, 1]}
    )


def test_tip_offset_of_integers_is_taken_as_doubles(ros):
    urdf = ROOT / 'urdf' / 'angular_3dof.urdf'
    node = ros.add(
        KinematicsNode(
            context=ros.context,
            namespace=ros.namespace,
            cli_args=[
                '--ros-args',
                '-p',
                f'urdf_path:={urdf}',
                '-p',
                'base_link:=base',
                '-p',
                'tip_link:=gripper',
                '-p',
                'tip_offset:=[0, 0, 1, 0, 0, 0]',
            ],
        )
    )
    assert_doubles(node, {'tip_offset': [0, 0, 1, 0, 0, 0]})
    # 0.3 to the gripper link, then 1
    assert node.robot.gripper.origin[2, 3] == pytest.approx(1.3, abs=PLACEMENT_ROUNDING)


@pytest.mark.parametrize(
    ('name', 'value', 'reason'),
    [
        ('max_age', -1, 'out of range'),  # widened to -1.0, then refused by its range
        ('max_age', 'soon', 'max_age'),
        ('echo_period', True, 'echo_period'),
        ('payload.com', [0, 1], 'payload.com'),
    ],
)
def test_wrong_values_of_double_parameters_are_still_refused_at_start_up(ros, name, value, reason):
    with pytest.raises(ParameterError) as raised:
        KinematicsNode(
            context=ros.context,
            namespace=ros.namespace,
            parameter_overrides=[Parameter(name, value=value)],
        )
    assert name in str(raised.value) and reason in str(raised.value)


@pytest.mark.parametrize('name', ['max_age', 'reset_gap'])
@pytest.mark.parametrize('value', [1e308, math.inf])
def test_an_absurd_duration_is_refused_at_start_up_naming_the_parameter(ros, name, value):
    with pytest.raises(ParameterError) as raised:  # not an OverflowError out of the ns conversion
        KinematicsNode(
            context=ros.context,
            namespace=ros.namespace,
            parameter_overrides=[Parameter(name, value=value)],
        )
    assert name in str(raised.value) and 'out of range' in str(raised.value), str(raised.value)


@pytest.mark.parametrize('name', ['max_age', 'reset_gap'])
def test_an_absurd_duration_is_refused_at_run_time(ros, name):
    node = ros.kinematics_node()
    before = node.get_parameter(name).value
    result = node.set_parameters([Parameter(name, value=1e308)])[0]
    assert not result.successful and name in result.reason, result.reason
    assert node.get_parameter(name).value == before


def test_the_longest_duration_is_taken(ros):
    # (numpy path: the compiled path's int64 argument is compiled/fast_path.py's to bound)
    node = ros.kinematics_node(
        max_age=LONGEST_DURATION_S, reset_gap=LONGEST_DURATION_S, compute_path='numpy',
        **{'tool_wrench.enabled': True})
    assert node._config.max_age == node._config.reset_gap == LONGEST_DURATION_S


def test_integer_values_of_runtime_double_parameters_are_set_as_doubles(ros):
    node = ros.kinematics_node()
    results = node.set_parameters(
        [
            Parameter('echo_period', value=1),
            Parameter('payload.mass', value=3),
            Parameter('payload.com', value=[0, 0, 1]),
        ]
    )
    assert all(r.successful for r in results), [r.reason for r in results]
    assert_doubles(node, {'echo_period': 1, 'payload.mass': 3, 'payload.com': [0, 0, 1]})
    assert node._echo_period == 1.0 and node.payload.mass == 3.0


def test_integer_value_through_the_parameter_service(ros):
    """What ``ros2 param set /node echo_period 1`` sends: an integer ParameterValue."""
    node = ros.kinematics_node()
    client = ros.node('param_client').create_client(
        SetParameters, f'{node.get_fully_qualified_name()}/set_parameters'
    )
    assert ros.wait_for(client.service_is_ready)
    future = client.call_async(
        SetParameters.Request(parameters=[Parameter('echo_period', value=1).to_parameter_msg()])
    )
    assert ros.wait_for(future.done)
    result = future.result().results[0]
    assert result.successful, result.reason
    assert_doubles(node, {'echo_period': 1})


@pytest.mark.parametrize(
    ('name', 'value', 'reason'),
    [
        ('echo_period', -1, 'echo_period'),  # out of range as a double
        ('echo_period', 'often', 'type'),
        ('max_age', 1, 'read-only'),  # widened, then refused for what it is: read-only
        ('payload.mass', -2, 'out of range'),
    ],
)
def test_wrong_runtime_values_are_still_refused(ros, name, value, reason):
    node = ros.kinematics_node()
    before = node.get_parameter(name).value
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and reason in result.reason, result.reason
    assert node.get_parameter(name).value == before


def test_executable_takes_integer_doubles_from_the_command_line():
    """
    The real command line: with integers for doubles.

    The only problem reported is the bad estimator.order that stops the node (so it exits instead
    of spinning).
    """
    code, output = run_node_process(
        '--params-file', str(PARAMS_FILE), '-p', 'max_age:=1', '-p', 'echo_period:=1', '-p',
        'payload.mass:=2', '-p', 'estimator.order:=0')
    assert code == 2, output
    assert '1 problem(s)' in output and 'estimator.order' in output, output
    assert 'max_age' not in output and 'echo_period' not in output and 'Traceback' not in output


# --- the widening rule itself -----------------------------------------------------------------


def test_widened_only_turns_integers_into_doubles():
    double, array = ParameterSpec('d', 0.5, ''), ParameterSpec('a', [0.0, 0.0], '')
    assert widened(double, 1) == 1.0 and type(widened(double, 1)) is float
    assert widened(array, [1, 2]) == [1.0, 2.0]
    for value in (True, '1', 1.5, None):
        assert widened(double, value) is None, value
    assert (
        widened(array, [1, 2.5]) is None
        and widened(array, [True, False]) is None
        and widened(array, []) is None
    )
    assert widened(ParameterSpec('i', 3, ''), 4) is None  # an integer parameter stays integer
    assert widened(ParameterSpec('b', False, ''), 1) is None
    assert widened(ParameterSpec('s', '', ''), 1) is None


def test_widening_callback_leaves_other_parameters_alone():
    widen = integer_widening(OUTPUT_SPECS + SOURCE_SPECS)
    given = [
        Parameter('echo_period', value=2),
        Parameter('unknown', value=2),
        Parameter('executor', value='single'),
    ]
    out = widen(given)
    assert out[0].type_ is Parameter.Type.DOUBLE and out[0].value == 2.0
    assert out[1] is given[1] and out[2] is given[2]


def test_estimator_method_offers_savgol_and_kalman_and_only_the_process_noise_is_runtime():
    specs = {spec.name: spec for spec in stream_specs(StreamConfig)}
    method = specs['estimator.method']
    assert (method.default, method.choices) == ('savgol', ('savgol', 'kalman'))
    assert method.problem('ekf').message == "'ekf' is not one of savgol, kalman"
    assert specs[PROCESS_NOISE].default == StreamConfig().process_noise == 10.0
    assert [name for name, spec in specs.items() if not spec.read_only] == [PROCESS_NOISE]
    assert 'docs/estimation.md' in method.description


def test_shipped_params_file_sets_the_kalman_settings_to_their_defaults():
    values = shipped_values()
    assert values['estimator.method'] == 'savgol'
    assert values['estimator.kalman.process_noise'] == 10.0
    assert values['estimator.kalman.position_noise'] == 2e-6
    assert values['estimator.kalman.velocity_noise'] == 1e-3
