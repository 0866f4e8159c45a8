"""
The node against careless and hostile descriptions and parameters (issue 12).

A URDF file in any declared encoding loads as urdf_to_yaml reads it, and physically absurd payloads
are refused at start-up and at run time, so the node neither withholds every output nor publishes
absurd efforts.
"""

from __future__ import annotations

from conftest import ConstantAcceleration, expected_outputs, stamp_ns
from manip_kinematics.model.urdf import robot_from_urdf_file
from manip_kinematics.ros.params import ParameterError
from manip_kinematics.wire import output_table as contract
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros

#: N m: the efforts against Pinocchio's under constant acceleration (the estimator is exact to
#: the rounding of float64 stamps, as in test_node.py).
EFFORT_TOLERANCE = 1e-7

LATIN1_URDF = """<?xml version="1.0" encoding="ISO-8859-1"?>
<robot name="bras"><link name="socle"/>
<link name="épaule"><inertial><origin xyz="0 0 0.1"/><mass value="2"/>
<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="rotation_épaule" type="revolute"><parent link="socle"/><child link="épaule"/>
<axis xyz="0 1 0"/></joint></robot>
"""


@pytest.mark.parametrize('encoding', ['iso-8859-1', 'utf-16'])
def test_urdf_path_in_a_declared_encoding_loads_as_urdf_to_yaml_reads_it(ros, tmp_path, encoding):
    path = tmp_path / 'bras.urdf'
    path.write_bytes(LATIN1_URDF.replace('ISO-8859-1', encoding.upper()).encode(encoding))
    node = ros.kinematics_node(urdf_path=str(path), base_link='socle', tip_link='épaule')
    converted = robot_from_urdf_file(path, 'socle', 'épaule')  # what urdf_to_yaml reads
    assert node.robot.joint_names == converted.joint_names == ('rotation_épaule',)
    assert node.robot.link_names == converted.link_names == ('épaule',)
    assert node.robot.joints[0].link.body.mass == converted.joints[0].link.body.mass == 2.0
    np.testing.assert_array_equal(node.robot.joints[0].axis, [0.0, 1.0, 0.0])


@pytest.mark.parametrize(
    'name, value, message',
    [
        ('payload.mass', 1e300, 'payload.mass: 1e+300 is absurd'),
        ('payload.com', [0.0, 1e200, 0.0], 'payload.com[1]: 1e+200 is absurd'),
    ],
)
def test_an_absurd_payload_stops_start_up_naming_the_parameter(ros, name, value, message):
    with pytest.raises(ParameterError) as info:
        ros.kinematics_node(description='angular_3dof', **{name: value})
    assert any(message in p for p in info.value.problems), info.value.problems


def test_an_absurd_payload_at_run_time_is_refused_and_the_outputs_stay_finite(ros):
    node = ros.kinematics_node(description='angular_3dof')
    before = node.payload
    for parameter in (
        Parameter('payload.mass', value=1e308),
        Parameter('payload.com', value=[1e200, 0.0, 0.0]),
    ):
        result = node.set_parameters([parameter])[0]
        assert not result.successful and 'is absurd' in result.reason
    assert node.payload is before
    robot = node.robot
    motion = ConstantAcceleration([0.3, 0.4, -0.6], [0.5, -0.3, 0.8], [1.5, 2.0, -1.0])
    messages, _ = motion.messages(list(robot.joint_names), 1000.0, 20)
    efforts = []
    listener = ros.node('listener')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    subscription = listener.create_subscription(
        JointState, contract.EFFORTS_TOPIC, efforts.append, qos
    )
    pub = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(
        lambda: pub.get_subscription_count() > 0 and subscription.get_publisher_count() > 0
    )
    ros.feed(node, pub, messages)
    assert ros.wait_for(lambda: len(efforts) >= node.stream_stats().processed > 0)
    values = np.array([m.effort for m in efforts])
    assert np.isfinite(values).all()
    # the old payload's efforts, Pinocchio's at the motion's state of the last output's stamp
    q, qd, qdd = motion.at(stamp_ns(efforts[-1].header.stamp))
    want = expected_outputs(robot, q, qd, qdd, payload=before)[contract.EFFORTS_TOPIC]
    np.testing.assert_allclose(values[-1], want, rtol=0, atol=EFFORT_TOLERANCE)
