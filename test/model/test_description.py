"""
The robot description loader: bundled files, defaults, DH rows, and validation.

Expected values come from closed forms written here (the standard DH product, the UR5e home pose,
the URDF rewrite of a DH row), never from the loader's own output.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

from manip_kinematics.errors import DescriptionError
from manip_kinematics.method.kinematics import forward_kinematics
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import (
    bundled_descriptions,
    did_you_mean,
    inertia_problem,
    JointType,
    load_description,
    load_description_text,
    parse_body,
    RigidBody,
    robot_from_dict,
)
import numpy as np
import pytest
from support.random_chains import random_states
from support.reference_pinocchio import build, reference
import yaml

EXPECTED_BUNDLED = {'angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof', 'ur5e'}
LIMITS_RELATIVE_TOLERANCE = 1e-9
"""Agreement with Pinocchio at the limits, as a fraction of the largest component of an output."""
SAME_ARM_TOLERANCE = 1e-12
"""Two descriptions of one arm must agree to rounding (m, m/s^2, N, N m)."""
UR5E_HOME_TOLERANCE = 1e-12
"""The UR5e home pose is a sum of DH lengths (m)."""
ROUNDING = 1e-15
"""Entries of unit axes and rotation matrices (values <= 1): float64 rounding, a few ulps."""


def _two_joint() -> dict[str, Any]:
    """Return a small valid description mapping that each validation test breaks in one place."""
    return {
        'name': 'two',
        'base_frame': 'base',
        'gravity': [0.0, 0.0, -9.81],
        'joints': [
            {
                'name': 'a',
                'type': 'revolute',
                'origin': {'xyz': [0.0, 0.0, 0.1], 'rpy': [0.0, 0.0, 0.0]},
                'axis': [0.0, 0.0, 1.0],
                'link': {'name': 'link_a', 'mass': 1.0, 'com': [0.0, 0.0, 0.1],
                         'inertia': {'ixx': 0.01, 'iyy': 0.01, 'izz': 0.01}},
            },
            {
                'name': 'b',
                'type': 'prismatic',
                'origin': {'xyz': [0.2, 0.0, 0.0]},
                'axis': [1.0, 0.0, 0.0],
                'link': {'name': 'link_b', 'mass': 0.5, 'com': [0.1, 0.0, 0.0],
                         'inertia': {'ixx': 0.001, 'iyy': 0.002, 'izz': 0.002}},
            },
        ],
        'gripper': {'name': 'tool', 'origin': {'xyz': [0.05, 0.0, 0.0]}},
        'payload': {'mass': 0.2},
    }


def _problems(data: Any) -> list[str]:
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data, 'test.yaml')
    return info.value.problems


# --- bundled descriptions ---------------------------------------------------------------------


def test_bundled_descriptions_are_the_documented_five() -> None:
    assert set(bundled_descriptions()) == EXPECTED_BUNDLED


@pytest.mark.parametrize('name', sorted(EXPECTED_BUNDLED))
def test_every_bundled_description_loads_as_written(name: str) -> None:
    path = bundled_descriptions()[name]
    raw = yaml.safe_load(path.read_text(encoding='utf-8'))
    robot = load_description(name)
    assert robot.name == raw['name']
    assert robot.joint_names == tuple(j['name'] for j in raw['joints'])
    assert [j.type.value for j in robot.joints] == [j['type'] for j in raw['joints']]
    assert [j.link.body.mass for j in robot.joints] == [
        j['link'].get('mass', 0.0) for j in raw['joints']
    ]
    for joint in robot.joints:
        assert np.linalg.norm(joint.axis) == pytest.approx(1.0, rel=0, abs=ROUNDING)
        assert inertia_problem(joint.link.body.inertia) is None
        rotation = joint.origin[:3, :3]
        assert np.allclose(rotation @ rotation.T, np.eye(3), rtol=0.0, atol=ROUNDING)
    # Loading by path gives the same robot as loading by bundled name.
    by_path = load_description(str(path))
    assert np.array_equal(forward_kinematics(by_path, np.zeros(robot.dof)),
                          forward_kinematics(robot, np.zeros(robot.dof)))


def test_a_bundled_name_wins_over_a_file_of_that_name_in_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    impostor = _two_joint()
    (tmp_path / 'angular_3dof').write_text(yaml.safe_dump(impostor), encoding='utf-8')
    monkeypatch.chdir(tmp_path)
    assert load_description('angular_3dof').joint_names == ('phi', 'theta1', 'theta2')
    assert load_description('./angular_3dof').joint_names == ('a', 'b')


# --- defaults ---------------------------------------------------------------------------------


def test_loader_takes_a_missing_origin_as_identity() -> None:
    data = _two_joint()
    del data['joints'][0]['origin']
    del data['gripper']['origin']
    robot = robot_from_dict(data)
    assert np.array_equal(robot.joints[0].origin, np.eye(4))
    assert np.array_equal(robot.gripper.origin, np.eye(4))


def test_loader_takes_missing_origin_parts_as_zero() -> None:
    data = _two_joint()
    data['joints'][0]['origin'] = {'rpy': [0.0, 0.0, 0.0]}
    robot = robot_from_dict(data)
    assert np.array_equal(robot.joints[0].origin, np.eye(4))
    assert np.array_equal(robot.joints[1].origin[:3, :3], np.eye(3))  # origin without rpy


def test_loader_takes_missing_inertia_terms_as_zero() -> None:
    data = _two_joint()
    data['joints'][0]['link']['inertia'] = {'ixx': 0.02, 'iyy': 0.03, 'izz': 0.04}
    del data['joints'][1]['link']['inertia']
    del data['joints'][1]['link']['com']
    robot = robot_from_dict(data)
    assert np.array_equal(robot.joints[0].link.body.inertia, np.diag([0.02, 0.03, 0.04]))
    assert np.array_equal(robot.joints[1].link.body.inertia, np.zeros((3, 3)))
    assert np.array_equal(robot.joints[1].link.body.com, np.zeros(3))


def test_loader_defaults_gravity_base_frame_and_payload() -> None:
    data = _two_joint()
    for key in ('gravity', 'base_frame', 'payload'):
        del data[key]
    robot = robot_from_dict(data)
    assert np.array_equal(robot.gravity, [0.0, 0.0, -9.80665])
    assert robot.base_frame == 'base'
    assert robot.payload.mass == 0.0 and not np.any(robot.payload.inertia)


def test_loader_normalises_the_axis() -> None:
    data = _two_joint()
    data['joints'][0]['axis'] = [0.0, 3.0, 4.0]
    robot = robot_from_dict(data)
    assert np.allclose(robot.joints[0].axis, [0.0, 0.6, 0.8], rtol=0.0, atol=ROUNDING)  # /5


# --- DH rows equal the explicit-origin form ---------------------------------------------------


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _dh_matrix(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Textbook standard DH ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, written out here."""
    rz = np.eye(4)
    rz[:2, :2] = [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
    tz, tx, rx = np.eye(4), np.eye(4), np.eye(4)
    tz[2, 3], tx[0, 3] = d, a
    rx[:3, :3] = _rot_x(alpha)
    return rz @ tz @ tx @ rx


def _ur5e_raw() -> dict[str, Any]:
    return yaml.safe_load(bundled_descriptions()['ur5e'].read_text(encoding='utf-8'))


def _explicit_from_dh(raw: dict[str, Any]) -> dict[str, Any]:
    """
    Return the same arm with URDF-style placements.

    The same arm with URDF-style placements: joint i sits at ``Tx(a_{i-1}) Rx(alpha_{i-1})
    Tz(d_i)`` (xyz = (a, -sin(alpha) d, cos(alpha) d), rpy = (alpha, 0, 0)) with axis z, and link
    data move from DH frame i into the link frame by ``Tx(a_i) Rx(alpha_i)``.
    """
    data = copy.deepcopy(raw)
    a_prev, alpha_prev = 0.0, 0.0
    for joint in data['joints']:
        dh = joint.pop('dh')
        a, alpha, d, theta = (float(dh.get(k, 0.0)) for k in ('a', 'alpha', 'd', 'theta'))
        assert theta == 0.0  # the UR5e rows have no theta offset; the hand rewrite relies on it
        joint['origin'] = {
            'xyz': [a_prev, -math.sin(alpha_prev) * d, math.cos(alpha_prev) * d],
            'rpy': [alpha_prev, 0.0, 0.0],
        }
        joint['axis'] = [0.0, 0.0, 1.0]
        link = joint['link']
        rot = _rot_x(alpha)
        link['com'] = list(rot @ np.array(link['com'], dtype=float) + [a, 0.0, 0.0])
        terms = link['inertia']
        inertia = np.array(
            [[terms.get('ixx', 0.0), terms.get('ixy', 0.0), terms.get('ixz', 0.0)],
             [terms.get('ixy', 0.0), terms.get('iyy', 0.0), terms.get('iyz', 0.0)],
             [terms.get('ixz', 0.0), terms.get('iyz', 0.0), terms.get('izz', 0.0)]]
        )
        moved = rot @ inertia @ rot.T
        link['inertia'] = {
            'ixx': moved[0, 0], 'iyy': moved[1, 1], 'izz': moved[2, 2],
            'ixy': moved[0, 1], 'ixz': moved[0, 2], 'iyz': moved[1, 2],
        }
        a_prev, alpha_prev = a, alpha
    tool = np.eye(4)
    tool[0, 3] = a_prev
    tool[:3, :3] = _rot_x(alpha_prev)
    origin = data['gripper']['origin']
    assert not np.any(origin['xyz']) and not np.any(origin['rpy'])  # the DH rows hold it all
    data['gripper']['origin'] = {'xyz': list(tool[:3, 3]), 'rpy': [alpha_prev, 0.0, 0.0]}
    return data


def test_ur5e_dh_rows_give_the_textbook_dh_product() -> None:
    raw = _ur5e_raw()
    robot = load_description('ur5e')
    states = random_states(robot, seed=11, samples=16)
    poses = forward_kinematics(robot, states.q)
    for q, pose in zip(states.q, poses):
        expected = np.eye(4)
        for row, qi in zip(raw['joints'], q):
            dh = row['dh']
            expected = expected @ _dh_matrix(dh['a'], dh['alpha'], dh['d'], dh['theta'] + qi)
        assert np.allclose(pose, expected, rtol=0.0, atol=SAME_ARM_TOLERANCE)


def test_ur5e_home_pose_is_the_sum_of_dh_lengths() -> None:
    raw = _ur5e_raw()
    a = [j['dh']['a'] for j in raw['joints']]
    d = [j['dh']['d'] for j in raw['joints']]
    # At q = 0 the UR arm is stretched along -x: x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    expected = np.array([a[1] + a[2], -(d[3] + d[5]), d[0] - d[4]])
    pose = forward_kinematics(load_description('ur5e'), np.zeros(6))[0]
    assert np.allclose(pose[:3, 3], expected, rtol=0.0, atol=UR5E_HOME_TOLERANCE)


def test_dh_rows_equal_the_explicit_origin_form() -> None:
    dh_robot = load_description('ur5e')
    explicit = robot_from_dict(_explicit_from_dh(_ur5e_raw()), 'ur5e_explicit')
    states = random_states(dh_robot, seed=12, samples=32)
    assert np.allclose(forward_kinematics(dh_robot, states.q),
                       forward_kinematics(explicit, states.q), rtol=0.0, atol=SAME_ARM_TOLERANCE)
    a = compute_outputs(dh_robot, states.q, states.qd, states.qdd)
    b = compute_outputs(explicit, states.q, states.qd, states.qdd)
    for name in ('velocity', 'acceleration', 'omega', 'epsilon', 'velocity_local',
                 'acceleration_local'):
        assert np.allclose(
            getattr(a.gripper, name), getattr(b.gripper, name), rtol=0.0, atol=SAME_ARM_TOLERANCE
        ), name
    for name in ('force', 'moment', 'force_local', 'moment_local', 'effort'):
        assert np.allclose(getattr(a.reactions, name), getattr(b.reactions, name), rtol=0.0,
                           atol=SAME_ARM_TOLERANCE), name


def test_dh_row_theta_offset_and_trailing_alpha_reach_the_gripper() -> None:
    """
    A one-joint DH arm with a theta offset and a non-zero a, alpha reaches the gripper.

    The gripper is DH frame 1.
    """
    a, alpha, d, theta = 0.3, 0.7, 0.2, 0.4
    data = {
        'name': 'dh1',
        'joints': [
            {
                'name': 'j',
                'type': 'revolute',
                'dh': {'a': a, 'alpha': alpha, 'd': d, 'theta': theta},
                'link': {'name': 'l', 'mass': 1.0},
            }
        ],
    }
    robot = robot_from_dict(data)
    q = 0.9
    assert np.allclose(
        forward_kinematics(robot, [q])[0], _dh_matrix(a, alpha, d, theta + q), rtol=0.0,
        atol=ROUNDING
    )


# --- validation: every problem at once, each with its key path --------------------------------


def test_loader_reports_every_problem_at_once_with_key_paths() -> None:
    data = _two_joint()
    data['gravity'] = [0.0, -9.81]
    data['colour'] = 'red'
    data['joints'][0]['type'] = 'screw'
    data['joints'][0]['link']['mass'] = -2.0
    data['joints'][1]['axis'] = [0.0, 0.0, 0.0]
    data['joints'][1]['link']['inertia'] = {'ixx': -1.0, 'iyy': 1.0, 'izz': 1.0}
    data['payload']['com'] = [0.0, 'x', 0.0]
    problems = _problems(data)
    expected_prefixes = ['description.colour: unknown key',
                         'gravity: expected a list of 3 numbers',
                         "joints[0].type: unknown joint type 'screw'",
                         'joints[0].link.mass: negative mass', 'joints[1].axis: zero axis',
                         'joints[1].link.inertia: not positive semi-definite',
                         'payload.com[1]: expected a number']
    for prefix in expected_prefixes:
        assert any(p.startswith(prefix) for p in problems), (prefix, problems)
    assert len(problems) == len(expected_prefixes), problems


def test_loader_rejects_non_positive_semi_definite_inertia() -> None:
    data = _two_joint()
    data['joints'].append(copy.deepcopy(data['joints'][1]))
    data['joints'][2]['name'], data['joints'][2]['link']['name'] = 'c', 'link_c'
    data['joints'][2]['link']['inertia'] = {'ixx': 1.0, 'iyy': 1.0, 'izz': 1.0, 'ixy': 2.0}
    with pytest.raises(
        DescriptionError, match=r'joints\[2\]\.link\.inertia: not positive semi-definite'
    ) as info:
        robot_from_dict(data)
    assert len(info.value.problems) == 1


def test_loader_rejects_inertia_breaking_the_triangle_inequality() -> None:
    data = _two_joint()
    data['joints'][0]['link']['inertia'] = {'ixx': 1.0, 'iyy': 1.0, 'izz': 3.0}
    with pytest.raises(
        DescriptionError,
        match=r'joints\[0\]\.link\.inertia: principal moments break the triangle inequality',
    ):
        robot_from_dict(data)


def test_loader_accepts_a_thin_rod_on_the_triangle_boundary() -> None:
    data = _two_joint()
    # I1 + I3 = I2 exactly
    data['joints'][0]['link']['inertia'] = {'ixx': 1.0, 'iyy': 1.0, 'izz': 0.0}
    assert robot_from_dict(data).joints[0].link.body.inertia[0, 0] == 1.0


def test_loader_rejects_unknown_joint_type() -> None:
    data = _two_joint()
    data['joints'][1]['type'] = 'spherical'
    with pytest.raises(
        DescriptionError, match=r"joints\[1\]\.type: unknown joint type 'spherical'"
    ):
        robot_from_dict(data)


def test_loader_rejects_negative_mass() -> None:
    data = _two_joint()
    data['payload']['mass'] = -0.1
    with pytest.raises(DescriptionError, match=r'payload\.mass: negative mass -0\.1'):
        robot_from_dict(data)


@pytest.mark.parametrize(
    ('where', 'value', 'path'),
    [(('gravity',), [0.0, 0.0], 'gravity'),
     (('joints', 0, 'axis'), [0.0, 1.0], r'joints\[0\]\.axis'),
     (('joints', 0, 'origin', 'xyz'), [0.0, 0.0, 0.0, 1.0], r'joints\[0\]\.origin\.xyz'),
     (('joints', 1, 'link', 'com'), 0.5, r'joints\[1\]\.link\.com'),
     (('gripper', 'origin', 'rpy'), [0.0], r'gripper\.origin\.rpy')],
)
def test_loader_rejects_bad_vector_lengths(where: tuple[Any, ...], value: Any, path: str) -> None:
    data = _two_joint()
    node = data
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    with pytest.raises(DescriptionError, match=path + ': expected a list of 3 numbers') as info:
        robot_from_dict(data)
    assert len(info.value.problems) == 1


def test_loader_rejects_duplicate_joint_and_frame_names() -> None:
    data = _two_joint()
    data['joints'][1]['name'] = 'a'
    data['joints'][1]['link']['name'] = 'base'
    problems = _problems(data)
    assert any(
        p.startswith("joints[1].name: duplicate joint name 'a'") for p in problems
    ), problems
    assert any(
        p.startswith("joints[1].link.name: duplicate frame name 'base'") for p in problems
    ), problems


def test_loader_rejects_gripper_named_like_a_link() -> None:
    data = _two_joint()
    data['gripper']['name'] = 'link_b'
    with pytest.raises(DescriptionError, match=r"duplicate frame name 'link_b'"):
        robot_from_dict(data)


def test_loader_accepts_a_gripper_that_is_the_last_link_frame_itself() -> None:
    data = _two_joint()
    data['gripper'] = {'name': 'link_b'}  # same name, identity placement: one frame, not two
    assert robot_from_dict(data).gripper.name == 'link_b'


def test_loader_rejects_zero_axis() -> None:
    data = _two_joint()
    data['joints'][0]['axis'] = [0.0, 0.0, 0.0]
    with pytest.raises(DescriptionError, match=r'joints\[0\]\.axis: zero axis'):
        robot_from_dict(data)


@pytest.mark.parametrize(
    ('where', 'path'),
    [((), r'description\.colour'), (('joints', 0), r'joints\[0\]\.colour'),
     (('joints', 0, 'link'), r'joints\[0\]\.link\.colour'),
     (('joints', 1, 'link', 'inertia'), r'joints\[1\]\.link\.inertia\.colour'),
     (('joints', 0, 'origin'), r'joints\[0\]\.origin\.colour'), (('gripper',), r'gripper\.colour'),
     (('payload',), r'payload\.colour')],
)
def test_loader_rejects_unknown_keys(where: tuple[Any, ...], path: str) -> None:
    data = _two_joint()
    node = data
    for key in where:
        node = node[key]
    node['colour'] = 'red'
    with pytest.raises(DescriptionError, match=path + ': unknown key'):
        robot_from_dict(data)


@pytest.mark.parametrize('value', ['heavy', True, None, [1.0]])
def test_loader_rejects_non_numbers(value: Any) -> None:
    data = _two_joint()
    data['joints'][0]['link']['mass'] = value
    with pytest.raises(DescriptionError, match=r'joints\[0\]\.link\.mass: expected a number'):
        robot_from_dict(data)


def test_loader_rejects_nan_and_infinity_from_yaml() -> None:
    text = yaml.safe_dump(_two_joint())
    text = text.replace('ixx: 0.01', 'ixx: .nan').replace('- -9.81', '- -.inf')
    with pytest.raises(DescriptionError) as info:
        load_description_text(text, 'nan.yaml')
    problems = info.value.problems
    assert any(
        p.startswith('joints[0].link.inertia.ixx: expected a finite number') for p in problems
    ), problems
    assert any(p.startswith('gravity[2]: expected a finite number') for p in problems), problems
    assert 'nan.yaml' in str(info.value)


def test_loader_rejects_a_mapping_where_a_list_of_joints_is_expected() -> None:
    data = _two_joint()
    data['joints'] = {'a': 1}
    with pytest.raises(DescriptionError, match='joints: expected a non-empty list of joints'):
        robot_from_dict(data)


def test_loader_rejects_both_dh_and_origin() -> None:
    data = _two_joint()
    data['joints'][0]['dh'] = {'a': 0.1}
    with pytest.raises(
        DescriptionError, match=r'joints\[0\]: give either dh or origin/axis, not both'
    ):
        robot_from_dict(data)


def test_loader_rejects_a_top_level_that_is_not_a_mapping() -> None:
    with pytest.raises(DescriptionError, match='description: expected a mapping'):
        load_description_text('- just\n- a list\n')


def test_parse_body_raises_with_every_bad_key() -> None:
    with pytest.raises(DescriptionError) as info:
        parse_body({'mass': -1.0, 'com': [0.0, 0.0], 'inertia': {'ixx': 'a'}}, 'payload')
    problems = info.value.problems
    assert any(p.startswith('payload.mass: negative mass') for p in problems)
    assert any(p.startswith('payload.com: expected a list of 3 numbers') for p in problems)
    assert any(p.startswith('payload.inertia.ixx: expected a number') for p in problems)


def test_parse_body_reads_a_valid_body() -> None:
    body = parse_body(
        {'mass': 2.0, 'com': [0.1, 0.0, 0.0], 'inertia': {'ixx': 0.3, 'iyy': 0.3, 'izz': 0.5}},
        'payload',
    )
    assert isinstance(body, RigidBody)
    assert body.mass == 2.0 and np.array_equal(body.com, [0.1, 0.0, 0.0])
    assert np.array_equal(body.inertia, np.diag([0.3, 0.3, 0.5]))


# --- YAML safety and files --------------------------------------------------------------------


def test_loader_does_not_execute_python_tags(tmp_path: Path) -> None:
    marker = tmp_path / 'executed'
    text = f"!!python/object/apply:builtins.open [{str(marker)!r}, 'w']\n"
    with pytest.raises(DescriptionError, match='could not load YAML'):
        load_description_text(text, 'evil.yaml')
    path = tmp_path / 'evil.yaml'
    path.write_text(
        'name: !!python/object:manip_kinematics.model.description.Robot {}\n', encoding='utf-8'
    )
    with pytest.raises(DescriptionError, match='could not load YAML'):
        load_description(str(path))
    assert not marker.exists()


def test_missing_file_error_names_the_file_and_lists_bundled_names(tmp_path: Path) -> None:
    missing = tmp_path / 'nope.yaml'
    with pytest.raises(DescriptionError, match='nope.yaml') as info:
        load_description(str(missing))
    message = str(info.value)
    for name in EXPECTED_BUNDLED:
        assert name in message


def test_unknown_bundled_name_lists_bundled_names() -> None:
    with pytest.raises(DescriptionError, match='no bundled description of that name') as info:
        load_description('scara_4dof')
    assert all(name in info.value.problems[0] for name in EXPECTED_BUNDLED)


def test_a_misspelt_bundled_name_gets_a_suggestion() -> None:
    with pytest.raises(DescriptionError, match=r"\(did you mean 'ur5e'\?\)$"):
        load_description('ur5')


def test_did_you_mean_offers_the_closest_names_best_first_and_nothing_when_none_is_close() -> None:
    known = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint']
    assert did_you_mean('elbow', known) == " (did you mean 'elbow_joint'?)"
    assert did_you_mean('shoulder_pan', known).startswith(" (did you mean 'shoulder_pan_joint'")
    assert did_you_mean('shoulder_lift_jiont', known).startswith(
        " (did you mean 'shoulder_lift_joint'")
    assert did_you_mean('wrist', known) == ''
    assert did_you_mean('x', []) == ''


def test_invalid_yaml_syntax_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / 'broken.yaml'
    path.write_text('name: [unclosed\n', encoding='utf-8')
    with pytest.raises(DescriptionError, match='could not load YAML') as info:
        load_description(str(path))
    assert info.value.source == str(path)


def test_a_file_with_problems_reports_its_path(tmp_path: Path) -> None:
    data = _two_joint()
    data['joints'][0]['type'] = 'screw'
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    with pytest.raises(DescriptionError, match='bad.yaml') as info:
        load_description(str(path))
    assert info.value.problems == [
        "joints[0].type: unknown joint type 'screw' (expected revolute or prismatic)"
    ]


def test_joint_types_are_read_from_text() -> None:
    robot = robot_from_dict(_two_joint())
    assert [j.type for j in robot.joints] == [JointType.REVOLUTE, JointType.PRISMATIC]


def test_model_arrays_are_read_only_so_cached_constants_cannot_go_stale():
    robot = load_description('angular_3dof')
    payload = RigidBody(2.0, [0.0, 0.0, 0.1], np.eye(3) * 1e-3)
    for array in (robot.gravity, robot.joints[0].origin, robot.joints[0].axis,
                  robot.joints[0].link.body.com, robot.gripper.origin, payload.com,
                  payload.inertia):
        with pytest.raises(ValueError, match='read-only'):
            array[0] = 1.0


def test_model_copies_the_arrays_it_is_given():
    com = np.array([0.0, 0.0, 0.1])
    body = RigidBody(1.0, com, np.zeros((3, 3)))
    com[2] = 5.0
    assert body.com[2] == 0.1


# --- hardening: resources, tracebacks, absurd values, names, duplicate keys, encodings ---------

ANGULAR_YAML = bundled_descriptions()['angular_3dof']


def _angular() -> dict[str, Any]:
    return yaml.safe_load(ANGULAR_YAML.read_text(encoding='utf-8'))


def _nested_aliases(levels: int = 9, fan: int = 9) -> str:
    """
    Return a "billion laughs": each level lists the previous one ``fan`` times.

    It is 1.9 KB of text for ~9^9 nodes.
    """
    lines = ['l0: &l0 [' + ', '.join(['0.0'] * fan) + ']']
    for k in range(1, levels + 1):
        lines.append(f'l{k}: &l{k} [' + ', '.join([f'*l{k - 1}'] * fan) + ']')
    return '\n'.join(lines) + '\nname: bomb\njoints: *l%d\n' % levels


def test_nested_aliases_are_refused_within_bounded_memory(tmp_path: Path) -> None:
    """
    Nested aliases are refused within bounded memory.

    Run in a child limited to 1 GiB of address space: without the node count the child
    dies of a MemoryError (or the CPU limit) quoting the expanded value.
    """
    from support.bounded_run import run_python

    path = tmp_path / 'bomb.yaml'
    path.write_text(_nested_aliases(), encoding='utf-8')
    assert path.stat().st_size < 2_000
    code = (
        'import sys\nfrom manip_kinematics.model.description import load_description\n'
        'from manip_kinematics.errors import DescriptionError\n'
        'try:\n    load_description(sys.argv[1])\nexcept DescriptionError as e:\n    print(e)\n'
    )
    result = run_python(code, str(path))
    assert result.returncode == 0, result.stderr[-2000:]
    assert 'more than 100000 nodes with aliases expanded' in result.stdout
    assert 'MANIP_KINEMATICS_MAX_YAML_NODES' in result.stdout


def test_an_alias_inside_the_node_it_names_is_refused() -> None:
    with pytest.raises(
        DescriptionError, match=r"joints\[0\] \(line 1\): alias \*'a' inside the node it names"
    ):
        load_description_text('joints: &a [*a]\n')


def test_a_description_file_over_the_size_limit_is_refused_before_it_is_read(
    tmp_path: Path, monkeypatch
) -> None:
    path = tmp_path / 'big.yaml'
    path.write_text(
        'name: big\n' + ''.join(f'unknown_{k}: 1\n' for k in range(120_000)), encoding='utf-8'
    )
    assert path.stat().st_size > 1 << 20
    with pytest.raises(DescriptionError) as info:
        load_description(str(path))
    assert info.value.problems == [
        f'description file {path}: {path.stat().st_size} bytes, over the limit of 1048576 bytes '
        '(size of a YAML description; set MANIP_KINEMATICS_MAX_DESCRIPTION_BYTES to raise it)']
    monkeypatch.setenv('MANIP_KINEMATICS_MAX_DESCRIPTION_BYTES', str(4 << 20))
    monkeypatch.setenv('MANIP_KINEMATICS_MAX_YAML_NODES', '1000000')
    with pytest.raises(DescriptionError, match='unknown key') as info:
        load_description(str(path))
    assert len(info.value.problems) == 21  # 20 listed, then a count of the rest
    assert info.value.problems[-1] == '... and 119981 more'
    assert '120001 problem(s)' in str(info.value)


def test_the_problem_list_is_capped_with_a_count_of_the_rest() -> None:
    data = _angular()
    data.update({f'extra_{k}': k for k in range(500)})
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data)
    expected = ('unknown key (expected one of: name, base_frame, gravity, joints, gripper, '
                'payload, drive)')
    assert info.value.problems[:20] == [f'description.extra_{k}: {expected}' for k in range(20)]
    assert info.value.problems[-1] == '... and 480 more'
    assert str(info.value).count('\n') == 21
    assert '500 problem(s)' in str(info.value)


def test_a_huge_value_is_quoted_short_in_the_message() -> None:
    data = _angular()
    data['joints'] = {'x': ['y' * 10_000] * 1_000}
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data)
    assert len(str(info.value)) < 300


@pytest.mark.parametrize('value', [10 ** 400, -(10 ** 309)], ids=['1e400', '-1e309'])
def test_integers_beyond_the_float_range_are_a_problem_not_an_overflow(value: int) -> None:
    data = _angular()
    data['joints'][0]['link']['mass'] = value
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data)
    assert info.value.problems == [
        'joints[0].link.mass: expected a finite number, got <an integer of about '
        f'{len(str(abs(value)))} digits>']


def test_an_integer_of_over_4300_digits_in_yaml_is_refused() -> None:
    text = ANGULAR_YAML.read_text(encoding='utf-8').replace(
        '      mass: 4.0\n', '      mass: ' + '7' * 5000 + '\n'
    )
    with pytest.raises(DescriptionError) as info:
        load_description_text(text)
    assert 'an integer of 5000 characters; at most 100 are read' in info.value.problems[0]


def test_deeply_nested_yaml_is_refused_not_a_recursion_error() -> None:
    text = 'name: deep\njoints: ' + '[' * 900 + ']' * 900 + '\n'
    with pytest.raises(DescriptionError) as info:
        load_description_text(text)
    assert 'nested deeper than 64 levels' in info.value.problems[0]
    assert 'MANIP_KINEMATICS_MAX_YAML_DEPTH' in info.value.problems[0]


def test_duplicate_keys_are_refused_with_their_key_path() -> None:
    text = ANGULAR_YAML.read_text(encoding='utf-8').replace(
        '      mass: 4.0\n', '      mass: 4.0\n      mass: 40.0\n'
    )
    assert text.count('mass: 40.0') == 1
    with pytest.raises(DescriptionError) as info:
        load_description_text(text)
    assert info.value.problems[0].startswith('joints[1].link.mass: duplicate key (line ')
    assert 'first given at line' in info.value.problems[0]


@pytest.mark.parametrize(
    'where, value, message',
    [
        (('payload', 'mass'), 1e300,
         'payload.mass: 1e+300 is absurd: the limit is |value| <= 1e+06 kg'),
        (('payload', 'com'), [0.0, 1e200, 0.0],
         'payload.com[1]: 1e+200 is absurd: the limit is |value| <= 10000 m'),
        (('joints', 0, 'link', 'mass'), 1e308,
         'joints[0].link.mass: 1e+308 is absurd: the limit is |value| <= 1e+06 kg'),
        (('joints', 1, 'origin', 'xyz'), [1e20, 0, 0], 'joints[1].origin.xyz[0]: 1e+20 is absurd'),
        (('joints', 1, 'origin', 'rpy'), [0, 1e9, 0],
         'joints[1].origin.rpy[1]: 1e+09 is absurd: the limit is |value| <= 10000 rad'),
        (('gravity',), [0.0, 0.0, -1e10],
         'gravity[2]: -1e+10 is absurd: the limit is |value| <= 1000 m/s^2'),
        (('payload', 'inertia', 'ixx'), 1e30,
         'payload.inertia.ixx: 1e+30 is absurd: the limit is |value| <= 1e+09 kg m^2'),
    ],
)
def test_physically_absurd_values_are_refused(
    where: tuple[Any, ...], value: Any, message: str
) -> None:
    data = _angular()
    data.setdefault('payload', {'mass': 1.0})
    target = data
    for key in where[:-1]:
        target = target.setdefault(key, {}) if isinstance(key, str) else target[key]
    target[where[-1]] = value
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data)
    assert any(p.startswith(message) for p in info.value.problems), info.value.problems


def test_absurd_payload_parameters_are_refused_as_the_description_would_be() -> None:
    from manip_kinematics.model.payload import parse_payload, PayloadValues

    with pytest.raises(DescriptionError, match=r'payload.mass: 1e\+300 is absurd'):
        parse_payload(PayloadValues(1e300, [0.0, 0.0, 0.0], {}))
    with pytest.raises(DescriptionError, match=r'payload.com\[2\]: 1e\+200 is absurd'):
        parse_payload(PayloadValues(1.0, [0.0, 0.0, 1e200], {}))


def test_values_at_the_limits_give_pinocchios_outputs_for_a_joint_state_at_its_limits() -> None:
    """
    Values at the limits give finite outputs, Pinocchio's, for a JointState at its limits.

    The limits are chosen so that nothing a description and a JointState within their limits
    give overflows: the worst corner of both, through the core, held to Pinocchio relative to
    each output's size (an overflow turned into zeros or a clamp fails, not only a NaN).
    """
    data = _angular()
    for joint in data['joints']:
        joint['origin'] = {'xyz': [1e4, 1e4, 1e4], 'rpy': [1e4, 1e4, 1e4]}
        joint['link'].update(
            mass=1e6, com=[1e4, 1e4, 1e4], inertia={'ixx': 1e9, 'iyy': 1e9, 'izz': 1e9}
        )
    data['gravity'] = [1e3, 1e3, 1e3]
    data['payload'] = {'mass': 1e6, 'com': [1e4, 1e4, 1e4],
                       'inertia': {'ixx': 1e9, 'iyy': 1e9, 'izz': 1e9}}
    robot = robot_from_dict(data)
    q, qd, qdd = np.full(3, 1e4), np.full(3, 1e4), np.full(3, 1e8)
    outputs = compute_outputs(robot, q, qd, qdd)
    ref = reference(build(robot), q, qd, qdd)
    pairs = {
        'velocity': (outputs.gripper.velocity[0], ref.velocity),
        'acceleration': (outputs.gripper.acceleration[0], ref.acceleration),
        'force': (outputs.reactions.force[0], ref.force),
        'moment': (outputs.reactions.moment[0], ref.moment),
        'effort': (outputs.reactions.effort[0], ref.effort),
    }
    for name, (ours, theirs) in pairs.items():
        assert np.isfinite(ours).all(), name
        scale = float(np.max(np.abs(theirs)))
        assert scale > 0.0, name
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=LIMITS_RELATIVE_TOLERANCE * scale,
                                   err_msg=name)


def test_an_axis_of_huge_components_is_normalised_without_overflow() -> None:
    data = _angular()
    data['joints'][0]['axis'] = [1e300, 1e300, 0.0]
    robot = robot_from_dict(data)
    np.testing.assert_allclose(
        robot.joints[0].axis, [math.sqrt(0.5), math.sqrt(0.5), 0.0], rtol=0, atol=ROUNDING
    )


@pytest.mark.parametrize('name', ['a\x00b', 'tab\there', 'new\nline'])
def test_control_characters_in_names_are_refused(name: str) -> None:
    data = _angular()
    data['joints'][1]['name'] = name
    with pytest.raises(
        DescriptionError, match=r'joints\[1\]\.name: .*contains a control character'
    ):
        robot_from_dict(data)


def test_overlong_names_are_refused() -> None:
    data = _angular()
    data['joints'][0]['link']['name'] = 'l' * 10_000
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data)
    assert info.value.problems == ['joints[0].link.name: a name of 10000 characters; at most 256']


def test_a_utf16_description_with_a_byte_order_mark_loads_like_utf8(tmp_path: Path) -> None:
    text = ANGULAR_YAML.read_text(encoding='utf-8').replace(
        'name: angular_3dof', 'name: épaule_3dof'
    )
    path = tmp_path / 'utf16.yaml'
    path.write_bytes(text.encode('utf-16'))  # with BOM
    robot = load_description(str(path))
    assert robot.name == 'épaule_3dof'
    assert robot.joint_names == load_description('angular_3dof').joint_names


def test_the_message_of_a_capped_list_shows_the_real_count_of_the_rest() -> None:
    data = _angular()
    data.update({f'extra_{k}': k for k in range(5000)})
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data)
    lines = str(info.value).splitlines()
    assert (
        lines[0].endswith('5000 problem(s)')
        and lines[-1] == '  - ... and 4980 more'
        and len(lines) == 22
    )
