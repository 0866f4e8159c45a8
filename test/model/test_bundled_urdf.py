"""
The bundled arms' URDFs (urdf/<name>.urdf) describe the same robots as their YAML files.

Checked by two paths that do not share the URDF writer (scripts/yaml_to_urdf.py):

- Pinocchio parses the URDF itself (``buildModelFromUrdf``, urdfdom, the parser
  robot_state_publisher uses too) and its kinematics and dynamics are compared, at random states,
  with the YAML model: link and gripper placements against a forward chain written out here,
  efforts against this package's outputs, joint inertias against the YAML bodies, joint types and
  axes against the YAML joints;
- this package's URDF loader reads the URDF back into a ``Robot``, compared field by field with
  the one the YAML loads to, and their published frame ids and outputs are compared.

The frame names are checked against the link names found by a plain XML parse, which is what
robot_state_publisher publishes (every link, behind its frame_prefix).
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
import warnings
import xml.etree.ElementTree as ET

from manip_kinematics.method.kinematics import forward_kinematics
from manip_kinematics.method.outputs import compute_outputs, WrenchFrame
from manip_kinematics.model.description import (
    combine_bodies,
    JointType,
    load_description,
    RigidBody,
    Robot,
)
from manip_kinematics.model.transforms import rpy_matrix
from manip_kinematics.model.urdf import robot_from_urdf_file, UrdfWarning
from manip_kinematics.ros.demo import MotionLaw
from manip_kinematics.wire.output_table import introduced_frames, output_topics
import numpy as np
import pinocchio as pin
import pytest
from support.reference_pinocchio import build

REPO = Path(__file__).resolve().parents[2]
URDF_DIR = REPO / 'urdf'
BUNDLED = ('angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof', 'ur5e')
STATES = 20
PLACEMENT_TOLERANCE = 1e-12  # m and rotation-matrix entries; the files carry 17 digits
EFFORT_TOLERANCE = 1e-9  # N m or N
ROUNDING = 1e-15  # entries of unit axes and rotation matrices: float64 rounding of values <= 1
BODY_TOLERANCE = 1e-12  # kg, m, kg m^2 (and the mass matrix's entries); 17 digits in the files
LIMIT_RELATIVE_TOLERANCE = 1e-15  # of each limit: the URDF prints them with 17 digits
UR_DIGITS_TOLERANCE = 1e-9  # m, rotation entries: UR's file prints pi/2 as 1.570796327
MOTION_TOLERANCE = 1e-10  # m/s, rad/s, m/s^2, rad/s^2: two parses of the same 17-digit numbers


def urdf_path(name: str) -> Path:
    return URDF_DIR / f'{name}.urdf'


def hand_chain(robot: Robot, q: np.ndarray) -> list[np.ndarray]:
    """
    Return the link poses in the base frame, ``T_i = T_{i-1} O_i J_i(q_i)``.

    They are written out here from the description's numbers (Rodrigues' formula for revolute
    joints).
    """
    poses, pose = [], np.eye(4)
    for joint, value in zip(robot.joints, q):
        motion = np.eye(4)
        if joint.type is JointType.REVOLUTE:
            k = np.asarray(joint.axis)
            kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
            motion[:3, :3] = np.eye(3) + math.sin(value) * kx + (1.0 - math.cos(value)) * kx @ kx
        else:
            motion[:3, 3] = value * np.asarray(joint.axis)
        pose = pose @ joint.origin @ motion
        poses.append(pose)
    return poses


def last_link_with_payload(robot: Robot) -> RigidBody:
    """Return the last link's body with the payload, fixed in the gripper frame, moved into it."""
    g, p = robot.gripper.origin, robot.payload
    rotation = g[:3, :3]
    moved = RigidBody(p.mass, rotation @ p.com + g[:3, 3], rotation @ p.inertia @ rotation.T)
    return combine_bodies(robot.joints[-1].link.body, moved)


def random_states(robot: Robot, rng: np.random.Generator) -> list[tuple[np.ndarray, ...]]:
    n = robot.dof
    return [
        (rng.uniform(-1.5, 1.5, n), rng.uniform(-2.0, 2.0, n), rng.uniform(-3.0, 3.0, n))
        for _ in range(STATES)
    ]


def urdf_link_names(path: Path) -> set[str]:
    return {link.attrib['name'] for link in ET.parse(path).getroot().findall('link')}


@pytest.fixture(scope='module', params=BUNDLED)
def arm(request):
    name = request.param
    robot = load_description(name)
    model = pin.buildModelFromUrdf(str(urdf_path(name)))
    model.gravity.linear = np.asarray(robot.gravity)  # Pinocchio's default is -9.81
    return name, robot, model


def test_every_bundled_description_has_its_urdf():
    assert sorted(p.stem for p in URDF_DIR.glob('*.urdf')) == sorted(BUNDLED)


# --- Pinocchio's parse of the URDF against the YAML model -------------------------------------


def test_pinocchio_link_and_gripper_placements_match_the_yaml_chain(arm):
    name, robot, model = arm
    data = model.createData()
    assert [model.names[j] for j in range(1, model.njoints)] == list(robot.joint_names)
    for q, _, _ in random_states(robot, np.random.default_rng(1)):
        pin.framesForwardKinematics(model, data, q)
        for joint, expected in zip(robot.joints, hand_chain(robot, q)):
            frame = model.getFrameId(joint.link.name, pin.FrameType.BODY)
            np.testing.assert_allclose(
                data.oMf[frame].homogeneous,
                expected,
                rtol=0, atol=PLACEMENT_TOLERANCE,
                err_msg=f'{name}: {joint.link.name}',
            )
        gripper = model.getFrameId(robot.gripper.name, pin.FrameType.BODY)
        assert gripper < len(model.frames), f'{name}: no gripper link {robot.gripper.name!r}'
        np.testing.assert_allclose(
            data.oMf[gripper].homogeneous,
            forward_kinematics(robot, q)[0],
            rtol=0, atol=PLACEMENT_TOLERANCE,
            err_msg=f'{name}: gripper',
        )


def test_pinocchio_joint_types_and_axes_match_the_yaml(arm):
    name, robot, model = arm
    data = model.createData()
    q = np.zeros(model.nq)
    pin.computeJointJacobians(model, data, q)
    for index, joint in enumerate(robot.joints, start=1):
        # Joint i's own column in its local frame: [v; w] = [0; axis] (revolute) or [axis; 0].
        column = pin.getJointJacobian(model, data, index, pin.ReferenceFrame.LOCAL)[:, index - 1]
        linear, angular = column[:3], column[3:]
        if joint.type is JointType.REVOLUTE:
            np.testing.assert_allclose(
                angular, joint.axis, rtol=0, atol=ROUNDING, err_msg=f'{name}: {joint.name}'
            )
            np.testing.assert_allclose(linear, 0.0, rtol=0, atol=ROUNDING,
                                       err_msg=f'{name}: {joint.name}')
        else:
            np.testing.assert_allclose(
                linear, joint.axis, rtol=0, atol=ROUNDING, err_msg=f'{name}: {joint.name}'
            )
            np.testing.assert_allclose(angular, 0.0, rtol=0, atol=ROUNDING,
                                       err_msg=f'{name}: {joint.name}')


def test_pinocchio_masses_and_inertias_match_the_yaml_links_and_payload(arm):
    name, robot, model = arm
    bodies = [j.link.body for j in robot.joints[:-1]] + [last_link_with_payload(robot)]
    for index, (joint, body) in enumerate(zip(robot.joints, bodies), start=1):
        inertia = model.inertias[index]  # in the joint (= link) frame, fixed children merged
        where = f'{name}: {joint.link.name}'
        assert inertia.mass == pytest.approx(body.mass, abs=BODY_TOLERANCE), where
        np.testing.assert_allclose(inertia.lever, body.com, rtol=0, atol=BODY_TOLERANCE,
                                   err_msg=where)
        np.testing.assert_allclose(inertia.inertia, body.inertia, rtol=0, atol=BODY_TOLERANCE,
                                   err_msg=where)
    total = sum(j.link.body.mass for j in robot.joints) + robot.payload.mass
    assert sum(model.inertias[i].mass for i in range(1, model.njoints)) == pytest.approx(
        total, abs=BODY_TOLERANCE
    )


def test_pinocchio_efforts_of_the_urdf_match_the_outputs_of_the_yaml(arm):
    name, robot, model = arm
    data = model.createData()
    for q, qd, qdd in random_states(robot, np.random.default_rng(2)):
        tau = pin.rnea(model, data, q, qd, qdd)
        effort = compute_outputs(robot, q, qd, qdd).reactions.effort[0]
        np.testing.assert_allclose(effort, tau, rtol=0, atol=EFFORT_TOLERANCE, err_msg=name)


def test_pinocchio_mass_matrix_of_the_urdf_matches_a_model_built_from_the_yaml(arm):
    name, robot, model = arm
    reference = build(robot)
    data = model.createData()
    for q, _, _ in random_states(robot, np.random.default_rng(3)):
        np.testing.assert_allclose(
            pin.crba(model, data, q),
            pin.crba(reference.model, reference.data, q),
            rtol=0, atol=BODY_TOLERANCE,
            err_msg=name,
        )


def test_the_demo_motion_stays_within_the_urdf_joint_limits(arm):
    name, robot, model = arm
    law = MotionLaw.for_robot(robot)
    lowest, highest = law.centre - np.abs(law.amplitude), law.centre + np.abs(law.amplitude)
    assert np.all(model.lowerPositionLimit < model.upperPositionLimit), name
    assert np.all(model.lowerPositionLimit <= lowest) and np.all(
        highest <= model.upperPositionLimit
    ), name
    assert np.all(model.effortLimit > 0.0) and np.all(model.velocityLimit > 0.0), name


def test_ur5e_limits_are_universal_robots_published_ones():
    """
    The ur5e's limits are those of UR's joint_limits.yaml.

    UR's joint_limits.yaml for the ur5e (Universal_Robots_ROS2_Description, config/ur5e/):
    +-360 deg, elbow +-180 deg; 180 deg/s; 150 N m, wrists 28 N m.
    """
    model = pin.buildModelFromUrdf(str(urdf_path('ur5e')))
    tau = 2.0 * math.pi
    np.testing.assert_allclose(
        model.upperPositionLimit, [tau, tau, math.pi, tau, tau, tau], rtol=LIMIT_RELATIVE_TOLERANCE
    )
    np.testing.assert_allclose(
        model.lowerPositionLimit, [-tau, -tau, -math.pi, -tau, -tau, -tau],
        rtol=LIMIT_RELATIVE_TOLERANCE
    )
    np.testing.assert_allclose(model.velocityLimit, [math.pi] * 6, rtol=LIMIT_RELATIVE_TOLERANCE)
    np.testing.assert_allclose(
        model.effortLimit, [150.0, 150.0, 150.0, 28.0, 28.0, 28.0], rtol=LIMIT_RELATIVE_TOLERANCE
    )


def test_ur5e_frames_are_placed_as_in_universal_robots_description():
    """
    The ur5e's link frames are those of UR's own description.

    So its TF tree and ours agree: UR's config/ur5e/default_kinematics.yaml gives each joint's
    origin (xyz, rpy) in the parent link (``base`` there is base_link turned by pi about z, like
    base_link_inertia, the first joint's parent); tool0 is wrist_3_link turned by flange
    (0, -pi/2, -pi/2) then tool0 (pi/2, 0, pi/2). The ur5e YAML is given by DH rows, so this
    also checks the DH rewrite.
    """
    universal_robots = {  # joint: (xyz, rpy), numbers as in UR's file
        'shoulder_pan_joint': ((0, 0, 0.1625), (0, 0, 0)),
        'shoulder_lift_joint': ((0, 0, 0), (1.570796327, 0, 0)),
        'elbow_joint': ((-0.425, 0, 0), (0, 0, 0)),
        'wrist_1_joint': ((-0.3922, 0, 0.1333), (0, 0, 0)),
        'wrist_2_joint': ((0, -0.0997, -2.044881182297852e-11), (1.570796327, 0, 0)),
        'wrist_3_joint': (
            (0, 0.09959999999999999, -2.042830148012698e-11),
            (1.570796326589793, 3.141592653589793, 3.141592653589793),
        ),
    }
    robot = load_description('ur5e')
    for joint in robot.joints:
        xyz, rpy = universal_robots[joint.name]
        np.testing.assert_allclose(joint.origin[:3, 3], xyz, rtol=0, atol=UR_DIGITS_TOLERANCE,
                                   err_msg=joint.name)
        np.testing.assert_allclose(
            joint.origin[:3, :3], rpy_matrix(rpy), rtol=0, atol=UR_DIGITS_TOLERANCE,
            err_msg=joint.name
        )
    tool0 = rpy_matrix((0, -math.pi / 2, -math.pi / 2)) @ rpy_matrix((math.pi / 2, 0, math.pi / 2))
    assert robot.gripper.name == 'tool0'
    np.testing.assert_allclose(robot.gripper.origin[:3, :3], tool0, rtol=0, atol=ROUNDING)
    np.testing.assert_allclose(robot.gripper.origin[:3, 3], 0.0, rtol=0, atol=ROUNDING)
    assert robot.link_names == (
        'shoulder_link',
        'upper_arm_link',
        'forearm_link',
        'wrist_1_link',
        'wrist_2_link',
        'wrist_3_link',
    )


# --- this package's URDF loader on the same files ---------------------------------------------


def urdf_robot(name: str, robot: Robot) -> Robot:
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UrdfWarning)  # ur5e's tool0 has no <inertial>: massless
        return robot_from_urdf_file(
            urdf_path(name), robot.base_frame, robot.gripper.name, gravity=robot.gravity
        )


@pytest.mark.parametrize('name', BUNDLED)
def test_urdf_loader_reads_back_the_yaml_description(name):
    robot = load_description(name)
    loaded = urdf_robot(name, robot)
    assert loaded.base_frame == robot.base_frame
    assert loaded.gripper.name == robot.gripper.name
    np.testing.assert_allclose(
        loaded.gripper.origin, robot.gripper.origin, rtol=0, atol=PLACEMENT_TOLERANCE
    )
    assert loaded.joint_names == robot.joint_names and loaded.link_names == robot.link_names
    bodies = [j.link.body for j in robot.joints[:-1]] + [last_link_with_payload(robot)]
    for mine, theirs, body in zip(loaded.joints, robot.joints, bodies):
        assert mine.type is theirs.type, mine.name
        np.testing.assert_allclose(
            mine.origin, theirs.origin, rtol=0, atol=PLACEMENT_TOLERANCE, err_msg=mine.name
        )
        np.testing.assert_allclose(mine.axis, theirs.axis, rtol=0, atol=ROUNDING,
                                   err_msg=mine.name)
        assert mine.link.body.mass == pytest.approx(body.mass, abs=BODY_TOLERANCE), mine.name
        np.testing.assert_allclose(mine.link.body.com, body.com, rtol=0, atol=BODY_TOLERANCE,
                                   err_msg=mine.name)
        np.testing.assert_allclose(
            mine.link.body.inertia, body.inertia, rtol=0, atol=BODY_TOLERANCE, err_msg=mine.name
        )


@pytest.mark.parametrize('name', BUNDLED)
def test_urdf_and_yaml_give_the_same_outputs(name):
    robot = load_description(name)
    loaded = urdf_robot(name, robot)
    q, qd, qdd = (np.stack(s) for s in zip(*random_states(robot, np.random.default_rng(4))))
    yaml_out, urdf_out = compute_outputs(robot, q, qd, qdd), compute_outputs(loaded, q, qd, qdd)
    for field in ('velocity', 'omega', 'acceleration', 'epsilon'):
        np.testing.assert_allclose(
            getattr(urdf_out.gripper, field),
            getattr(yaml_out.gripper, field),
            rtol=0, atol=MOTION_TOLERANCE,
            err_msg=field,
        )
    for field in ('force_local', 'moment_local', 'effort'):
        np.testing.assert_allclose(
            getattr(urdf_out.reactions, field),
            getattr(yaml_out.reactions, field),
            rtol=0, atol=EFFORT_TOLERANCE,
            err_msg=field,
        )


# --- frames: what the node publishes is what robot_state_publisher publishes ------------------


@pytest.mark.parametrize('name', BUNDLED)
@pytest.mark.parametrize('wrench_frame', list(WrenchFrame))
@pytest.mark.parametrize('prefix', ['', 'arm1/'])
def test_every_frame_id_published_for_the_yaml_is_on_tf(name, wrench_frame, prefix):
    """
    Every frame_id published for the YAML is a link of its URDF or a frame the node publishes.

    robot_state_publisher publishes each link of the URDF as ``frame_prefix + name``
    (src/robot_state_publisher.cpp: ``frame_prefix + seg.root`` / ``+ seg.tip``); the node
    publishes the base-axes frames it introduces (``output_table.introduced_frames``).
    """
    robot = load_description(name)
    published = {
        t.frame_id for t in output_topics(robot, wrench_frame, prefix) if t.frame_id is not None
    }
    tf_frames = {prefix + link for link in urdf_link_names(urdf_path(name))}
    topics = output_topics(robot, wrench_frame, prefix)
    tf_frames |= {f.name for f in introduced_frames(topics, robot, prefix)}  # the node's own
    assert published <= tf_frames, published - tf_frames
    # The node on the URDF itself (tip_link = the gripper link) publishes the same frame ids.
    loaded = urdf_robot(name, robot)
    assert [t.frame_id for t in output_topics(loaded, wrench_frame, prefix)] == [
        t.frame_id for t in output_topics(robot, wrench_frame, prefix)
    ]


@pytest.mark.parametrize('name', BUNDLED)
def test_the_urdf_is_one_tree_rooted_at_the_base_frame(name):
    """
    The URDF is one tree rooted at the base frame.

    robot_state_publisher publishes a frame for each joint's child, relative to its parent:
    every link must hang from the base frame through exactly one joint.
    """
    root = ET.parse(urdf_path(name)).getroot()
    parents = {}
    for joint in root.findall('joint'):
        child = joint.find('child').attrib['link']
        assert child not in parents, child
        parents[child] = joint.find('parent').attrib['link']
    links = urdf_link_names(urdf_path(name))
    base = load_description(name).base_frame
    assert set(parents) == links - {base}
    for link in links:
        seen = set()
        while link != base:
            assert link not in seen
            seen.add(link)
            link = parents[link]


def test_committed_urdfs_are_what_the_writer_gives_for_the_yaml_files():
    """Maintenance: a YAML edited without rewriting its URDF (python scripts/yaml_to_urdf.py)."""
    script = REPO / 'scripts' / 'yaml_to_urdf.py'
    spec = importlib.util.spec_from_file_location('yaml_to_urdf', script)
    writer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(writer)
    for name in BUNDLED:
        assert urdf_path(name).read_text(encoding='utf-8') == writer.bundled_urdf(name), name
