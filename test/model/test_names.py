"""
Joint names that are not topic-name tokens.

The mapping rule, checked against rclpy's own topic-name validation, and the node with such names
from a YAML file and from the robot_description topic (it starts, publishes on the mapped topics,
keeps the real names in joint_efforts, and a description whose topics cannot exist never kills a
running node).
"""

from __future__ import annotations

import copy
import random

from conftest import assert_outputs_match, ConstantAcceleration, expected_outputs, wait_for_outputs
from manip_kinematics.model.description import bundled_descriptions, load_description
from manip_kinematics.model.names import MAX_TOKEN_LENGTH, topic_tokens
from manip_kinematics.ros.messages import MESSAGE_TYPES
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.output_table import output_topics
from rclpy.expand_topic_name import expand_topic_name
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_topic_name import validate_topic_name
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

#: Names legal in URDF and YAML but not as topic tokens, and a valid name they collide with.
AWKWARD = ['joint-1', 'joint_1', 'elbow joint', 'épaule', '1st', '~tool']
#: Their tokens, worked out by hand from the rule in manip_kinematics/model/names.py.
AWKWARD_TOKENS = ['joint_1_2', 'joint_1', 'elbow_joint', 'j_paule', 'j1st', 'j_tool']
SAMPLES = 20
TOLERANCE = 1e-7
FUZZ_SEED = 20261215
FUZZ_NAMES = 400


def rclpy_accepts(relative: str, namespace: str = '/arm') -> bool:
    """Check a relative topic name, then its expanded full name, by rclpy's validation."""
    try:
        validate_topic_name(relative)
        validate_full_topic_name(expand_topic_name(relative, 'manip_kinematics', namespace))
    except Exception:  # rclpy raises InvalidTopicNameException
        return False
    return True


# --- the rule ----------------------------------------------------------------------------------


def test_awkward_names_map_to_the_tokens_of_the_documented_rule():
    assert topic_tokens(AWKWARD) == tuple(AWKWARD_TOKENS)


def test_rclpy_refuses_the_raw_names_and_accepts_the_mapped_ones():
    refused = [name for name in AWKWARD if not rclpy_accepts(contract.REACTIONS_PREFIX + name)]
    assert refused == ['joint-1', 'elbow joint', 'épaule', '1st', '~tool']
    for token in topic_tokens(AWKWARD):
        assert rclpy_accepts(contract.REACTIONS_PREFIX + token), token


def test_valid_names_are_kept_as_they_are():
    names = ['shoulder_pan_joint', '_hidden', 'A1', 'x' * MAX_TOKEN_LENGTH]
    assert topic_tokens(names) == tuple(names)


def test_collisions_take_the_first_free_suffix_in_chain_order():
    assert topic_tokens(['a b', 'a-b', 'a_b_2', 'a/b']) == ('a_b', 'a_b_3', 'a_b_2', 'a_b_4')


def test_long_names_are_cut_and_stay_distinct():
    long_a, long_b = 'é' + 'a' * 300, 'é' + 'a' * 299 + 'b'
    tokens = topic_tokens([long_a, long_b])
    assert tokens == (
        'j_' + 'a' * (MAX_TOKEN_LENGTH - 2),
        'j_' + 'a' * (MAX_TOKEN_LENGTH - 2) + '_2',
    )


def test_random_names_always_map_to_distinct_names_rclpy_accepts():
    rng = random.Random(FUZZ_SEED)
    alphabet = 'abcXYZ019_-~ /{}.é肩\t\u200b' + ''.join(
        chr(rng.randrange(0x80, 0x3000)) for _ in range(20)
    )
    for _ in range(FUZZ_NAMES // 20):
        names = list(
            {''.join(rng.choice(alphabet) for _ in range(rng.randrange(1, 12))) for _ in range(20)}
        )
        names += [names[0].replace('-', '_')]  # a likely collision with a mapped name
        names = list(dict.fromkeys(names))
        tokens = topic_tokens(names)
        assert len(set(tokens)) == len(tokens), names
        for name, token in zip(names, tokens):
            assert rclpy_accepts(contract.REACTIONS_PREFIX + token), (name, token)


# --- the node ----------------------------------------------------------------------------------


def awkward_description(tmp_path):
    """ur5e with its joints renamed to AWKWARD (the model is unchanged)."""
    data = yaml.safe_load(bundled_descriptions()['ur5e'].read_text(encoding='utf-8'))
    data = copy.deepcopy(data)
    data['name'] = 'ur5e'
    for joint, name in zip(data['joints'], AWKWARD):
        joint['name'] = name
    path = tmp_path / 'awkward.yaml'
    path.write_text(yaml.safe_dump(data, allow_unicode=True), encoding='utf-8')
    return path


def test_node_with_awkward_joint_names_publishes_on_the_mapped_topics(ros, tmp_path):
    path = awkward_description(tmp_path)
    node = ros.kinematics_node(description=str(path))
    robot = node.robot
    assert robot.joint_names == tuple(AWKWARD)
    reactions = [
        t.name for t in node.published_topics if t.name.startswith(contract.REACTIONS_PREFIX)
    ]
    assert reactions == [contract.REACTIONS_PREFIX + t for t in AWKWARD_TOKENS]

    motion = ConstantAcceleration(
        [0.1, -1.2, 1.4, -0.5, 1.2, 0.3],
        [0.3, -0.2, 0.4, 0.5, -0.6, 0.7],
        [1.0, -0.5, 0.8, -1.2, 0.6, 2.0],
    )
    messages, last = motion.messages(list(AWKWARD), 1000.0, SAMPLES)
    topics = output_topics(robot)
    collector = ros.collector([(t.name, MESSAGE_TYPES[t.type]) for t in topics])
    pub = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and collector.connected())
    ros.feed(node, pub, messages)
    assert wait_for_outputs(ros, node, collector)
    # Pinocchio's values are keyed by joint name; the topics carry the hand-mapped tokens.
    by_name = expected_outputs(load_description('ur5e'), *motion.at(last))
    expected = {}
    for key, value in by_name.items():
        for plain, token in zip(load_description('ur5e').joint_names, AWKWARD_TOKENS):
            if key == contract.REACTIONS_PREFIX + plain:
                key = contract.REACTIONS_PREFIX + token
        expected[key] = value
    assert_outputs_match(collector, robot, expected, last, TOLERANCE)
    assert list(collector.last(contract.EFFORTS_TOPIC).name) == AWKWARD


def chain_urdf(joint_names):
    """Return a serial chain base -> l0 -> l1 ... of revolute joints with the given names."""
    links = ['<link name="base"/>']
    joints = []
    parent = 'base'
    for k, name in enumerate(joint_names):
        child = f'l{k}'
        links.append(
            f'<link name="{child}"><inertial><origin xyz="0 0 0.1"/><mass value="1"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
        joints.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/>'
            '<origin xyz="0 0 0.2"/><axis xyz="0 1 0"/></joint>'
        )
        parent = child
    return '<?xml version="1.0"?><robot name="chain">' + ''.join(links + joints) + '</robot>'


def latched_publisher(ros, topic):
    qos = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    return ros.node('robot_state_publisher').create_publisher(String, topic, qos)


def test_urdf_with_awkward_joint_names_on_the_topic_starts_the_node(ros):
    topic = ros.namespace + '/robot_description'
    latched_publisher(ros, topic).publish(String(data=chain_urdf(AWKWARD)))
    node = ros.kinematics_node(robot_description_topic=topic, base_link='base', tip_link='l5')
    assert ros.wait_for(lambda: node.robot is not None)
    assert node.robot.joint_names == tuple(AWKWARD)
    reactions = [
        t.name for t in node.published_topics if t.name.startswith(contract.REACTIONS_PREFIX)
    ]
    assert reactions == [contract.REACTIONS_PREFIX + t for t in AWKWARD_TOKENS]


def test_a_urdf_whose_topics_cannot_exist_never_kills_the_waiting_node(ros):
    """
    A URDF whose topics cannot exist never kills the waiting node.

    Under a namespace of 145 characters, reactions/<100 characters> passes rmw's 247-character
    limit: the node says so and keeps waiting; a usable URDF afterwards starts it.
    """
    from manip_kinematics.ros.node import KinematicsNode
    from rclpy.parameter import Parameter

    namespace = ros.namespace + '/' + 'n' * (144 - len(ros.namespace))
    topic = ros.namespace + '/robot_description'
    node = ros.add(
        KinematicsNode(
            context=ros.context,
            namespace=namespace,
            parameter_overrides=[
                Parameter('robot_description_topic', value=topic),
                Parameter('base_link', value='base'),
                Parameter('tip_link', value='l0'),
            ],
        )
    )
    source = latched_publisher(ros, topic)
    assert ros.wait_for(lambda: source.get_subscription_count() > 0)
    source.publish(String(data=chain_urdf(['j' * MAX_TOKEN_LENGTH])))
    assert ros.wait_for(lambda: 'invalid' in node.diagnostic_values()[0][1])
    assert node.robot is None and node.published_topics == []
    source.publish(String(data=chain_urdf(['short'])))  # positive control: the node still listens
    assert ros.wait_for(lambda: node.robot is not None)
    assert node.robot.joint_names == ('short',)
    assert len(node.published_topics) > 0
