"""Drive duty per joint (tools/report/duty.py): hand-computed series, URDF limits, the summary."""

from __future__ import annotations

import json
import math
from pathlib import Path
import xml.etree.ElementTree as ElementTree

from manip_kinematics.errors import DescriptionError
from manip_kinematics.model.description import load_description
from manip_kinematics.tools.parquet_output import PARQUET_NAME
from manip_kinematics.tools.process_bag import process_bag
from manip_kinematics.tools.report.duty import DutyTracker, effort_limits_from_urdf
import numpy as np
import pyarrow.parquet as pq
import pytest
from support.joint_state_bags import cubic_motion, write_joint_state_bag

REPO = Path(__file__).resolve().parents[2]
ROBOT = load_description('angular_3dof')
#: Sums of a handful of products: exact but for the last bit or two.
ROUNDING = 1e-12


def perpendicular(axis: np.ndarray) -> np.ndarray:
    other = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, other)
    return u / np.linalg.norm(u)


def constructed_series():
    """Return samples at 0, 1, 3, 4 s (holds 1, 2, 1 s and none); joint 0 has hand-made ones."""
    t = np.array([0.0, 1.0, 3.0, 4.0])
    effort = np.zeros((4, ROBOT.dof))
    effort[:, 0] = [2.0, -4.0, 1.0, 100.0]
    qd = np.zeros((4, ROBOT.dof))
    qd[:, 0] = [1.0, -0.5, 2.0, 7.0]
    a = ROBOT.joints[0].axis
    u = perpendicular(a)
    force = np.zeros((4, ROBOT.dof, 3))
    moment = np.zeros((4, ROBOT.dof, 3))
    force[:, 0] = [3 * a + 4 * u, -a, 0 * a, 0.5 * u]  # axial 3, radial 4 at t = 0
    moment[:, 0] = [a, 5 * a + 12 * u, -2 * u, 0 * a]  # tilting 12 at t = 1 s
    return t, effort, qd, force, moment


@pytest.mark.parametrize('split', [4, 1, 2, 3])
def test_duty_of_a_constructed_series_equals_the_hand_computed_values(split):
    t, effort, qd, force, moment = constructed_series()
    tracker = DutyTracker(ROBOT, {ROBOT.joint_names[0]: 5.0}, limit_fraction=0.5)
    for part in (slice(0, split), slice(split, 4)):  # streamed in two chunks
        tracker.add(t[part], effort[part], qd[part], force[part], moment[part])
    duty = tracker.result()[0]
    # holds dt = 1, 2, 1 s over T = 4 s; the last sample (100) only counts for the peak
    assert duty.peak_effort == 100.0
    assert duty.rms_effort == pytest.approx(math.sqrt((4 * 1 + 16 * 2 + 1 * 1) / 4), abs=ROUNDING)
    assert duty.cubic_mean_effort == pytest.approx((137 / 4) ** (1 / 3), abs=ROUNDING)
    assert duty.speed_weighted_cubic_mean_effort == pytest.approx(
        ((1 * 8 * 1 + 0.5 * 64 * 2 + 2 * 1 * 1) / (1 * 1 + 0.5 * 2 + 2 * 1)) ** (1 / 3),
        abs=ROUNDING)
    assert duty.mean_abs_speed == pytest.approx((1 * 1 + 0.5 * 2 + 2 * 1) / 4, abs=ROUNDING)
    assert duty.time_above_limit_s == pytest.approx(2.0, abs=ROUNDING)  # only |-4| > 2.5, 2 s
    assert duty.peak_axial_force == pytest.approx(3.0, abs=ROUNDING)
    assert duty.peak_radial_force == pytest.approx(4.0, abs=ROUNDING)
    assert duty.peak_tilting_moment == pytest.approx(12.0, abs=ROUNDING)


def test_a_joint_without_an_effort_limit_has_no_time_above():
    t, effort, qd, force, moment = constructed_series()
    tracker = DutyTracker(ROBOT)
    tracker.add(t, effort, qd, force, moment)
    duty = tracker.result()[0]
    assert math.isnan(duty.effort_limit) and math.isnan(duty.time_above_limit_s)
    assert duty.to_dict()['time_above_limit_s'] is None


def test_effort_limits_are_read_from_the_urdf():
    path = REPO / 'urdf' / 'ur5e.urdf'
    robot = load_description('ur5e')
    expected = {j.get('name'): float(j.find('limit').get('effort'))
                for j in ElementTree.parse(path).getroot().iter('joint')
                if j.find('limit') is not None and j.get('name') in robot.joint_names}
    assert len(expected) == robot.dof
    assert effort_limits_from_urdf(path, robot.joint_names) == expected


def test_a_bad_effort_limit_is_refused_with_the_joint(tmp_path):
    urdf = tmp_path / 'bad.urdf'
    urdf.write_text('<robot name="r"><joint name="phi" type="revolute">'
                    '<limit effort="-3" velocity="1"/></joint></robot>')
    with pytest.raises(DescriptionError, match=r'joint phi\.limit\.effort.*positive'):
        effort_limits_from_urdf(urdf, ['phi'])


def test_the_summary_holds_the_duty_of_the_recorded_series(tmp_path):
    stamps, q, qd, _ = cubic_motion(400)
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', list(ROBOT.joint_names), stamps, q, qd)
    urdf = REPO / 'urdf' / 'angular_3dof.urdf'
    process_bag(bag, tmp_path / 'out', progress=False, plots=False, output_format='parquet',
                effort_limits=urdf, limit_fraction=0.01)
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    table = pq.read_table(tmp_path / 'out' / PARQUET_NAME)
    stamp = table.column('stamp_ns').to_numpy()
    t = (stamp - stamp[0]) / 1e9  # from the first sample: an epoch in float s keeps 0.2 us
    dt = np.diff(t)
    limits = {j.get('name'): float(j.find('limit').get('effort'))
              for j in ElementTree.parse(urdf).getroot().iter('joint')
              if j.find('limit') is not None}
    assert 'angular_3dof.urdf' in summary['duty_limits']
    for duty in summary['duty']:
        e = table.column(f"effort.{duty['joint']}").to_numpy()
        v = table.column(f"qd.{duty['joint']}").to_numpy()
        assert duty['peak_effort'] == np.abs(e).max()
        assert duty['rms_effort'] == pytest.approx(
            np.sqrt(np.sum(e[:-1] ** 2 * dt) / dt.sum()), rel=1e-12)
        assert duty['mean_abs_speed'] == pytest.approx(np.sum(np.abs(v[:-1]) * dt) / dt.sum(),
                                                       rel=1e-12)
        assert duty['effort_limit'] == limits[duty['joint']]
        above = np.abs(e[:-1]) > 0.01 * limits[duty['joint']]
        assert duty['time_above_limit_s'] == pytest.approx(dt[above].sum(), abs=1e-9)
    assert '## Drive duty' in (tmp_path / 'out' / 'summary.md').read_text()
