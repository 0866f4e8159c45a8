"""
trajectory_loads: interpolation, peaks, validation, and the example trajectory end to end.

Quintic Hermite interpolation exact on quintics, closed-form peaks of known planned motions,
validation messages, and the example trajectory end to end.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from conftest import help_text
from manip_kinematics.compiled.kernel import kernel_available
from manip_kinematics.model.description import load_description, load_description_text
from manip_kinematics.tools.common import EXIT_BAD_INPUT, MANIFEST, ToolError
from manip_kinematics.tools.trajectory_loads import (
    dense_times,
    interpolate,
    main,
    parse_trajectory,
    POINTS_CSV,
    Trajectory,
    trajectory_loads,
    TrajectoryError,
)
import numpy as np
import pytest
from support.small_arms import GRAVITY, PENDULUM, TURNTABLE, TURNTABLE_RADIUS
import yaml

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / 'data' / 'trajectories' / 'angular_3dof_pick.yaml'
NS = 1_000_000_000
#: Interpolation of a quintic by quintic Hermite segments: exact up to float rounding.
POLYNOMIAL_TOLERANCE = 1e-11
#: The compiled kernel against the numpy core, relative to the value's scale (the two sum the
#: reactions differently: test/compiled/test_kernel.py's CORE_TOLERANCE).
KERNEL_AGREEMENT = 1e-12
#: loads.csv carries 10 significant digits (load_report.CSV_DIGITS).
CSV_RELATIVE = 1e-9


def point(positions, velocities, accelerations, sec, nanosec=0):
    return {
        'positions': list(positions),
        'velocities': list(velocities),
        'accelerations': list(accelerations),
        'time_from_start': {'sec': sec, 'nanosec': nanosec},
    }


def write_yaml(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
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
    robot = load_description('angular_3dof')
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
    description = tmp_path / 'turntable.yaml'
    description.write_text(TURNTABLE)
    distance, duration = 1.2, 2.0
    data = {
        'joint_names': ['turn'],
        'points': [point([0.0], [0.0], [0.0], 0), point([distance], [0.0], [0.0], 2)],
    }
    summary = trajectory_loads(
        write_yaml(tmp_path / 't.yaml', data),
        tmp_path / 'out',
        description=str(description),
        plots=False,
    )
    assert summary.peak_speed.value == pytest.approx(
        TURNTABLE_RADIUS * 15 * distance / (8 * duration), rel=1e-12
    )
    assert summary.peak_speed.time_s == pytest.approx(duration / 2, abs=1e-12)
    assert summary.samples == 2001


def test_held_pendulum_effort_is_the_weight_moment(tmp_path):
    description = tmp_path / 'pendulum.yaml'
    description.write_text(PENDULUM)
    q0 = -0.4
    data = {
        'joint_names': ['swing'],
        'points': [point([q0], [0.0], [0.0], 0), point([q0], [0.0], [0.0], 1)],
    }
    summary = trajectory_loads(
        write_yaml(tmp_path / 't.yaml', data),
        tmp_path / 'out',
        description=str(description),
        plots=False,
        dense_rate=50.0,
    )
    (joint,) = summary.joints
    assert joint.peak_effort.value == pytest.approx(
        -2.0 * GRAVITY * 0.25 * math.sin(q0), rel=1e-12
    )
    assert joint.peak_force.value == pytest.approx(2.0 * GRAVITY, rel=1e-12)


def test_example_trajectory_writes_report_csv_and_plots(tmp_path):
    out = tmp_path / 'out'
    summary = trajectory_loads(EXAMPLE, out)
    assert {p.name for p in out.iterdir()} == {
        'loads.csv', POINTS_CSV, 'summary.md', 'summary.json', 'gripper.png',
        'joint_phi.png', 'joint_theta1.png', 'joint_theta2.png', MANIFEST,
    }
    assert (out / MANIFEST).read_text().splitlines()[1:] == sorted(
        p.name for p in out.iterdir() if p.name != MANIFEST)
    points = np.genfromtxt(out / POINTS_CSV, delimiter=',', skip_header=1)
    header = (out / POINTS_CSV).read_text().splitlines()[0].split(',')
    source = yaml.safe_load(EXAMPLE.read_text())
    np.testing.assert_allclose(
        points[:, header.index('theta2.q [rad]')], [p['positions'][2] for p in source['points']]
    )
    dense = np.genfromtxt(out / 'loads.csv', delimiter=',', skip_header=1)
    assert len(dense) == summary.samples == 2301  # 2.3 s at 1 kHz, both ends
    assert np.all(np.diff(dense[:, 0]) > 0)
    # the dense peak is at least the peak at the points (the points are in the dense series)
    at_points = json.loads((out / 'summary.json').read_text())['notes']['peaks at the points only']
    assert summary.peak_speed.value >= at_points['speed [m/s]']
    assert (out / 'gripper.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_dense_grid_includes_off_grid_points():
    robot = load_description_text(TURNTABLE)
    data = {
        'joint_names': ['turn'],
        'points': [point([0.0], [0.0], [0.0], 0), point([1.0], [0.0], [0.0], 0, 123_456_789)],
    }
    trajectory = parse_trajectory(data, robot)
    stamps = dense_times(trajectory, 100.0)
    assert stamps[0] == 0 and stamps[-1] == 123_456_789
    assert list(stamps[:-1]) == [k * 10_000_000 for k in range(13)]


# --- validation ----------------------------------------------------------------------------


def good() -> dict:
    return {'joint_names': ['phi', 'theta1', 'theta2'], 'points': [
        point([0, 0, 0], [0, 0, 0], [0, 0, 0], 0), point([1, 1, 1], [0, 0, 0], [0, 0, 0], 1)]}


def broken(change) -> dict:
    data = good()
    change(data)
    return data


INVALID = {
    'missing joint_names': (lambda d: d.pop('joint_names'), ['joint_names: missing']),
    'unknown joint': (
        lambda d: d.__setitem__('joint_names', ['phi', 'theta1', 'wrist']),
        ["joint_names: unknown joints ['wrist']", "missing joints ['theta2']"],
    ),
    'length mismatch': (
        lambda d: d['points'][1].__setitem__('velocities', [0, 0]),
        ['points[1].velocities: 2 values for 3 joint_names'],
    ),
    'missing accelerations': (
        lambda d: d['points'][0].pop('accelerations'),
        ['points[0].accelerations: missing'],
    ),
    'times not increasing': (
        lambda d: d['points'][1].__setitem__('time_from_start', {'sec': 0, 'nanosec': 0}),
        ['points[1].time_from_start: 0.000000000 s is not after points[0]'],
    ),
    'bad nanosec': (
        lambda d: d['points'][1]['time_from_start'].__setitem__('nanosec', 2_000_000_000),
        ['points[1].time_from_start.nanosec: expected an integer in [0, 1e9)'],
    ),
    'one point': (lambda d: d['points'].pop(), ['points: expected a list of at least 2 points']),
    'two problems at once': (
        lambda d: (d['points'][0].pop('positions'), d['points'][1]['accelerations'].append(0)),
        ['points[0].positions: missing', 'points[1].accelerations: 4 values for 3 joint_names'],
    ),
}


@pytest.mark.parametrize('case', sorted(INVALID))
def test_invalid_trajectory_names_every_problem(case):
    change, expected = INVALID[case]
    with pytest.raises(TrajectoryError) as caught:
        parse_trajectory(broken(change), load_description('angular_3dof'), 'plan.yaml')
    text = str(caught.value)
    assert text.startswith('invalid trajectory plan.yaml')
    for fragment in expected:
        assert fragment in text
    assert len(caught.value.problems) == len(expected)


def test_trajectory_problems_carry_their_key_path():
    from manip_kinematics.errors import ProblemsError

    change, _ = INVALID['two problems at once']
    with pytest.raises(TrajectoryError) as caught:
        parse_trajectory(broken(change), load_description('angular_3dof'), 'plan.yaml')
    assert isinstance(caught.value, ProblemsError)
    assert [(p.path, p.message) for p in caught.value.items] == [
        ('points[0].positions',
         'missing (quintic interpolation needs positions, velocities and accelerations)'),
        ('points[1].accelerations', '4 values for 3 joint_names'),
    ]
    assert caught.value.problems[1] == 'points[1].accelerations: 4 values for 3 joint_names'


def test_command_line_reports_an_invalid_file_once_with_exit_code_2(tmp_path, capsys):
    path = write_yaml(
        tmp_path / 't.yaml', broken(lambda d: d['points'][1].__setitem__('positions', [1, 1]))
    )
    code = main([str(path), '-o', str(tmp_path / 'out')])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert err.startswith('trajectory_loads: error: invalid trajectory')
    assert 'points[1].positions: 2 values for 3 joint_names' in err and 'Traceback' not in err
    assert not (tmp_path / 'out').exists()


def test_unreadable_yaml_is_reported(tmp_path, capsys):
    path = tmp_path / 't.yaml'
    path.write_text('points: [1, 2\n')
    assert main([str(path), '-o', str(tmp_path / 'out')]) == EXIT_BAD_INPUT
    assert 'could not load YAML' in capsys.readouterr().err


# --- hardening: --force, long trajectories, hostile YAML, absurd values ----------------------


def test_force_never_removes_the_trajectory_and_the_notes_beside_it(tmp_path, monkeypatch, capsys):
    work = tmp_path / 'plans'
    work.mkdir()
    trajectory = work / 'pick.yaml'
    trajectory.write_bytes(EXAMPLE.read_bytes())
    (work / 'notes.txt').write_text('why this path')
    monkeypatch.chdir(work)
    for out in ('.', str(work), str(trajectory)):
        assert main(['pick.yaml', '-o', out, '--force', '--no-plots', '--quiet']) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert 'current directory' in err or 'is the input' in err, err
    assert sorted(p.name for p in work.iterdir()) == ['notes.txt', 'pick.yaml']
    assert trajectory.read_bytes() == EXAMPLE.read_bytes()


def test_help_says_what_it_may_overwrite(capsys):
    text = help_text(main, capsys)
    assert (
        'only one these tools wrote' in text
        and 'never an input' in text
        and '--max-samples' in text
    )


def test_a_typo_of_20000_s_is_refused_naming_the_limit_and_how_to_raise_it(tmp_path, capsys):
    data = good()
    data['points'][1]['time_from_start'] = {'sec': 20_000, 'nanosec': 0}
    path = write_yaml(tmp_path / 'typo.yaml', data)
    assert main([str(path), '-o', str(tmp_path / 'out'), '--quiet']) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert (
        '--dense-rate 1000 Hz over 20000 s gives 20000001 samples, more than the limit of 1000000 '
        '(--max-samples)'
    ) in err and 'raise --max-samples' in err
    assert not (tmp_path / 'out').exists()
    assert (
        main(
            [str(path), '-o', str(tmp_path / 'out'), '--dense-rate', '1', '--no-plots', '--quiet']
        )
        == 0
    )


def test_the_dense_series_made_in_chunks_is_the_whole_grid_and_every_point(monkeypatch):
    from manip_kinematics.tools import trajectory_loads as module

    robot = load_description('angular_3dof')
    times = [0, 7_000_000, 7_500_001, 20_000_000, 33_333_333, 40_000_000]
    data = {'joint_names': ['phi', 'theta1', 'theta2'],
            'points': [point([0, 0, 0], [0, 0, 0], [0, 0, 0], 0, t) for t in times]}
    trajectory = parse_trajectory(data, robot)
    grid = np.round(np.arange(0, 401) * NS / 10_000.0).astype(
        np.int64
    )  # 10 kHz over 40 ms, by hand
    expected = np.union1d(grid, times)
    chunks = list(module.dense_time_chunks(trajectory, 10_000.0, chunk=7))
    assert len(chunks) > 50
    np.testing.assert_array_equal(np.concatenate(chunks), expected)
    assert module.dense_count(trajectory, 10_000.0) == (401, len(expected))


def test_progress_is_shown_on_a_terminal(tmp_path, monkeypatch):
    import io

    class Terminal(io.StringIO):

        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr('sys.stderr', terminal)
    trajectory_loads(EXAMPLE, tmp_path / 'out', plots=False)
    assert 'trajectory_loads [' in terminal.getvalue() and '2301/2301' in terminal.getvalue()


HOSTILE = {
    'duplicate key': (
        'joint_names: [phi, theta1, theta2]\njoint_names: [phi]\npoints: []\n',
        'joint_names: duplicate key (line 2, first given at line 1)',
    ),
    'integer of 5000 digits': (
        'joint_names: [phi, theta1, theta2]\npoints:\n - time_from_start: {sec: '
        + '9' * 5000
        + '}\n',
        'an integer of 5000 characters; at most 100 are read',
    ),
    'deep nesting': ('points: ' + '[' * 500 + ']' * 500 + '\n', 'nested deeper than 64 levels'),
}


@pytest.mark.parametrize('case', sorted(HOSTILE))
def test_hostile_yaml_exits_2_with_a_message(tmp_path, capsys, case):
    text, message = HOSTILE[case]
    path = tmp_path / 't.yaml'
    path.write_text(text, encoding='utf-8')
    assert main([str(path), '-o', str(tmp_path / 'out'), '--quiet']) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


@pytest.mark.parametrize(
    'change, message',
    [
        (
            lambda d: d['points'][1]['time_from_start'].__setitem__('sec', 10**400),
            'points[1].time_from_start.sec: must be in [0, 2147483647]',
        ),
        (
            lambda d: d['points'][1].__setitem__('positions', [10**400, 0, 0]),
            'points[1].positions: values must be finite',
        ),
        (
            lambda d: d['points'][1].__setitem__('velocities', [0, 1e200, 0]),
            'points[1].velocities: [0, 1e+200, 0] is absurd',
        ),
    ],
)
def test_huge_and_absurd_values_are_problems_not_tracebacks(change, message):
    with pytest.raises(TrajectoryError) as caught:
        parse_trajectory(broken(change), load_description('angular_3dof'), 'plan.yaml')
    assert any(p.startswith(message) for p in caught.value.problems), caught.value.problems


def test_a_trajectory_file_over_the_size_limit_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv('MANIP_KINEMATICS_MAX_TRAJECTORY_BYTES', '100')
    assert main([str(EXAMPLE), '-o', str(tmp_path / 'out'), '--quiet']) == EXIT_BAD_INPUT
    assert 'over the limit of 100 bytes' in capsys.readouterr().err


def _peaks(summary_json: Path) -> dict[str, tuple[float, int]]:
    data = json.loads(summary_json.read_text())
    peaks = {name: (data[name]['value'], data[name]['sample'])
             for name in ('peak_speed', 'peak_acceleration')}
    for joint in data['joints']:
        for name in ('peak_force', 'peak_moment', 'peak_effort'):
            peaks[f"{joint['name']}.{name}"] = (joint[name]['value'], joint[name]['sample'])
    return peaks


def test_the_compiled_batch_path_gives_the_loads_of_the_numpy_path(tmp_path):
    assert kernel_available(), 'CI builds the kernel (test/compiled/test_kernel.py)'
    runs = {}
    for path in ('numpy', 'compiled'):
        summary = trajectory_loads(EXAMPLE, tmp_path / path, plots=False, progress=False,
                                   kernel=path)
        assert summary.settings['batch path'] == path
        runs[path] = tmp_path / path
    want, got = (_peaks(runs[p] / 'summary.json') for p in ('numpy', 'compiled'))
    assert want.keys() == got.keys()
    for name, (value, sample) in want.items():
        assert got[name][1] == sample, name
        assert abs(got[name][0] - value) <= KERNEL_AGREEMENT * max(1.0, abs(value)), name
    for table in ('loads.csv', POINTS_CSV):
        a, b = (np.genfromtxt(runs[p] / table, delimiter=',', skip_header=1)
                for p in ('numpy', 'compiled'))
        scale = np.maximum(1.0, np.abs(a).max(axis=0))
        assert (np.abs(b - a) <= CSV_RELATIVE * scale).all(), table


def test_an_unknown_kernel_choice_is_refused_naming_the_option(tmp_path):
    with pytest.raises(ToolError, match='--kernel must be one of auto, numpy, compiled'):
        trajectory_loads(EXAMPLE, tmp_path / 'out', kernel='fortran')
