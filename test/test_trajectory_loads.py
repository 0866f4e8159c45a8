"""trajectory_loads: quintic Hermite interpolation exact on quintics, closed-form peaks of known
planned motions, validation messages, and the example trajectory end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from manip_kinematics.description import load_description, load_description_text
from manip_kinematics.tools import EXIT_BAD_INPUT
from manip_kinematics.tools.trajectory_loads import (
    POINTS_CSV, Trajectory, TrajectoryError, dense_times, interpolate, main, parse_trajectory, trajectory_loads,
)
from small_arms import GRAVITY, PENDULUM, TURNTABLE, TURNTABLE_RADIUS

ROOT = Path(__file__).resolve().parent
EXAMPLE = ROOT / "data" / "trajectories" / "angular_3dof_pick.yaml"
NS = 1_000_000_000
#: Interpolation of a quintic by quintic Hermite segments: exact up to float rounding.
POLYNOMIAL_TOLERANCE = 1e-11


def point(positions, velocities, accelerations, sec, nanosec=0):
    return {"positions": list(positions), "velocities": list(velocities), "accelerations": list(accelerations),
            "time_from_start": {"sec": sec, "nanosec": nanosec}}


def write_yaml(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def test_quintic_trajectory_is_interpolated_exactly():
    # every joint a quintic polynomial of t; waypoints at uneven times carry its exact q, qd, qdd
    rng = np.random.default_rng(7)
    polys = [np.polynomial.Polynomial(rng.normal(size=6)) for _ in range(3)]
    times = np.array([0.0, 0.35, 0.9, 1.0, 2.2])
    trajectory = Trajectory(times, (times * NS).astype(np.int64),
                            np.column_stack([p(times) for p in polys]),
                            np.column_stack([p.deriv()(times) for p in polys]),
                            np.column_stack([p.deriv(2)(times) for p in polys]))
    t = np.linspace(0.0, 2.2, 977)
    q, qd, qdd = interpolate(trajectory, t)
    for j, p in enumerate(polys):
        np.testing.assert_allclose(q[:, j], p(t), rtol=0, atol=POLYNOMIAL_TOLERANCE)
        np.testing.assert_allclose(qd[:, j], p.deriv()(t), rtol=0, atol=POLYNOMIAL_TOLERANCE)
        np.testing.assert_allclose(qdd[:, j], p.deriv(2)(t), rtol=0, atol=1e-10)


def test_segments_meet_position_velocity_and_acceleration_at_the_points():
    robot = load_description("angular_3dof")
    trajectory = parse_trajectory(yaml.safe_load(EXAMPLE.read_text()), robot, str(EXAMPLE))
    left = trajectory.time[1:-1] - 1e-12
    right = trajectory.time[1:-1] + 1e-12
    at = interpolate(trajectory, trajectory.time)
    before, after = interpolate(trajectory, left), interpolate(trajectory, right)
    for k, (value, b, a) in enumerate(zip(at, before, after)):
        waypoint = (trajectory.q, trajectory.qd, trajectory.qdd)[k]
        np.testing.assert_allclose(value, waypoint, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


def test_rest_to_rest_peak_speed_is_the_minimum_jerk_closed_form(tmp_path):
    # two points at rest: q = D (10 s^3 - 15 s^4 + 6 s^5), peak qd = 15 D / (8 T) at T / 2;
    # |v_M| = R |qd| on the turntable
    description = tmp_path / "turntable.yaml"
    description.write_text(TURNTABLE)
    distance, duration = 1.2, 2.0
    data = {"joint_names": ["turn"], "points": [point([0.0], [0.0], [0.0], 0), point([distance], [0.0], [0.0], 2)]}
    summary = trajectory_loads(write_yaml(tmp_path / "t.yaml", data), tmp_path / "out", description=str(description),
                               plots=False)
    assert summary.peak_speed.value == pytest.approx(TURNTABLE_RADIUS * 15 * distance / (8 * duration), rel=1e-12)
    assert summary.peak_speed.time_s == pytest.approx(duration / 2, abs=1e-12)
    assert summary.samples == 2001


def test_held_pendulum_effort_is_the_weight_moment(tmp_path):
    description = tmp_path / "pendulum.yaml"
    description.write_text(PENDULUM)
    q0 = -0.4
    data = {"joint_names": ["swing"], "points": [point([q0], [0.0], [0.0], 0), point([q0], [0.0], [0.0], 1)]}
    summary = trajectory_loads(write_yaml(tmp_path / "t.yaml", data), tmp_path / "out", description=str(description),
                               plots=False, dense_rate=50.0)
    (joint,) = summary.joints
    assert joint.peak_effort.value == pytest.approx(-2.0 * GRAVITY * 0.25 * math.sin(q0), rel=1e-12)
    assert joint.peak_force.value == pytest.approx(2.0 * GRAVITY, rel=1e-12)


def test_example_trajectory_writes_report_csv_and_plots(tmp_path):
    out = tmp_path / "out"
    summary = trajectory_loads(EXAMPLE, out)
    assert {p.name for p in out.iterdir()} == {
        "loads.csv", POINTS_CSV, "summary.md", "summary.json", "gripper.png",
        "joint_phi.png", "joint_theta1.png", "joint_theta2.png",
    }
    points = np.genfromtxt(out / POINTS_CSV, delimiter=",", skip_header=1)
    header = (out / POINTS_CSV).read_text().splitlines()[0].split(",")
    source = yaml.safe_load(EXAMPLE.read_text())
    np.testing.assert_allclose(points[:, header.index("theta2.q [rad]")], [p["positions"][2] for p in source["points"]])
    dense = np.genfromtxt(out / "loads.csv", delimiter=",", skip_header=1)
    assert len(dense) == summary.samples == 2301  # 2.3 s at 1 kHz, both ends
    assert np.all(np.diff(dense[:, 0]) > 0)
    # the dense peak is at least the peak at the points (the points are in the dense series)
    at_points = json.loads((out / "summary.json").read_text())["notes"]["peaks at the points only"]
    assert summary.peak_speed.value >= at_points["speed [m/s]"]
    assert (out / "gripper.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dense_grid_includes_off_grid_points():
    robot = load_description_text(TURNTABLE)
    data = {"joint_names": ["turn"], "points": [point([0.0], [0.0], [0.0], 0), point([1.0], [0.0], [0.0], 0, 123_456_789)]}
    trajectory = parse_trajectory(data, robot)
    stamps = dense_times(trajectory, 100.0)
    assert stamps[0] == 0 and stamps[-1] == 123_456_789
    assert list(stamps[:-1]) == [k * 10_000_000 for k in range(13)]


# --- validation ----------------------------------------------------------------------------


def good() -> dict:
    return {"joint_names": ["phi", "theta1", "theta2"], "points": [
        point([0, 0, 0], [0, 0, 0], [0, 0, 0], 0), point([1, 1, 1], [0, 0, 0], [0, 0, 0], 1)]}


def broken(change) -> dict:
    data = good()
    change(data)
    return data


INVALID = {
    "missing joint_names": (lambda d: d.pop("joint_names"), ["joint_names: missing"]),
    "unknown joint": (lambda d: d.__setitem__("joint_names", ["phi", "theta1", "wrist"]),
                      ["joint_names: unknown joints ['wrist']", "missing joints ['theta2']"]),
    "length mismatch": (lambda d: d["points"][1].__setitem__("velocities", [0, 0]),
                        ["points[1].velocities: 2 values for 3 joint_names"]),
    "missing accelerations": (lambda d: d["points"][0].pop("accelerations"),
                              ["points[0].accelerations: missing"]),
    "times not increasing": (lambda d: d["points"][1].__setitem__("time_from_start", {"sec": 0, "nanosec": 0}),
                             ["points[1].time_from_start: 0.000000000 s is not after points[0]"]),
    "bad nanosec": (lambda d: d["points"][1]["time_from_start"].__setitem__("nanosec", 2_000_000_000),
                    ["points[1].time_from_start.nanosec: expected an integer in [0, 1e9)"]),
    "one point": (lambda d: d["points"].pop(), ["points: expected a list of at least 2 points"]),
    "two problems at once": (lambda d: (d["points"][0].pop("positions"), d["points"][1]["accelerations"].append(0)),
                             ["points[0].positions: missing", "points[1].accelerations: 4 values for 3 joint_names"]),
}


@pytest.mark.parametrize("case", sorted(INVALID))
def test_invalid_trajectory_names_every_problem(case):
    change, expected = INVALID[case]
    with pytest.raises(TrajectoryError) as caught:
        parse_trajectory(broken(change), load_description("angular_3dof"), "plan.yaml")
    text = str(caught.value)
    assert text.startswith("invalid trajectory plan.yaml")
    for fragment in expected:
        assert fragment in text
    assert len(caught.value.problems) == len(expected)


def test_command_line_reports_an_invalid_file_once_with_exit_code_2(tmp_path, capsys):
    path = write_yaml(tmp_path / "t.yaml", broken(lambda d: d["points"][1].__setitem__("positions", [1, 1])))
    code = main([str(path), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert err.startswith("trajectory_loads: error: invalid trajectory")
    assert "points[1].positions: 2 values for 3 joint_names" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_unreadable_yaml_is_reported(tmp_path, capsys):
    path = tmp_path / "t.yaml"
    path.write_text("points: [1, 2\n")
    assert main([str(path), "-o", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    assert "could not load YAML" in capsys.readouterr().err
