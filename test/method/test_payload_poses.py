"""
Static poses for payload identification.

The proposal beats random poses, stays within the limits, and names what no static pose of an arm
can determine.
"""

from __future__ import annotations

import math

from manip_kinematics.method.payload_poses import (
    LENGTH_SCALE,
    propose_static_poses,
    static_regressor,
)
from manip_kinematics.model.description import load_description, Robot
import numpy as np
import pytest


def _smallest_singular_value(robot: Robot, q: np.ndarray, rank: int) -> float:
    rows = static_regressor(robot, q)
    rows[..., 1:4] *= LENGTH_SCALE
    return float(np.linalg.svd(rows.reshape(-1, 4), compute_uv=False)[rank - 1])


def test_proposed_poses_beat_random_poses_and_stay_within_the_limits() -> None:
    robot = load_description('ur5e')
    lower, upper = np.full(6, -2.0), np.full(6, 2.0)
    chosen = propose_static_poses(robot, 8, lower, upper, seed=44, candidates=600)
    assert chosen.rank == 4 and chosen.undetermined == ()
    assert np.all(chosen.poses >= lower) and np.all(chosen.poses <= upper)
    np.testing.assert_allclose(
        chosen.min_singular_value, _smallest_singular_value(robot, chosen.poses, 4)
    )
    rng = np.random.default_rng(45)
    random_sets = [
        _smallest_singular_value(robot, rng.uniform(lower, upper, (8, 6)), 4) for _ in range(50)
    ]
    assert chosen.min_singular_value > max(random_sets)


def test_proposed_poses_for_a_three_joint_arm_report_what_no_pose_determines() -> None:
    robot = load_description('angular_3dof')
    chosen = propose_static_poses(
        robot, 6, np.full(3, -np.pi), np.full(3, np.pi), seed=46, candidates=300
    )
    assert chosen.rank == 3 and chosen.undetermined == ('m*cy',)
    assert chosen.min_singular_value > 0.0 and math.isfinite(chosen.condition)


def test_pose_proposal_refuses_more_poses_than_candidates() -> None:
    robot = load_description('ur5e')
    with pytest.raises(ValueError, match='count'):
        propose_static_poses(robot, 10, np.full(6, -1.0), np.full(6, 1.0), candidates=5)
