"""
kinematics_lifecycle_node, driven through the real lifecycle services (lifecycle_msgs).

Each transition is a ``change_state`` call from another node of the test's context, as
``ros2 lifecycle set`` makes it; the state is read back by ``get_state``. The outputs are held to
Pinocchio only where they matter here (which robot they are for); their values are the plain
node's (test_node.py), the same code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from conftest import ConstantAcceleration
from geometry_msgs.msg import TwistStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from manip_kinematics.ros.lifecycle_node import KinematicsLifecycleNode
from manip_kinematics.ros.params import ParameterError
from manip_kinematics.wire import output_table as contract
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
UR5E_URDF = ROOT / 'urdf' / 'ur5e.urdf'
ANGULAR_URDF = ROOT / 'urdf' / 'angular_3dof.urdf'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Manager:
    """The lifecycle services of one node, called from a peer as ``ros2 lifecycle`` does."""

    def __init__(self, ros: Any, node: KinematicsLifecycleNode) -> None:
        self.ros, self.node = ros, node
        peer = ros.node('lifecycle_manager')
        name = node.get_fully_qualified_name()
        self.change = peer.create_client(ChangeState, f'{name}/change_state')
        self.get = peer.create_client(GetState, f'{name}/get_state')
        assert ros.wait_for(lambda: self.change.service_is_ready() and self.get.service_is_ready())

    def _call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        assert self.ros.wait_for(future.done)
        return future.result()

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return bool(self._call(self.change, request).success)

    def state(self) -> int:
        return int(self._call(self.get, GetState.Request()).current_state.id)


def lifecycle_node(ros: Any, **parameters: Any) -> KinematicsLifecycleNode:
    return ros.add(KinematicsLifecycleNode(
        context=ros.context, namespace=ros.namespace,
        parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()]))


def publishers_of(ros: Any, topic: str) -> int:
    return ros.node('observer').count_publishers(f'{ros.namespace}/{topic}')


def outputs_flow(ros: Any, node: KinematicsLifecycleNode, joints: tuple[str, ...]) -> bool:
    """Whether joint_states given to the node now come back as gripper/twist_stamped."""
    got: list[Any] = []
    listener = ros.node('listener')
    subscription = listener.create_subscription(
        TwistStamped, contract.TWIST_STAMPED_TOPIC, got.append, 10)
    publisher = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    try:
        if not ros.wait_for(lambda: publisher.get_subscription_count() > 0
                            and subscription.get_publisher_count() > 0):
            return False
        n = len(joints)
        messages, _ = ConstantAcceleration([0.1] * n, [0.2] * n, [0.3] * n).messages(
            list(joints), 500.0, 20)
        for message in messages:
            publisher.publish(message)
        return ros.wait_for(lambda: len(got) > 0)
    finally:
        listener.destroy_subscription(subscription)


def test_it_starts_unconfigured_with_no_outputs(ros):
    node = lifecycle_node(ros, description='ur5e')
    manager = Manager(ros, node)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert node.robot is None and node.configured_robot is None
    assert publishers_of(ros, contract.TWIST_STAMPED_TOPIC) == 0


def test_configure_loads_activate_publishes_deactivate_stops_cleanup_forgets(ros):
    node = lifecycle_node(ros, description='ur5e')
    manager = Manager(ros, node)
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    assert node.configured_robot.name == 'ur5e' and node.robot is None  # loaded, not started
    assert publishers_of(ros, contract.TWIST_STAMPED_TOPIC) == 0
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_ACTIVE
    joints = node.robot.joint_names
    assert outputs_flow(ros, node, joints)
    assert manager.transition(Transition.TRANSITION_DEACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    assert ros.wait_for(lambda: publishers_of(ros, contract.TWIST_STAMPED_TOPIC) == 0)
    assert node.robot is None and node.configured_robot.name == 'ur5e'
    assert manager.transition(Transition.TRANSITION_CLEANUP)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert node.configured_robot is None


def test_a_new_urdf_path_is_applied_by_a_reconfigure_in_the_same_process(ros):
    node = lifecycle_node(ros, urdf_path=str(ANGULAR_URDF), base_link='base', tip_link='gripper')
    manager = Manager(ros, node)
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    assert node.robot.dof == 3
    assert manager.transition(Transition.TRANSITION_DEACTIVATE)
    assert manager.transition(Transition.TRANSITION_CLEANUP)
    result = node.set_parameters([Parameter('urdf_path', value=str(UR5E_URDF)),
                                  Parameter('tip_link', value='tool0')])
    assert all(r.successful for r in result)
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    assert node.robot.joint_names[0] == 'shoulder_pan_joint'
    assert outputs_flow(ros, node, node.robot.joint_names)


def test_a_new_description_on_the_topic_is_applied_by_a_reconfigure(ros):
    node = lifecycle_node(ros, robot_description_topic='robot_description', base_link='base',
                          tip_link='gripper')
    manager = Manager(ros, node)
    assert not manager.transition(Transition.TRANSITION_CONFIGURE)  # nothing received yet
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    rsp = ros.node('robot_state_publisher').create_publisher(String, 'robot_description', LATCHED)
    rsp.publish(String(data=ANGULAR_URDF.read_text()))
    assert ros.wait_for(lambda: node.latest_description is not None)
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert node.configured_robot.dof == 3
    rsp.publish(String(data=UR5E_URDF.read_text().replace('"tool0"', '"gripper"')))
    assert ros.wait_for(lambda: 'shoulder_pan_joint' in (node.latest_description or ''))
    assert node.configured_robot.dof == 3  # applied only by a reconfigure
    assert manager.transition(Transition.TRANSITION_CLEANUP)
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert node.configured_robot.dof == 6


def test_a_new_description_topic_is_followed_from_the_next_configure_on(ros):
    node = lifecycle_node(ros, robot_description_topic='robot_description', base_link='base',
                          tip_link='gripper')
    manager = Manager(ros, node)
    peer = ros.node('robot_state_publisher')
    first = peer.create_publisher(String, 'robot_description', LATCHED)
    first.publish(String(data=ANGULAR_URDF.read_text()))
    second = peer.create_publisher(String, 'right/robot_description', LATCHED)
    second.publish(String(data=UR5E_URDF.read_text().replace('"tool0"', '"gripper"')))
    assert ros.wait_for(lambda: node.latest_description is not None)
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert node.configured_robot.dof == 3
    assert manager.transition(Transition.TRANSITION_CLEANUP)
    node.set_parameters([Parameter('robot_description_topic', value='right/robot_description')])
    assert not manager.transition(Transition.TRANSITION_CONFIGURE)  # not the old topic's URDF
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert ros.wait_for(lambda: 'shoulder_pan_joint' in (node.latest_description or ''))
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert node.configured_robot.dof == 6


def test_an_invalid_new_description_topic_fails_configure_naming_it(ros, capfd):
    node = lifecycle_node(ros, description='ur5e')
    manager = Manager(ros, node)
    node.set_parameters([Parameter('robot_description_topic', value='not a topic')])
    assert not manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert ros.wait_for(lambda: 'robot_description_topic' in capfd.readouterr().err)


def test_a_bad_robot_fails_configure_and_leaves_it_unconfigured(ros):
    node = lifecycle_node(ros, urdf_path=str(UR5E_URDF), base_link='base', tip_link='tool_0')
    manager = Manager(ros, node)
    assert not manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    node.set_parameters([Parameter('tip_link', value='tool0')])
    assert manager.transition(Transition.TRANSITION_CONFIGURE)


def test_a_bad_parameter_read_at_start_up_refuses_the_node(ros):
    with pytest.raises(ParameterError, match='wrench_frame'):
        lifecycle_node(ros, wrench_frame='elbow')
