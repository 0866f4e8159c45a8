"""
Vendor robot descriptions, expanded from their xacro (test/data/vendor/PROVENANCE.md).

UR10e, UR5e, Franka FR3 with its hand, Kinova Gen3 7-DoF with a Robotiq 2F-85. Each is loaded with
a chosen base and tip, and its efforts at random states are held to Pinocchio's own URDF parser
(``pin.buildModelFromXML`` on the same text): the full model, every joint off the chain locked at
zero by ``pin.buildReducedModel`` (which fixes their bodies to their parents, as
``off_chain_links: lump`` does), gravity set to the package's in the base frame. And the
refusals: fingers on moving joints without ``lump`` or ``ignore``, a mimic joint on the chain.

UR's own UR5e is also the test case of the bundled ``ur5e`` description (its inertias come from
it, ``config/robots/ur5e.yaml``): the two give the same joint efforts and reaction forces, through
this package's loaders and through Pinocchio's URDF parser on the vendor file and on the bundled
``urdf/ur5e.urdf``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
import re
import warnings
import zlib

from manip_kinematics.errors import DescriptionError
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.model.urdf import robot_from_urdf_file, UrdfWarning
import numpy as np
import pinocchio as pin
import pytest

VENDOR = Path(__file__).resolve().parents[1] / 'data' / 'vendor'
#: (file, base_link, tip_link, off_chain_links)
CHAINS = [
    ('ur10e.urdf', 'base_link', 'tool0', 'error'),
    ('ur10e.urdf', 'base_link_inertia', 'flange', 'error'),
    ('ur5e.urdf', 'base_link', 'tool0', 'error'),
    ('fr3_hand.urdf', 'fr3_link0', 'fr3_hand_tcp', 'lump'),
    ('fr3_hand.urdf', 'base', 'fr3_link8', 'lump'),  # the hand fixed on link8, lumped
    ('gen3_robotiq_2f_85.urdf', 'base_link', 'robotiq_85_base_link', 'lump'),
    ('gen3_robotiq_2f_85.urdf', 'world', 'bracelet_link', 'lump'),
]
SAMPLES = 20
EFFORT_TOLERANCE = 1e-10  # N m: two float64 evaluations of the same model (seen: 3e-14)
BUNDLED_UR5E_TOLERANCE = 1e-7
"""N m and N: the bundled ur5e against UR's URDF. The URDF writes its quarter turns as
``1.570796327`` (2e-10 rad off), which turns the frames by that much (seen: 4e-9)."""
BUNDLED_URDF = Path(__file__).resolve().parents[2] / 'urdf' / 'ur5e.urdf'
BASE_LINK_IN_BASE = np.diag([-1.0, -1.0, 1.0])
"""UR's ``base_link`` in its ``base`` (the DH base frame, a sibling link): a half turn about z
(``ur_macro.xacro``, ``base_link-base_fixed_joint``). The chain must start at ``base_link``, the
root; a half turn about the vertical leaves the efforts as they are."""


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


def ur5e_states(count: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(zlib.crc32(b'bundled ur5e'))
    return [tuple(rng.uniform(-2.0, 2.0, 6) for _ in range(3)) for _ in range(count)]


def test_the_bundled_ur5e_has_the_loads_of_urs_own_urdf_through_our_loaders():
    bundled = load_description('ur5e')
    vendor = load('ur5e.urdf', 'base_link', 'tool0', 'error')
    assert vendor.joint_names == bundled.joint_names
    for q, qd, qdd in ur5e_states(SAMPLES):
        ours, theirs = (compute_outputs(arm, q, qd, qdd).reactions for arm in (bundled, vendor))
        np.testing.assert_allclose(ours.effort, theirs.effort, rtol=0,
                                   atol=BUNDLED_UR5E_TOLERANCE)
        np.testing.assert_allclose(ours.force, theirs.force @ BASE_LINK_IN_BASE.T, rtol=0,
                                   atol=BUNDLED_UR5E_TOLERANCE)  # base axes


def ur5e_pinocchio(path: Path) -> pin.Model:
    """Pinocchio's model of a ur5e URDF, with the bundled description's gravity."""
    model = pin.buildModelFromXML(path.read_text())
    model.gravity.linear = np.array(load_description('ur5e').gravity)  # Pinocchio's: 9.81
    return model


def test_the_bundled_ur5e_urdf_has_the_loads_of_urs_own_urdf_through_pinocchio():
    models = [ur5e_pinocchio(path) for path in (BUNDLED_URDF, VENDOR / 'ur5e.urdf')]
    names = [[n for n in model.names if n.endswith('_joint')] for model in models]
    assert names[0] == names[1] == list(load_description('ur5e').joint_names)
    datas = [model.createData() for model in models]
    for q, qd, qdd in ur5e_states(SAMPLES):
        bundled, vendor = (pin.rnea(m, d, q, qd, qdd) for m, d in zip(models, datas))
        np.testing.assert_allclose(bundled, vendor, rtol=0, atol=BUNDLED_UR5E_TOLERANCE)


def test_the_bundled_ur5e_efforts_are_pinocchios_on_urs_own_urdf():
    bundled = load_description('ur5e')
    model = ur5e_pinocchio(VENDOR / 'ur5e.urdf')
    data = model.createData()
    for q, qd, qdd in ur5e_states(SAMPLES):
        got = compute_outputs(bundled, q, qd, qdd).reactions.effort
        np.testing.assert_allclose(np.ravel(got), pin.rnea(model, data, q, qd, qdd), rtol=0,
                                   atol=BUNDLED_UR5E_TOLERANCE)
