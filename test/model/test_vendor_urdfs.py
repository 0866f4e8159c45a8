"""
Vendor robot descriptions, expanded from their xacro (test/data/vendor/PROVENANCE.md).

UR10e, Franka FR3 with its hand, Kinova Gen3 7-DoF with a Robotiq 2F-85. Each is loaded with a
chosen base and tip, and its efforts at random states are held to Pinocchio's own URDF parser
(``pin.buildModelFromXML`` on the same text): the full model, every joint off the chain locked at
zero by ``pin.buildReducedModel`` (which fixes their bodies to their parents, as
``off_chain_links: lump`` does), gravity set to the package's in the base frame. And the
refusals: fingers on moving joints without ``lump`` or ``ignore``, a mimic joint on the chain.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
import re
import warnings
import zlib

from manip_kinematics.errors import DescriptionError
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import Robot
from manip_kinematics.model.urdf import robot_from_urdf_file, UrdfWarning
import numpy as np
import pinocchio as pin
import pytest

VENDOR = Path(__file__).resolve().parents[1] / 'data' / 'vendor'
#: (file, base_link, tip_link, off_chain_links)
CHAINS = [
    ('ur10e.urdf', 'base_link', 'tool0', 'error'),
    ('ur10e.urdf', 'base_link_inertia', 'flange', 'error'),
    ('fr3_hand.urdf', 'fr3_link0', 'fr3_hand_tcp', 'lump'),
    ('fr3_hand.urdf', 'base', 'fr3_link8', 'lump'),  # the hand fixed on link8, lumped
    ('gen3_robotiq_2f_85.urdf', 'base_link', 'robotiq_85_base_link', 'lump'),
    ('gen3_robotiq_2f_85.urdf', 'world', 'bracelet_link', 'lump'),
]
SAMPLES = 20
EFFORT_TOLERANCE = 1e-10  # N m: two float64 evaluations of the same model (seen: 3e-14)


def load(name: str, base: str, tip: str, policy: str) -> Robot:
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UrdfWarning)  # massless frames (PROVENANCE.md)
        return robot_from_urdf_file(VENDOR / name, base, tip, off_chain_links=policy)


def pinocchio_chain(name: str, robot: Robot, base: str) -> tuple[pin.Model, pin.Data]:
    """Pinocchio's model of the whole URDF with every joint off ``robot``'s chain locked at 0."""
    model = pin.buildModelFromXML((VENDOR / name).read_text())
    chain = set(robot.joint_names)
    lock = [model.getJointId(n) for n in list(model.names)[1:] if n not in chain]
    reduced = pin.buildReducedModel(model, lock, pin.neutral(model))
    assert list(reduced.names)[1:] == list(robot.joint_names)
    data = reduced.createData()
    pin.framesForwardKinematics(reduced, data, pin.neutral(reduced))
    rotation = data.oMf[reduced.getFrameId(base)].rotation  # the base is fixed in the world
    reduced.gravity.linear = rotation @ np.array(robot.gravity)
    return reduced, data


def configuration(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's q: ``[cos, sin]`` for a continuous joint (nq 2), the angle otherwise."""
    parts = [[np.cos(v), np.sin(v)] if model.joints[i + 1].nq == 2 else [v]
             for i, v in enumerate(q)]
    return np.concatenate(parts)


def test_the_files_are_the_expansions_provenance_lists():
    table = dict(re.findall(r'- `([\w.]+\.urdf)`: `([0-9a-f]{64})`',
                            (VENDOR / 'PROVENANCE.md').read_text()))
    assert set(table) == {p.name for p in VENDOR.glob('*.urdf')}
    for name, digest in table.items():
        assert hashlib.sha256((VENDOR / name).read_bytes()).hexdigest() == digest, name
    assert all((VENDOR / 'licenses').glob('*.LICENSE'))


@pytest.mark.parametrize(('name', 'base', 'tip', 'policy'), CHAINS)
def test_vendor_efforts_match_pinocchios_own_urdf_parser(name, base, tip, policy):
    robot = load(name, base, tip, policy)
    model, data = pinocchio_chain(name, robot, base)
    rng = np.random.default_rng(zlib.crc32(f'{name} {base} {tip}'.encode()))  # reproducible
    for _ in range(SAMPLES):
        q, qd, qdd = (rng.uniform(-2.0, 2.0, robot.dof) for _ in range(3))
        tau = pin.rnea(model, data, configuration(model, q), qd, qdd)
        got = compute_outputs(robot, q, qd, qdd).reactions.effort
        np.testing.assert_allclose(np.ravel(got), tau, rtol=0, atol=EFFORT_TOLERANCE)


def test_the_chains_have_the_vendors_joints():
    assert load('ur10e.urdf', 'base_link', 'tool0', 'error').joint_names == (
        'shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
        'wrist_2_joint', 'wrist_3_joint')
    assert load('fr3_hand.urdf', 'fr3_link0', 'fr3_hand_tcp', 'lump').joint_names == tuple(
        f'fr3_joint{i}' for i in range(1, 8))
    gen3 = load('gen3_robotiq_2f_85.urdf', 'base_link', 'robotiq_85_base_link', 'ignore')
    assert gen3.joint_names == tuple(f'joint_{i}' for i in range(1, 8))


@pytest.mark.parametrize(('name', 'base', 'tip', 'fingers'), [
    ('fr3_hand.urdf', 'fr3_link0', 'fr3_hand_tcp', 'fr3_leftfinger'),
    ('gen3_robotiq_2f_85.urdf', 'base_link', 'robotiq_85_base_link',
     'robotiq_85_left_knuckle_link'),
])
def test_fingers_without_lumping_are_refused_by_name(name, base, tip, fingers):
    with pytest.raises(DescriptionError, match=rf'{fingers}.*off_chain_links'):
        load(name, base, tip, 'error')


@pytest.mark.parametrize(('name', 'base', 'tip', 'joint'), [
    ('fr3_hand.urdf', 'fr3_link0', 'fr3_rightfinger', 'fr3_finger_joint2'),
    ('gen3_robotiq_2f_85.urdf', 'base_link', 'robotiq_85_left_finger_tip_link',
     'robotiq_85_left_finger_tip_joint'),
])
def test_a_mimic_joint_on_the_chain_is_refused_by_name(name, base, tip, joint):
    with pytest.raises(DescriptionError, match=rf'{joint}.*mimic'):
        load(name, base, tip, 'lump')
