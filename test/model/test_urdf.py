"""
URDF -> Robot.

Mapping rules on hand-written URDFs (closed-form expectations), refusals of bad and hostile URDFs,
the canonical YAML round trip, the urdf_to_yaml command, and agreement with Pinocchio loading the
same real URDF files (example-robot-data, test-only).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import sys
import warnings

from manip_kinematics.errors import DescriptionError
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import JointType, load_description, load_description_text
from manip_kinematics.model.transforms import rpy_matrix, transform
from manip_kinematics.model.urdf import (
    GRIPPER_SUFFIX,
    robot_from_urdf,
    robot_from_urdf_file,
    robot_to_dict,
    rotation_rpy,
    UrdfWarning,
)
from manip_kinematics.tools.urdf_to_yaml import main
import numpy as np
import pytest
import yaml

DATA = Path(__file__).parents[1] / 'data' / 'urdf'
FEATURES = DATA / 'features.urdf'

EXACT = 1e-12
"""Closed-form checks and round trips: only floating-point rounding may differ."""
PINOCCHIO_TOLERANCE = 1e-9
"""Agreement with Pinocchio on real URDFs (issue 7)."""
LONG_RUN_TOLERANCE = 1e-9
"""kg, m: 2000 fixed joints merged one by one, each sum rounded (~2000 ulps of 200)."""
SAMPLES = 6
SEED = 7

HALF_PI = math.pi / 2


def features(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UrdfWarning)
        return robot_from_urdf_file(
            FEATURES, kw.pop('base_link', 'base'), kw.pop('tip_link', 'tool'), **kw
        )


def about_origin(mass, com, inertia):
    """Return the inertia about the frame origin, ``I_O = I_C + m (|c|^2 E - c c^T)``, additive."""
    com = np.asarray(com, dtype=float)
    return np.asarray(inertia, dtype=float) + mass * (com @ com * np.eye(3) - np.outer(com, com))


# --- mapping rules (features.urdf, expected values worked out by hand) ------------------------


def test_urdf_joint_types_map_continuous_to_revolute_and_keep_prismatic():
    robot = features(off_chain_links='ignore')
    assert robot.joint_names == ('j1', 'j2', 'j3')
    assert [j.type for j in robot.joints] == [JointType.REVOLUTE, JointType.REVOLUTE,
                                              JointType.PRISMATIC]
    assert robot.link_names == ('link1', 'link2', 'link3')
    assert robot.base_frame == 'base'
    assert robot.name == 'features'


def test_urdf_missing_origin_is_identity_and_missing_axis_is_x():
    j1 = features(off_chain_links='ignore').joints[0]
    np.testing.assert_allclose(j1.origin, np.eye(4), rtol=0, atol=EXACT)
    np.testing.assert_allclose(j1.axis, [1.0, 0.0, 0.0], rtol=0, atol=EXACT)


def test_urdf_axis_is_normalised():
    np.testing.assert_allclose(
        features(off_chain_links='ignore').joints[2].axis, [0.0, 1.0, 0.0], rtol=0, atol=EXACT
    )


def test_urdf_fixed_joint_composes_into_next_joint_origin():
    # j2 origin = Tz(0.5) Rz(pi/2) (mid_joint) times Tx(0.1) (j2): at (0, 0.1, 0.5),
    # rotated Rz(pi/2).
    j2 = features(off_chain_links='ignore').joints[1]
    expected = np.array(
        [[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.1], [0.0, 0.0, 1.0, 0.5], [0.0, 0.0, 0.0, 1.0]]
    )
    np.testing.assert_allclose(j2.origin, expected, rtol=0, atol=EXACT)


def test_urdf_links_above_base_link_are_ground_and_compose_into_first_origin():
    robot = features(base_link='world', off_chain_links='ignore')
    assert robot.base_frame == 'world'
    np.testing.assert_allclose(
        robot.joints[0].origin, transform(None, [0.0, 0.0, 1.0]), rtol=0, atol=EXACT
    )


def test_urdf_inertial_origin_rotates_inertia_and_fixed_child_is_merged_by_parallel_axis():
    body = features(off_chain_links='ignore').joints[0].link.body
    # link1: m 1 at (0.1, 0, 0), diag(0.01, 0.02, 0.025) turned by Rz(pi/2)
    #        -> diag(0.02, 0.01, 0.025).
    # mid: m 2, com (0.2, 0, 0) in mid -> Rz(pi/2) (0.2, 0, 0) + (0, 0, 0.5) = (0, 0.2, 0.5)
    #      in link1,
    #      diag(0.003, 0.004, 0.005) -> diag(0.004, 0.003, 0.005).
    parts = [(1.0, [0.1, 0.0, 0.0], np.diag([0.02, 0.01, 0.025])),
             (2.0, [0.0, 0.2, 0.5], np.diag([0.004, 0.003, 0.005]))]
    assert body.mass == pytest.approx(3.0, abs=EXACT)
    np.testing.assert_allclose(body.com, [0.1 / 3, 0.4 / 3, 1.0 / 3], rtol=0, atol=EXACT)
    expected_about_origin = sum(about_origin(*p) for p in parts)
    np.testing.assert_allclose(
        about_origin(body.mass, body.com, body.inertia), expected_about_origin, rtol=0, atol=EXACT
    )


def test_urdf_fixed_children_off_the_chain_and_the_tip_are_lumped_into_their_link():
    body = features(off_chain_links='ignore').joints[2].link.body
    # link3 1.5 kg at (0, 0, 0.05), tool 0.25 kg at (0, 0, 0.1), sensor 0.5 kg at (0.05, 0, 0).
    parts = [(1.5, [0.0, 0.0, 0.05], np.diag([0.002, 0.002, 0.001])),
             (0.25, [0.0, 0.0, 0.1], 1e-4 * np.eye(3)), (0.5, [0.05, 0.0, 0.0], 2e-4 * np.eye(3))]
    assert body.mass == pytest.approx(2.25, abs=EXACT)
    np.testing.assert_allclose(
        body.com, sum(m * np.array(c) for m, c, _ in parts) / 2.25, rtol=0, atol=EXACT
    )
    np.testing.assert_allclose(
        about_origin(body.mass, body.com, body.inertia),
        sum(about_origin(*p) for p in parts),
        rtol=0, atol=EXACT,
    )


def test_urdf_lump_fixes_moving_off_chain_links_at_zero():
    ignored = features(off_chain_links='ignore').joints[2].link.body
    lumped = features(off_chain_links='lump').joints[2].link.body
    # finger 0.1 kg at (0, 0.02, 0.1) (q = 0), pad 0.05 kg at (0, 0.02, 0.13).
    fingers = [(0.1, [0.0, 0.02, 0.1], 1e-5 * np.eye(3)),
               (0.05, [0.0, 0.02, 0.13], 1e-5 * np.eye(3))]
    assert lumped.mass == pytest.approx(ignored.mass + 0.15, abs=EXACT)
    np.testing.assert_allclose(
        about_origin(lumped.mass, lumped.com, lumped.inertia),
        about_origin(ignored.mass, ignored.com, ignored.inertia)
        + sum(about_origin(*f) for f in fingers),
        rtol=0, atol=EXACT,
    )


def test_urdf_off_chain_moving_links_are_an_error_by_default_naming_them():
    with pytest.raises(
        DescriptionError, match=r"link 'finger' hangs off the chain on moving joint 'finger_joint'"
    ):
        features()


def test_urdf_rejects_unknown_off_chain_policy():
    with pytest.raises(
        DescriptionError, match=r"off_chain_links: expected one of error, ignore, lump, got 'keep'"
    ):
        features(off_chain_links='keep')


def test_urdf_gripper_is_tip_link_frame_times_tip_offset():
    offset = (0.01, -0.02, 0.03, 0.3, -0.2, 0.1)
    robot = features(off_chain_links='ignore', tip_offset=offset)
    assert robot.gripper.name == 'tool' + GRIPPER_SUFFIX  # a frame of its own, not the link "tool"
    expected = transform(None, [0.0, 0.0, 0.1]) @ transform(rpy_matrix(offset[3:]), offset[:3])
    np.testing.assert_allclose(robot.gripper.origin, expected, rtol=0, atol=EXACT)


def test_urdf_tip_on_a_moving_link_is_the_gripper_frame_itself():
    robot = features(tip_link='link3', off_chain_links='ignore')
    assert robot.gripper.name == 'link3'
    np.testing.assert_allclose(robot.gripper.origin, np.eye(4), rtol=0, atol=EXACT)
    assert robot.joints[2].link.body.mass == pytest.approx(2.25, abs=EXACT)  # tool is still lumped


def test_urdf_tip_on_a_moving_link_with_an_offset_gets_a_distinct_gripper_frame_name():
    robot = features(
        tip_link='link3', off_chain_links='ignore', tip_offset=(0.0, 0.0, 0.05, 0.0, 0.0, 0.0)
    )
    assert robot.gripper.name == 'link3' + GRIPPER_SUFFIX
    np.testing.assert_allclose(robot.gripper.origin[:3, 3], [0.0, 0.0, 0.05], rtol=0, atol=EXACT)


@pytest.mark.parametrize('rotation', [(0.0, 0.0, 0.5), (0.2, 0.0, 0.0), (0.0, -0.3, 0.0)])
def test_urdf_rotation_only_tip_offset_gets_a_distinct_gripper_frame_name(rotation):
    offset = (0.0, 0.0, 0.0, *rotation)  # the gripper's origin on the tip link, its axes turned
    robot = features(tip_link='link3', off_chain_links='ignore', tip_offset=offset)
    assert robot.gripper.name == 'link3' + GRIPPER_SUFFIX  # not the link's frame: rotated
    np.testing.assert_allclose(robot.gripper.origin[:3, :3], rpy_matrix(rotation), rtol=0,
                               atol=EXACT)
    np.testing.assert_allclose(robot.gripper.origin[:3, 3], 0.0, rtol=0, atol=EXACT)
    with pytest.raises(DescriptionError, match=r"gripper_frame: 'link3' is a link of the URDF: "
                                               r"it is the tip link's frame, but tip_offset"):
        features(tip_link='link3', off_chain_links='ignore', tip_offset=offset,
                 gripper_frame='link3')


def test_urdf_tip_below_a_chain_prismatic_joint_takes_that_joint():
    robot = features(tip_link='pad')
    assert robot.joint_names == ('j1', 'j2', 'j3', 'finger_joint')
    np.testing.assert_allclose(robot.gripper.origin, transform(None, [0.0, 0.0, 0.03]), rtol=0,
                               atol=EXACT)


def test_urdf_link_without_inertial_is_massless_with_one_warning_naming_it():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        robot = robot_from_urdf_file(FEATURES, 'world', 'tool', off_chain_links='ignore')
    messages = [str(w.message) for w in caught if issubclass(w.category, UrdfWarning)]
    assert len(messages) == 1
    assert 'link2' in messages[0] and 'world' not in messages[0]  # ground links are not used
    assert robot.joints[1].link.body.mass == 0.0


def test_urdf_ignores_visual_collision_transmission_and_limits():
    text = FEATURES.read_text()
    stripped = text
    for start, end in (('<visual>', '</visual>'), ('<collision>', '</collision>'),
                       ('<transmission', '</transmission>'), ('<limit', '/>')):
        while start in stripped:
            i = stripped.index(start)
            stripped = stripped[:i] + stripped[stripped.index(end, i) + len(end):]
    assert stripped != text
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UrdfWarning)
        a = robot_to_dict(robot_from_urdf(text, 'base', 'tool', off_chain_links='ignore'))
        b = robot_to_dict(robot_from_urdf(stripped, 'base', 'tool', off_chain_links='ignore'))
    assert a == b


def test_urdf_rpy_extraction_inverts_rpy_matrix_even_at_gimbal_lock():
    rng = np.random.default_rng(SEED)
    cases = [rng.uniform(-math.pi, math.pi, 3) for _ in range(50)]
    cases += [np.array([0.3, HALF_PI, -1.1]), np.array([0.3, -HALF_PI, 0.7]),
              np.array([0.0, HALF_PI - 1e-9, 0.2])]
    for rpy in cases:
        rotation = rpy_matrix(rpy)
        np.testing.assert_allclose(rpy_matrix(rotation_rpy(rotation)), rotation, rtol=0,
                                   atol=EXACT)


# --- refusals ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ('name', 'base', 'tip', 'pattern'),
    [
        ('broken_number', 'a', 'b',
         r"joint 'shoulder': origin xyz: expected 3 finite numbers, got '1.0 abc 0'"),
        ('nan_mass', 'a', 'forearm',
         r"link 'forearm': inertial mass value: expected 1 finite number, got 'NaN'"),
        ('bad_inertia', 'a', 'wrist_link',
         r"link 'elbow_link': <inertial> inertia principal moments break the triangle"),
        ('bad_inertia', 'a', 'wrist_link', r"link 'wrist_link': <inertial> mass is negative"),
        ('missing_inertia_terms', 'a', 'b',
         r"link 'b': inertial <inertia> has no 'ixy' attribute"),
        ('zero_axis', 'a', 'b', r"joint 'elbow': zero axis"),
        ('unknown_link', 'a', 'b', r"joint 'j2': child link 'ghost_link' is not defined"),
        ('not_a_tree', 'a', 'c', r"joint 'loop': link 'c' already has parent joint 'j2'"),
        ('floating_in_chain', 'a', 'd',
         r"joint 'free_joint': floating joints cannot be part of the serial chain"),
        ('floating_in_chain', 'a', 'd',
         r"joint 'slide_joint': planar joints cannot be part of the serial chain"),
        ('mimic_in_chain', 'a', 'c',
         r"joint 'coupled_joint': mimics 'j1'; coupled \(mimic\) joints are not supported"),
        ('unknown_type', 'a', 'b', r"joint 'twist_joint': unknown type 'helical'"),
    ],
)
def test_urdf_rejects_bad_file_naming_the_element(name, base, tip, pattern):
    path = DATA / f'{name}.urdf'
    with pytest.raises(DescriptionError, match=pattern) as info:
        robot_from_urdf_file(path, base, tip)
    assert info.value.source == str(path)


def test_urdf_mimic_joint_off_the_chain_follows_the_off_chain_rule():
    with pytest.raises(
        DescriptionError, match=r"link 'c' hangs off the chain on moving joint 'coupled_joint'"
    ):
        robot_from_urdf_file(DATA / 'mimic_in_chain.urdf', 'a', 'b')
    ignored = robot_from_urdf_file(
        DATA / 'mimic_in_chain.urdf', 'a', 'b', off_chain_links='ignore'
    )
    lumped = robot_from_urdf_file(DATA / 'mimic_in_chain.urdf', 'a', 'b', off_chain_links='lump')
    assert ignored.joint_names == lumped.joint_names == ('j1',)
    assert (ignored.joints[0].link.body.mass, lumped.joints[0].link.body.mass) == (1.0, 2.0)


@pytest.mark.parametrize(
    ('base', 'tip', 'pattern'),
    [
        ('base', 'nowhere', r"tip_link 'nowhere' is not a link of the URDF"),
        ('nowhere', 'tool', r"base_link 'nowhere' is not a link of the URDF"),
        ('tool', 'base',
         r"tip_link 'base' is not downstream of base_link 'tool' "
         r'\(base_link is downstream of tip_link'),
        ('sensor', 'tool', r"tip_link 'tool' is not downstream of base_link 'sensor'$"),
        ('tool', 'tool', r"tip_link 'tool' is the base_link"),
        ('world', 'base', r"no moving joint between base_link 'world' and tip_link 'base'"),
    ],
)
def test_urdf_rejects_bad_chain_selection(base, tip, pattern):
    with pytest.raises(DescriptionError, match=pattern):
        features(base_link=base, tip_link=tip, off_chain_links='ignore')


@pytest.mark.parametrize(
    ('base', 'tip', 'pattern'),
    [
        ('base', 'lnk3', r"tip_link 'lnk3' is not a link of the URDF \(did you mean 'link3'"),
        ('bsae', 'tool', r"base_link 'bsae' is not a link of the URDF \(did you mean 'base'\?\)"),
        ('base', 'tool_joint',
         r"tip_link 'tool_joint' is not a link of the URDF but a joint; its child link is 'tool'"),
        ('base', 'gripper', r"tip_link 'gripper' is not a link of the URDF$"),
    ],
)
def test_a_misspelt_link_or_a_joint_name_gets_a_suggestion(base, tip, pattern):
    with pytest.raises(DescriptionError, match=pattern):
        features(base_link=base, tip_link=tip, off_chain_links='ignore')


@pytest.mark.parametrize(
    'offset', [(0, 0, 0), (0, 0, 0, 0, 0, float('nan')), ('a', 0, 0, 0, 0, 0)]
)
def test_urdf_rejects_bad_tip_offset(offset):
    with pytest.raises(DescriptionError, match=r'tip_offset: expected 6'):
        features(off_chain_links='ignore', tip_offset=offset)


@pytest.mark.parametrize(
    ('text', 'pattern'),
    [
        ("<robot name='r'><link name='a'>", r'not well-formed XML'),
        ("<model name='r'/>", r'root element is <model>, expected <robot>'),
        ("<robot><link name='a'/></robot>", r'<robot> has no name attribute'),
        ("<robot name='r'><link name='a'/><link name='&undeclared;'/></robot>",
         r'not well-formed XML.*undefined entity'),
    ],
)
def test_urdf_rejects_malformed_documents(text, pattern):
    with pytest.raises(DescriptionError, match=pattern):
        robot_from_urdf(text, 'a', 'b')


def test_urdf_refuses_billion_laughs_at_the_doctype_before_any_entity():
    """
    A URDF with a billion laughs is refused at the DOCTYPE, before any entity.

    Refused at the DOCTYPE's own line (2), before the first entity declaration (line 3) is
    read: nothing is expanded, whatever the machine's speed (no duration is asserted).
    """
    with pytest.raises(
        DescriptionError,
        match=r'line 2: the document has a DOCTYPE; DTDs, entities and external '
        r'references are refused',
    ):
        robot_from_urdf_file(DATA / 'billion_laughs.urdf', 'a', 'b')


def test_urdf_refuses_external_entity_without_reading_it(tmp_path):
    secret = tmp_path / 'secret.txt'
    marker = 'TOP-SECRET-MARKER'
    secret.write_text(marker)
    hostile = (DATA / 'external_entity.urdf').read_text().replace('SECRET_PATH', secret.as_uri())
    # refused at the DOCTYPE's line (3), before the entity declaration on line 4
    with pytest.raises(
        DescriptionError,
        match=r'line 3: the document has a DOCTYPE; DTDs, entities and external '
        r'references are refused',
    ) as info:
        robot_from_urdf(hostile, 'a', 'b')
    assert marker not in str(info.value)


def test_urdf_file_that_cannot_be_read_names_it(tmp_path):
    missing = tmp_path / 'missing.urdf'
    with pytest.raises(DescriptionError, match=r'could not read file') as info:
        robot_from_urdf_file(missing, 'a', 'b')
    assert info.value.source == str(missing)


# --- YAML round trip and the urdf_to_yaml command -----------------------------------------------


def random_state(robot, rng, samples=SAMPLES):
    n = robot.dof
    return (rng.uniform(-math.pi, math.pi, (samples, n)), rng.uniform(-2.0, 2.0, (samples, n)),
            rng.uniform(-5.0, 5.0, (samples, n)))


def output_arrays(outputs):
    g, r = outputs.gripper, outputs.reactions
    return {
        'velocity': g.velocity,
        'acceleration': g.acceleration,
        'omega': g.omega,
        'epsilon': g.epsilon,
        'velocity_local': g.velocity_local,
        'acceleration_local': g.acceleration_local,
        'force': r.force,
        'moment': r.moment,
        'force_local': r.force_local,
        'moment_local': r.moment_local,
        'effort': r.effort,
    }


def assert_same_outputs(robot_a, robot_b, tolerance=EXACT):
    q, qd, qdd = random_state(robot_a, np.random.default_rng(SEED))
    a = output_arrays(compute_outputs(robot_a, q, qd, qdd))
    b = output_arrays(compute_outputs(robot_b, q, qd, qdd))
    for key in a:
        np.testing.assert_allclose(a[key], b[key], atol=tolerance, rtol=0.0, err_msg=key)


def test_urdf_round_trips_through_yaml_text_to_identical_outputs():
    robot = features(off_chain_links='lump', tip_offset=(0.01, 0.0, 0.02, 0.1, 0.2, 0.3))
    text = yaml.safe_dump(robot_to_dict(robot), sort_keys=False)
    reloaded = load_description_text(text, 'round-trip')
    assert (
        reloaded.joint_names == robot.joint_names and reloaded.gripper.name == robot.gripper.name
    )
    assert_same_outputs(robot, reloaded)


def test_urdf_to_yaml_writes_a_loadable_description(tmp_path, capsys):
    out = tmp_path / 'features.yaml'
    code = main(
        [str(FEATURES), '--base-link', 'base', '--tip-link', 'tool', '--off-chain-links', 'lump',
         '--tip-offset', '0', '0', '0.05', '0', '0', '0', '-o', str(out)]
    )
    assert code == 0
    assert 'warning' in capsys.readouterr().err  # link2 has no <inertial>
    assert out.read_text().startswith('# Generated by urdf_to_yaml')
    expected = features(off_chain_links='lump', tip_offset=(0, 0, 0.05, 0, 0, 0))
    assert_same_outputs(expected, load_description(str(out)))


def test_urdf_to_yaml_prints_to_stdout_without_output_option(capsys):
    assert (
        main(
            [str(FEATURES), '--base-link', 'base', '--tip-link', 'tool', '--off-chain-links',
             'ignore']
        )
        == 0
    )
    data = yaml.safe_load(capsys.readouterr().out)
    assert [j['name'] for j in data['joints']] == ['j1', 'j2', 'j3']


@pytest.mark.parametrize(
    ('args', 'pattern'),
    [
        ([str(DATA / 'broken_number.urdf'), '--base-link', 'a', '--tip-link', 'b'],
         "joint 'shoulder'"),
        ([str(FEATURES), '--base-link', 'base', '--tip-link', 'tool'],
         "link 'finger' hangs off the chain"),
        (['/nonexistent/robot.urdf', '--base-link', 'a', '--tip-link', 'b'],
         'could not read file'),
        ([str(FEATURES), '--base-link', 'base'], '--tip-link'),
        (
            [str(FEATURES), '--base-link', 'base', '--tip-link', 'tool', '--off-chain-links',
             'keep'],
            'invalid choice',
        ),
    ],
)
def test_urdf_to_yaml_exits_2_with_one_clear_message(args, pattern, capsys):
    assert main(args) == 2
    captured = capsys.readouterr()
    assert pattern in captured.err
    assert 'Traceback' not in captured.err and captured.out == ''


# --- real URDFs against Pinocchio loading the same file -----------------------------------------


def robots_dir() -> Path | None:
    for entry in sys.path:
        candidate = Path(entry) / 'cmeel.prefix' / 'share' / 'example-robot-data' / 'robots'
        if candidate.is_dir():
            return candidate
    return None


@dataclass(frozen=True)
class RealCase:
    file: str
    base: str
    tip: str
    off_chain_links: str = 'error'
    tip_offset: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def __str__(self) -> str:
        return f'{Path(self.file).stem}:{self.base}->{self.tip}:{self.off_chain_links}'


REAL_CASES = [
    RealCase('ur_description/urdf/ur5_robot.urdf', 'base_link', 'tool0'),
    RealCase('ur_description/urdf/ur5_robot.urdf', 'world', 'wrist_3_link',
             tip_offset=(0.0, 0.0, 0.12, 0.0, 0.4, 0.0)),
    RealCase('panda_description/urdf/panda.urdf', 'panda_link0', 'panda_link8', 'lump'),
    RealCase('panda_description/urdf/panda.urdf', 'panda_link0', 'panda_hand', 'ignore',
             (0.0, 0.0, 0.1034, 0.0, 0.0, 0.0)),
    RealCase('panda_description/urdf/panda.urdf', 'panda_link0', 'panda_leftfinger', 'lump'),
    # base_link inside the arm, turned against the URDF root: joints above it are locked at q = 0.
    RealCase('panda_description/urdf/panda.urdf', 'panda_link2', 'panda_hand', 'lump'),
    RealCase('kinova_description/robots/kinova.urdf', 'base', 'j2s6s200_end_effector'),
    RealCase('z1_description/urdf/z1.urdf', 'world', 'link06', 'lump'),
    RealCase('tiago_description/robots/tiago.urdf', 'torso_lift_link', 'arm_tool_link', 'lump'),
    RealCase('tiago_description/robots/tiago.urdf', 'base_footprint', 'arm_tool_link', 'ignore'),
]


def pinocchio_outputs(case: RealCase, path: Path, robot, gravity_base, q, qd, qdd):
    """
    Return Pinocchio's outputs from its own URDF model of the same file.

    Pinocchio's own URDF model of the same file: joints off the chain are locked at q = 0
    (``buildReducedModel``), after zeroing the inertias of the subtrees we ignore.
    """
    pin = pytest.importorskip('pinocchio')
    full = pin.buildModelFromUrdf(str(path))
    chain_ids = [full.getJointId(name) for name in robot.joint_names]
    chain_set = set(chain_ids)
    ancestors_of_chain = set()
    for jid in chain_ids:
        ancestors_of_chain.update(full.supports[jid])
    if case.off_chain_links == 'ignore':
        for jid in range(1, full.njoints):
            parent = full.parents[jid]
            # a moving branch off the chain
            if jid not in ancestors_of_chain and parent in chain_set:
                for sub in full.subtrees[jid]:
                    full.inertias[sub] = pin.Inertia.Zero()
    locked = [jid for jid in range(1, full.njoints) if jid not in chain_set]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateFramePlacements(model, data)
    base_rotation = data.oMf[model.getFrameId(case.base)].rotation.copy()
    model.gravity.linear = base_rotation @ gravity_base

    tip = model.frames[model.getFrameId(case.tip)]
    offset = pin.SE3(rpy_matrix(case.tip_offset[3:]), np.array(case.tip_offset[:3]))
    # Pinocchio 2: parent
    tip_joint = tip.parentJoint if hasattr(tip, 'parentJoint') else tip.parent
    gripper = model.addFrame(
        pin.Frame('gripper_M', tip_joint, 0, tip.placement * offset, pin.FrameType.OP_FRAME)
    )
    data = model.createData()
    ids = [model.getJointId(name) for name in robot.joint_names]
    v_index = [model.joints[jid].idx_v for jid in ids]
    assert model.nv == robot.dof

    result = {
        k: []
        for k in ('velocity', 'acceleration', 'omega', 'epsilon', 'velocity_local',
                  'acceleration_local', 'force', 'moment', 'force_local', 'moment_local', 'effort')
    }
    for k in range(q.shape[0]):
        dq, v, a = np.zeros(model.nv), np.zeros(model.nv), np.zeros(model.nv)
        dq[v_index], v[v_index], a[v_index] = q[k], qd[k], qdd[k]
        # angle q also for continuous (cos, sin) joints
        q_pin = pin.integrate(model, pin.neutral(model), dq)
        pin.forwardKinematics(model, data, q_pin, v, a)
        pin.updateFramePlacements(model, data)
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        vel = pin.getFrameVelocity(model, data, gripper, world)
        acc = pin.getFrameClassicalAcceleration(model, data, gripper, world)
        vel_local = pin.getFrameVelocity(model, data, gripper, pin.ReferenceFrame.LOCAL)
        acc_local = pin.getFrameClassicalAcceleration(
            model, data, gripper, pin.ReferenceFrame.LOCAL
        )
        tau = pin.rnea(model, data, q_pin, v, a)
        to_base = base_rotation.T
        result['velocity'].append(to_base @ vel.linear)
        result['omega'].append(to_base @ vel.angular)
        result['acceleration'].append(to_base @ acc.linear)
        result['epsilon'].append(to_base @ acc.angular)
        result['velocity_local'].append(vel_local.linear.copy())
        result['acceleration_local'].append(acc_local.linear.copy())
        result['effort'].append(tau[v_index])
        result['force_local'].append([data.f[jid].linear.copy() for jid in ids])
        result['moment_local'].append([data.f[jid].angular.copy() for jid in ids])
        result['force'].append(
            [to_base @ data.oMi[jid].rotation @ data.f[jid].linear for jid in ids]
        )
        result['moment'].append(
            [to_base @ data.oMi[jid].rotation @ data.f[jid].angular for jid in ids]
        )
    return {key: np.array(value) for key, value in result.items()}


@pytest.mark.parametrize('case', REAL_CASES, ids=str)
def test_urdf_real_robot_agrees_with_pinocchio_loading_the_same_file(case: RealCase):
    pytest.importorskip('pinocchio')
    root = robots_dir()
    if root is None:
        pytest.skip('example-robot-data is not installed (test-only dependency)')
    path = root / case.file
    if not path.is_file():
        pytest.skip(f'{case.file} is not in this example-robot-data')
    gravity_base = np.array([0.3, -0.2, -9.80665])  # tilted, so a wrong base rotation would show
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UrdfWarning)
        robot = robot_from_urdf_file(path, case.base, case.tip, tip_offset=case.tip_offset,
                                     off_chain_links=case.off_chain_links, gravity=gravity_base)
    q, qd, qdd = random_state(robot, np.random.default_rng(SEED))
    ours = output_arrays(compute_outputs(robot, q, qd, qdd))
    reference = pinocchio_outputs(case, path, robot, gravity_base, q, qd, qdd)
    for key, expected in reference.items():
        np.testing.assert_allclose(
            ours[key], expected, atol=PINOCCHIO_TOLERANCE, rtol=0.0, err_msg=f'{case}: {key}'
        )
    # ... and the canonical YAML of the same robot loads to the same outputs.
    assert_same_outputs(
        robot, load_description_text(yaml.safe_dump(robot_to_dict(robot)), str(case))
    )


def test_urdf_real_panda_fingers_must_be_told_how_to_be_treated():
    root = robots_dir()
    if root is None:
        pytest.skip('example-robot-data is not installed (test-only dependency)')
    with pytest.raises(
        DescriptionError,
        match=r"moving joint 'panda_finger_joint1'.*\n.*moving joint 'panda_finger_joint2'",
    ):
        robot_from_urdf_file(
            root / 'panda_description/urdf/panda.urdf', 'panda_link0', 'panda_hand'
        )
    with pytest.raises(
        DescriptionError, match=r"joint 'panda_finger_joint2': mimics 'panda_finger_joint1'"
    ):
        robot_from_urdf_file(root / 'panda_description/urdf/panda.urdf', 'panda_link0',
                             'panda_rightfinger', off_chain_links='lump')


# --- hardening: long fixed runs, loops, limits, absurd values, encodings, urdf_to_yaml output ---

BODY = (
    '<inertial><origin xyz="{x} 0 0"/><mass value="{m}"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
)


def fixed_run_urdf(count, mass=0.1, step=0.001):
    """
    Return the URDF of one revolute joint followed by a row of ``count`` fixed joints.

    base -j (revolute)-> m, then ``count`` fixed joints in a row m -> f0 -> f1 ... (each +step
    in x).
    """
    links = ['<link name="base"/>', f'<link name="m">{BODY.format(x=0, m=1)}</link>']
    joints = [
        '<joint name="j" type="revolute"><parent link="base"/><child link="m"/>'
        '<axis xyz="0 0 1"/></joint>'
    ]
    parent = 'm'
    for k in range(count):
        links.append(f'<link name="f{k}">{BODY.format(x=0, m=mass)}</link>')
        joints.append(
            f'<joint name="jf{k}" type="fixed"><parent link="{parent}"/><child link="f{k}"/>'
            f'<origin xyz="{step} 0 0"/></joint>'
        )
        parent = f'f{k}'
    return '<robot name="run">' + ''.join(links + joints) + '</robot>', parent


def test_two_thousand_fixed_joints_in_a_row_are_merged_without_recursion():
    text, tip = fixed_run_urdf(2000)
    robot = robot_from_urdf(text, 'base', tip)
    body = robot.joints[0].link.body
    # by hand: 1 kg at x = 0 and 2000 x 0.1 kg at x = 0.001 k, k = 1..2000
    assert body.mass == pytest.approx(1.0 + 200.0, abs=LONG_RUN_TOLERANCE)
    assert body.com[0] == pytest.approx(0.1 * 0.001 * (2000 * 2001 / 2) / 201.0, abs=EXACT)
    np.testing.assert_allclose(robot.gripper.origin[:3, 3], [2.0, 0.0, 0.0], rtol=0,
                               atol=LONG_RUN_TOLERANCE)


def test_urdf_to_yaml_merges_a_long_fixed_run(tmp_path, capsys):
    text, tip = fixed_run_urdf(2000)
    path = tmp_path / 'run.urdf'
    path.write_text(text, encoding='utf-8')
    assert (
        main(
            [str(path), '--base-link', 'base', '--tip-link', tip, '-o', str(tmp_path / 'run.yaml')]
        )
        == 0
    )
    assert load_description(str(tmp_path / 'run.yaml')).joints[0].link.body.mass == pytest.approx(
        201.0, abs=LONG_RUN_TOLERANCE
    )


LOOP = """<robot name="loop"><link name="base">{heavy}</link><link name="a">{light}</link>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>
<joint name="close" type="fixed"><parent link="a"/><child link="base"/></joint></robot>""".format(
    heavy=BODY.format(x=0, m=50), light=BODY.format(x=0.1, m=1))


def test_a_loop_closed_by_a_fixed_joint_is_an_error_naming_its_joints():
    with pytest.raises(DescriptionError) as info:
        robot_from_urdf(LOOP, 'base', 'a')
    assert info.value.problems == [
        "joints 'j1', 'close' form a loop (link 'a' is its own ancestor); " 'URDF must be a tree'
    ]


def test_a_link_with_two_parents_names_both_joints():
    text = """<robot name="two"><link name="base"/><link name="a"/><link name="b"/>
    <joint name="ja" type="revolute"><parent link="base"/><child link="a"/></joint>
    <joint name="jb" type="revolute"><parent link="a"/><child link="b"/></joint>
    <joint name="jb2" type="fixed"><parent link="base"/><child link="b"/></joint></robot>"""
    with pytest.raises(
        DescriptionError, match=r"joint 'jb2': link 'b' already has parent joint 'jb'"
    ):
        robot_from_urdf(text, 'base', 'b')


def test_a_urdf_of_too_many_elements_is_refused_naming_the_limit():
    text = '<robot name="r">' + "<link name='x'/>" * 200_001 + '</robot>'
    with pytest.raises(DescriptionError) as info:
        robot_from_urdf(text, 'a', 'b')
    assert 'more than 200000 elements' in info.value.problems[0]
    assert 'MANIP_KINEMATICS_MAX_URDF_ELEMENTS' in info.value.problems[0]


def test_a_urdf_over_the_size_limit_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv('MANIP_KINEMATICS_MAX_URDF_BYTES', '1000')
    path = tmp_path / 'big.urdf'
    path.write_text(fixed_run_urdf(20)[0], encoding='utf-8')
    with pytest.raises(
        DescriptionError, match=r'over the limit of 1000 bytes .*MANIP_KINEMATICS_MAX_URDF_BYTES'
    ):
        robot_from_urdf_file(path, 'base', 'f19')
    with pytest.raises(DescriptionError, match=r'over the limit of 1000 bytes'):
        robot_from_urdf(path.read_text(), 'base', 'f19')


@pytest.mark.parametrize(
    'text, message',
    [
        (fixed_run_urdf(1, mass='1e300')[0],
         "link 'f0': <inertial> mass 1e+300 is absurd: the limit is 1e+06 kg"),
        (fixed_run_urdf(1, step='1e200')[0],
         "joint 'jf0': origin xyz: '1e200 0 0' is absurd: the limit is |value| <= 10000 m"),
    ],
)
def test_physically_absurd_urdf_values_are_refused(text, message):
    with pytest.raises(DescriptionError) as info:
        robot_from_urdf(text, 'base', 'f0')
    assert message in info.value.problems


def test_an_absurd_tip_offset_is_refused():
    text, tip = fixed_run_urdf(1)
    with pytest.raises(DescriptionError, match=r'tip_offset: .* is absurd: the limits are'):
        robot_from_urdf(text, 'base', tip, tip_offset=(0, 0, 1e200, 0, 0, 0))
    with pytest.raises(DescriptionError, match=r'tip_offset: expected 6 numbers'):
        robot_from_urdf(text, 'base', tip, tip_offset=(0, 0, 10 ** 400, 0, 0, 0))


@pytest.mark.parametrize('encoding', ['ISO-8859-1', 'UTF-16'])
def test_a_urdf_declaring_its_encoding_loads_from_its_bytes(tmp_path, encoding):
    text = (
        fixed_run_urdf(1)[0]
        .replace('name="f0"', 'name="bras_é"')
        .replace('link="f0"', 'link="bras_é"')
    )
    path = tmp_path / 'encoded.urdf'
    path.write_bytes(
        f'<?xml version="1.0" encoding="{encoding}"?>\n{text}'.encode(encoding.lower())
    )
    robot = robot_from_urdf_file(path, 'base', 'bras_é')
    assert robot.gripper.name == 'bras_é'
    assert robot.joints[0].link.body.mass == pytest.approx(1.1, abs=EXACT)  # 1 + 0.1 kg


def test_urdf_to_yaml_never_writes_over_its_input(tmp_path, capsys):
    path = tmp_path / 'robot.urdf'
    path.write_text(fixed_run_urdf(1)[0], encoding='utf-8')
    before = path.read_bytes()
    for extra in ([], ['--force']):
        assert (
            main([str(path), '--base-link', 'base', '--tip-link', 'f0', '-o', str(path), *extra])
            == 2
        )
        assert 'is the input URDF' in capsys.readouterr().err
    assert path.read_bytes() == before


def test_urdf_to_yaml_replaces_an_existing_file_only_with_force(tmp_path, capsys):
    path = tmp_path / 'robot.urdf'
    path.write_text(fixed_run_urdf(1)[0], encoding='utf-8')
    out = tmp_path / 'notes.yaml'
    out.write_text('my notes\n', encoding='utf-8')
    args = [str(path), '--base-link', 'base', '--tip-link', 'f0', '-o', str(out)]
    assert main(args) == 2
    assert 'exists (use --force to replace it)' in capsys.readouterr().err
    assert out.read_text() == 'my notes\n'
    assert main(args + ['--force']) == 0
    assert load_description(str(out)).joint_names == ('j',)
    # no temporary left
    assert sorted(p.name for p in tmp_path.iterdir()) == ['notes.yaml', 'robot.urdf']


def test_urdf_to_yaml_notes_the_topic_names_of_awkward_joint_names(tmp_path, capsys):
    text = fixed_run_urdf(0)[0].replace('name="j"', 'name="joint-1"')
    path = tmp_path / 'robot.urdf'
    path.write_text(text, encoding='utf-8')
    assert main([str(path), '--base-link', 'base', '--tip-link', 'm']) == 0
    captured = capsys.readouterr()
    note = "joint 'joint-1' is not a topic-name token: its reactions go to reactions/joint_1"
    assert f'# {note}' in captured.out and note in captured.err
    assert yaml.safe_load(captured.out)['joints'][0]['name'] == 'joint-1'


def test_the_massless_links_warning_is_capped():
    text, tip = fixed_run_urdf(0)
    links = ''.join(f'<link name="e{k}"/>' for k in range(100))
    joints = ''.join(
        f'<joint name="je{k}" type="fixed"><parent link="{"m" if k == 0 else f"e{k - 1}"}"/>'
        f'<child link="e{k}"/></joint>'
        for k in range(100)
    )
    text = text.replace('</robot>', links + joints + '</robot>')
    with pytest.warns(UrdfWarning) as caught:
        robot_from_urdf(text, 'base', 'e99')
    message = str(caught[0].message)
    assert message.endswith(
        'e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11, e12, e13, e14, e15, e16, e17, e18, '
        'e19 and 80 more'
    )
