"""
msg_examples/: each JointState is valid for ``ros2 topic pub``.

Its expected outputs are Pinocchio's on a model built from the YAML text without the package's
loader (regenerated here), the package's core and the node fed the example give them.
"""

from __future__ import annotations

import array
from pathlib import Path

from conftest import assert_outputs_match, joint_state, output_collector, stamps, wait_for_outputs
from manip_kinematics.method.outputs import compute_outputs, wrench_arrays, WrenchFrame
from manip_kinematics.model.description import load_description
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.output_table import output_topics
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from support import generate_msg_examples as generator
import yaml

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / 'msg_examples'
ARMS = sorted(generator.EXAMPLES)
RATE_HZ = 100.0
#: Window of the default estimator plus a few samples.
SAMPLES = 20


def load(name: str) -> dict:
    return yaml.safe_load((EXAMPLES_DIR / name).read_text(encoding='utf-8'))


def fill_message(message, fields, path='message'):
    """
    Set ``fields`` into a ROS message the way ``ros2 topic pub`` does.

    As rosidl_runtime_py's set_message_fields, which is not installed here: an unknown key or a
    wrong type fails.
    """
    for key, value in fields.items():
        assert hasattr(message, key), f'{path}.{key}: no such field in {type(message).__name__}'
        current = getattr(message, key)
        if isinstance(value, dict):
            fill_message(current, value, f'{path}.{key}')
        elif isinstance(current, array.array):  # float64[] fields
            setattr(message, key, [float(v) for v in value])
        elif isinstance(current, list):  # string[] fields
            setattr(message, key, list(value))
        else:
            setattr(message, key, type(current)(value))
    return message


def expected_values(document: dict) -> dict:
    """Return the expected file as ``{topic: (linear, angular)}`` / ``{joint_efforts: effort}``."""
    out = {}
    for topic, entry in document['outputs'].items():
        if topic == contract.EFFORTS_TOPIC:
            out[topic] = np.array(entry['effort'])
        elif 'force' in entry:
            out[topic] = (np.array(entry['force']), np.array(entry['torque']))
        else:
            out[topic] = (np.array(entry['linear']), np.array(entry['angular']))
    return out


@pytest.mark.parametrize('arm', ARMS)
def test_example_is_a_joint_state_ros2_topic_pub_accepts(arm):
    document = load(f'{arm}.yaml')
    message = fill_message(JointState(), document)
    assert len(message.name) == len(message.position) == len(message.velocity) > 0
    assert message.header.stamp.sec == 0 and message.header.stamp.nanosec == 0


def test_expected_outputs_are_pinocchio_values_and_up_to_date():
    """
    Regenerating from Pinocchio gives exactly the files on disk (no stale or hand-edited file).

    The generator takes nothing from the package's loader.
    """
    from_loader = [name for name, value in vars(generator).items()
                   if getattr(value, '__module__', None) == 'manip_kinematics.model.description']
    assert not from_loader, f"the generator uses the package's loader: {from_loader}"
    for path, text in generator.files().items():
        assert path.is_file(), f'missing {path.name}: run test/generate_msg_examples.py'
        assert (
            path.read_text(encoding='utf-8') == text
        ), f'{path.name} is stale: run test/generate_msg_examples.py'


@pytest.mark.parametrize('arm', ARMS)
def test_expected_topics_are_the_output_contract_of_the_loaded_description(arm):
    """
    The generator reads names and frames from the YAML text itself; they are the topics.

    Types and frame_ids the package derives from its loaded description, in the same order.
    """
    expected = load(f'{arm}.expected.yaml')
    topics = output_topics(load_description(arm), WrenchFrame(expected['wrench_frame']))
    assert list(expected['outputs']) == [t.name for t in topics]
    for topic in topics:
        entry = expected['outputs'][topic.name]
        assert entry['type'] == topic.type, topic.name
        assert entry.get('frame_id') == topic.frame_id, topic.name


@pytest.mark.parametrize('arm', ARMS)
def test_the_core_on_the_loaded_description_gives_the_expected_values(arm):
    """The package's loader and core against the independent expected values, without DDS."""
    expected = load(f'{arm}.expected.yaml')
    robot = load_description(expected['description'])
    assert list(robot.joint_names) == expected['joints']
    outputs = compute_outputs(robot, expected['q'], expected['qd'], expected['qdd'])
    force, moment = wrench_arrays(outputs, WrenchFrame(expected['wrench_frame']))
    tolerance = expected['tolerance']
    for topic, want in expected_values(expected).items():
        if topic == contract.EFFORTS_TOPIC:
            got = (outputs.reactions.effort[0],)
            want = (want,)
        elif topic.startswith(contract.REACTIONS_PREFIX):
            i = robot.joint_names.index(topic[len(contract.REACTIONS_PREFIX):])
            got = (force[0, i], moment[0, i])
        else:
            linear, angular = contract.GRIPPER_FIELDS[topic]
            got = (getattr(outputs.gripper, linear)[0], getattr(outputs.gripper, angular)[0])
        for ours, theirs in zip(got, want):
            np.testing.assert_allclose(
                ours, theirs, rtol=0, atol=tolerance, err_msg=f'{arm} {topic}'
            )


def run_example(ros, arm, stamped):
    example, expected = load(f'{arm}.yaml'), load(f'{arm}.expected.yaml')
    node = ros.kinematics_node(
        description=expected['description'], wrench_frame=expected['wrench_frame']
    )
    robot = node.robot
    collector = output_collector(ros, robot, expected['wrench_frame'])
    pub = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and collector.connected())
    if stamped:  # the example's q and qd at advancing wall-clock stamps: qdd = 0
        messages = [
            joint_state(example['name'], s, example['position'], example['velocity'])
            for s in stamps(RATE_HZ, SAMPLES)
        ]
        last = stamps_of(messages)[-1]
    else:  # exactly what `ros2 topic pub` sends: zero stamps, the node uses receive times
        messages = [fill_message(JointState(), example) for _ in range(SAMPLES)]
        last = None
    ros.feed(node, pub, messages)
    assert wait_for_outputs(ros, node, collector)
    assert_outputs_match(
        collector,
        robot,
        expected_values(expected),
        last,
        expected['tolerance'],
        expected['wrench_frame'],
    )
    efforts = collector.last(contract.EFFORTS_TOPIC)
    want = expected['outputs'][contract.EFFORTS_TOPIC]
    assert list(efforts.name) == want['name']
    np.testing.assert_allclose(
        efforts.position, want['position'], rtol=0, atol=expected['tolerance']
    )
    np.testing.assert_allclose(
        efforts.velocity, want['velocity'], rtol=0, atol=expected['tolerance']
    )


def stamps_of(messages):
    return [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in messages]


@pytest.mark.ros
@pytest.mark.parametrize('arm', ARMS)
def test_node_fed_the_example_at_advancing_stamps_gives_the_expected_outputs(ros, arm):
    run_example(ros, arm, stamped=True)


@pytest.mark.ros
def test_node_fed_the_example_as_ros2_topic_pub_sends_it_gives_the_expected_outputs(ros):
    run_example(ros, 'angular_3dof', stamped=False)
