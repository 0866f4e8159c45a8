"""
Reactions and efforts of the node, and the payload changed live over parameters.

The payload is given in the gripper frame. The tests that use a payload off the gripper centre
run twice: on angular_3dof as bundled (gripper axes = last link axes) and on the same arm with a
rotated and shifted gripper frame, where a payload centre of mass or inertia left in gripper axes
(not turned into the last link's axes) misses Pinocchio.
"""

from __future__ import annotations

from conftest import (
    assert_outputs_match,
    ConstantAcceleration,
    expected_outputs,
    output_collector,
    wait_for_outputs,
)
from manip_kinematics.model.description import bundled_descriptions, RigidBody
from manip_kinematics.wire import output_table as contract
import numpy as np
import pytest
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from support.compute_paths import COMPUTE_PATHS
from support.reference_pinocchio import build, reference
import yaml

pytestmark = pytest.mark.ros

SAMPLES = 20
TOLERANCE = 1e-7  # N, N m, m/s^2 (observed <= 3e-9: rounding of float64 stamps in the estimator)
Q0, V0, A = [0.3, 0.4, -0.6], [0.5, -0.3, 0.8], [1.5, 2.0, -1.0]
#: A point payload at the gripper centre M: its force on the chain is m (a_M - g) exactly.
POINT_PAYLOAD = {'payload.mass': 1.0, 'payload.com': [0.0, 0.0, 0.0], 'payload.inertia.ixx': 0.0,
                 'payload.inertia.iyy': 0.0, 'payload.inertia.izz': 0.0}
NEW_MASS = 3.5
#: The gripper frame of the "rotated" variant, in the forearm frame.
ROTATED_GRIPPER = {'xyz': [0.02, -0.01, 0.3], 'rpy': [0.6, -0.9, 1.3]}
GRIPPERS = ('as_bundled', 'rotated')


@pytest.fixture(params=GRIPPERS)
def description(request, tmp_path):
    """angular_3dof, as bundled or with ROTATED_GRIPPER (a description file in tmp_path)."""
    if request.param == 'as_bundled':
        return 'angular_3dof'
    data = yaml.safe_load(bundled_descriptions()['angular_3dof'].read_text(encoding='utf-8'))
    data['gripper']['origin'] = ROTATED_GRIPPER
    path = tmp_path / 'angular_rotated_gripper.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return str(path)


class Rig:
    """A node on angular_3dof with base-axes wrenches, a driver and a collector on every topic."""

    def __init__(self, ros, description='angular_3dof', **parameters):
        self.ros = ros
        self.node = ros.kinematics_node(description=description, wrench_frame='base', **parameters)
        if 'compute_path' in parameters:
            assert self.node.compute_path == parameters['compute_path']
        self.robot = self.node.robot
        if description != 'angular_3dof':  # the rotated variant really turns the gripper
            assert np.linalg.norm(self.robot.gripper.origin[:3, :3] - np.eye(3)) > 1.0
        self.collector = output_collector(ros, self.robot, 'base')
        self.pub = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
        assert ros.wait_for(
            lambda: self.pub.get_subscription_count() > 0 and self.collector.connected()
        )

    def run(self):
        """Feed a fresh constant-acceleration segment; return (q, qd, qdd, last stamp)."""
        motion = ConstantAcceleration(Q0, V0, A)
        messages, last = motion.messages(list(self.robot.joint_names), 1000.0, SAMPLES)
        for topic in self.collector.messages.values():
            topic.clear()
        processed = self.node.stream_stats().processed
        self.ros.feed(self.node, self.pub, messages)
        assert self.ros.wait_for(lambda: self.node.stream_stats().processed > processed)
        assert wait_for_outputs_since(self.ros, self.node, self.collector, processed)
        return (*motion.at(last), last)

    def forces(self):
        return np.array(
            [
                _vec(self.collector.last(contract.REACTIONS_PREFIX + j).wrench.force)
                for j in self.robot.joint_names
            ]
        )


def _vec(v):
    return [v.x, v.y, v.z]


def wait_for_outputs_since(ros, node, collector, processed_before):
    def complete():
        new = node.stream_stats().processed - processed_before
        return new > 0 and all(len(v) >= new for v in collector.messages.values())
    return ros.wait_for(complete)


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_reactions_and_efforts_match_pinocchio_with_the_description_payload(
    ros, description, compute_path
):
    rig = Rig(ros, description, compute_path=compute_path)
    q, qd, qdd, last = rig.run()
    assert_outputs_match(
        rig.collector,
        rig.robot,
        expected_outputs(rig.robot, q, qd, qdd, 'base'),
        last,
        TOLERANCE,
        'base',
    )


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_accepted_payload_change_adds_m_times_a_minus_g_to_every_upstream_force(
    ros, compute_path
):
    rig = Rig(ros, compute_path=compute_path, **POINT_PAYLOAD)
    rig.run()
    before = rig.forces()
    result = rig.node.set_parameters([Parameter('payload.mass', value=NEW_MASS)])[0]
    assert result.successful, result.reason
    q, qd, qdd, last = rig.run()
    after = rig.forces()
    ref = reference(build(rig.robot), q, qd, qdd)  # a_M by Pinocchio
    added = (NEW_MASS - POINT_PAYLOAD['payload.mass']) * (ref.acceleration - rig.robot.gravity)
    # Both runs end at the same q, qd, qdd (same motion, restarted), so only the payload differs.
    np.testing.assert_allclose(
        after - before, np.tile(added, (rig.robot.dof, 1)), rtol=0, atol=TOLERANCE
    )
    payload = RigidBody(NEW_MASS, np.zeros(3), np.zeros((3, 3)))
    assert_outputs_match(
        rig.collector,
        rig.robot,
        expected_outputs(rig.robot, q, qd, qdd, 'base', payload),
        last,
        TOLERANCE,
        'base',
    )


def test_a_payload_change_is_logged_for_what_changed(ros, capfd):
    node = ros.kinematics_node(description='angular_3dof', **POINT_PAYLOAD)
    mass = POINT_PAYLOAD['payload.mass']
    assert node.set_parameters([Parameter('payload.com', value=[0.0, 0.0, 0.25])])[0].successful
    assert node.set_parameters([Parameter('payload.mass', value=NEW_MASS)])[0].successful
    err = capfd.readouterr().err
    assert f'payload changed: com [0, 0, 0] -> [0, 0, 0.25] m (mass {mass:g} kg)' in err, err
    assert f'payload changed: mass {mass:g} -> {NEW_MASS:g} kg' in err, err


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_payload_change_through_the_atomic_parameter_service_is_used(
    ros, description, compute_path
):
    """
    A new inertia must be set in one atomic request.

    Term by term, the intermediate tensors (here ixx = 0.002 with iyy = izz = 0) are unphysical and
    each step would be refused.
    """
    rig = Rig(ros, description, compute_path=compute_path, **POINT_PAYLOAD)
    client = ros.node('param_client').create_client(
        SetParametersAtomically, f'{rig.node.get_fully_qualified_name()}/set_parameters_atomically'
    )
    assert ros.wait_for(client.service_is_ready)
    inertia = {'ixx': 0.002, 'iyy': 0.003, 'izz': 0.004, 'ixy': 0.0005}
    com = [0.01, -0.02, 0.05]
    request = SetParametersAtomically.Request(
        parameters=[
            Parameter('payload.mass', value=NEW_MASS).to_parameter_msg(),
            Parameter('payload.com', value=com).to_parameter_msg(),
            *(
                Parameter(f'payload.inertia.{k}', value=v).to_parameter_msg()
                for k, v in inertia.items()
            ),
        ]
    )
    future = client.call_async(request)
    assert ros.wait_for(future.done)
    assert future.result().result.successful, future.result().result.reason
    q, qd, qdd, last = rig.run()
    full = np.array([[0.002, 0.0005, 0.0], [0.0005, 0.003, 0.0], [0.0, 0.0, 0.004]])
    payload = RigidBody(NEW_MASS, np.array(com), full)
    assert_outputs_match(
        rig.collector,
        rig.robot,
        expected_outputs(rig.robot, q, qd, qdd, 'base', payload),
        last,
        TOLERANCE,
        'base',
    )


@pytest.mark.parametrize(
    ('changes', 'reason'),
    [
        ({'payload.mass': -1.0}, 'payload.mass'),
        ({'payload.com': [0.0, 0.1]}, 'payload.com'),
        (
            {
                'payload.inertia.ixx': 0.001,
                'payload.inertia.iyy': 0.001,
                'payload.inertia.izz': 0.01,
            },
            'triangle',
        ),
        (
            {
                'payload.inertia.ixx': 0.001,
                'payload.inertia.iyy': 0.001,
                'payload.inertia.izz': 0.001,
                'payload.inertia.ixy': 0.005,
            },
            'positive semi-definite',
        ),
    ],
)
def test_unphysical_payload_is_refused_with_a_reason_and_the_old_payload_kept(
    ros, changes, reason
):
    rig = Rig(ros)
    old = rig.node.payload
    results = rig.node.set_parameters_atomically(
        [Parameter(k, value=v) for k, v in changes.items()]
    )
    assert not results.successful
    assert reason in results.reason
    assert rig.node.payload is old
    assert rig.node.get_parameter('payload.mass').value == old.mass
    q, qd, qdd, last = rig.run()
    assert_outputs_match(
        rig.collector,
        rig.robot,
        expected_outputs(rig.robot, q, qd, qdd, 'base'),
        last,
        TOLERANCE,
        'base',
    )


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_statics_base_force_is_the_total_weight(ros, compute_path):
    """At rest the force on the first link by the base is -(total mass) g (closed form)."""
    rig = Rig(ros, compute_path=compute_path)
    motion = ConstantAcceleration(Q0, [0.0] * 3, [0.0] * 3)
    messages, _ = motion.messages(list(rig.robot.joint_names), 100.0, SAMPLES)
    rig.ros.feed(rig.node, rig.pub, messages)
    assert wait_for_outputs(rig.ros, rig.node, rig.collector)
    total = sum(j.link.body.mass for j in rig.robot.joints) + rig.robot.payload.mass
    np.testing.assert_allclose(rig.forces()[0], -total * rig.robot.gravity, rtol=0, atol=TOLERANCE)
