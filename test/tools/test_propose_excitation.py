"""
``propose_excitation``: the limits kept between the points, and what the trajectory is good for.

The limits kept on a dense resampling of what it writes, the trajectory readable by
``trajectory_loads``, a simulated recording of it identifying every parameter.

The checks interpolate the written points as ``trajectory_loads`` (and a controller) do, at
2 kHz, and compare with the limits given: the optimiser's own grid is never used.
"""

from __future__ import annotations

from pathlib import Path

from conftest import help_text
from manip_kinematics.model.description import load_description
from manip_kinematics.tools.identify_dynamics import identify_dynamics
from manip_kinematics.tools.propose_excitation import main
from manip_kinematics.tools.trajectory_loads import interpolate, load_trajectory
from manip_kinematics.tools.trajectory_loads import main as trajectory_loads_main
import numpy as np
import pytest
from support.drive_sim import Drives, simulate
from support.payload_recordings import write_effort_bag
import yaml

CHECK_RATE = 2000.0
"""Samples per second of the independent check of the limits."""
LIMIT_SLACK = 1e-9
"""What a dense sample may pass a limit by (rounding)."""
REST = 1e-12
"""Velocity and acceleration at the first and last point (rad/s, rad/s^2)."""
CONDITION_AGREEMENT = 0.02
"""Relative agreement of the reported condition number with one computed here from the points."""
URDF = Path('test/data/vendor/ur10e.urdf')
LIMITS = {'shoulder_lift_joint': {'lower': -2.8, 'upper': -0.4, 'acceleration': 2.0},
          'elbow_joint': {'lower': -2.5, 'upper': 2.5}}
MAX_ACCELERATION = 3.0
VELOCITY_SCALE = 0.5
MARGIN = 0.1
DRIVES = Drives(coulomb=2.0, viscous=1.0, armature=0.05, offset=0.2)


def _expected_limits(robot):  # type: ignore[no-untyped-def]
    """Return the limits as the URDF, LIMITS and the options give them, read here on their own."""
    text = URDF.read_text()
    lower, upper, velocity, acceleration = [], [], [], []
    for name in robot.joint_names:
        element = text[text.index(f'<joint name="{name}"'):]
        element = element[element.index('<limit'):]
        limit = element[:element.index('/>')]
        values = dict(part.split('=') for part in limit.split()[1:])
        given = LIMITS.get(name, {})
        lower.append(given.get('lower', float(values['lower'].strip('"'))) + MARGIN)
        upper.append(given.get('upper', float(values['upper'].strip('"'))) - MARGIN)
        velocity.append(VELOCITY_SCALE * float(values['velocity'].strip('"')))
        acceleration.append(min(given.get('acceleration', MAX_ACCELERATION), MAX_ACCELERATION))
    return (np.array(lower), np.array(upper), np.array(velocity), np.array(acceleration))


def _dense(path: Path, robot):  # type: ignore[no-untyped-def]
    trajectory = load_trajectory(path, robot)
    t = np.arange(trajectory.time[0], trajectory.time[-1], 1.0 / CHECK_RATE)
    t = np.union1d(t, trajectory.time)
    return trajectory, t, interpolate(trajectory, t)


@pytest.fixture(scope='module')
def proposed(tmp_path_factory):  # type: ignore[no-untyped-def]
    tmp_path = tmp_path_factory.mktemp('excitation')
    limits = tmp_path / 'limits.yaml'
    limits.write_text(yaml.safe_dump(LIMITS))
    out = tmp_path / 'excitation.yaml'
    assert main(['--description', 'ur5e', '-o', str(out), '--urdf', str(URDF), '--limits',
                 str(limits), '--max-acceleration', str(MAX_ACCELERATION), '--velocity-scale',
                 str(VELOCITY_SCALE), '--position-margin', str(MARGIN), '--period', '8',
                 '--periods', '2', '--evaluations', '60', '--quiet']) == 0
    return load_description('ur5e'), out, tmp_path


def test_the_trajectory_keeps_every_limit_between_its_points(proposed) -> None:
    robot, out, _ = proposed
    _, _, (q, qd, qdd) = _dense(out, robot)
    lower, upper, velocity, acceleration = _expected_limits(robot)
    assert (q >= lower - LIMIT_SLACK).all() and (q <= upper + LIMIT_SLACK).all()
    assert (np.abs(qd) <= velocity + LIMIT_SLACK).all()
    assert (np.abs(qdd) <= acceleration + LIMIT_SLACK).all()
    # and it uses them: every joint comes within 10 % of one of its limits
    usage = np.maximum(np.abs(qd).max(0) / velocity, np.abs(qdd).max(0) / acceleration)
    assert (usage > 0.9).all()


def test_the_trajectory_starts_and_ends_at_rest(proposed) -> None:
    robot, out, _ = proposed
    trajectory = load_trajectory(out, robot)
    for k in (0, -1):
        assert np.abs(trajectory.qd[k]).max() < REST and np.abs(trajectory.qdd[k]).max() < REST
    assert np.allclose(trajectory.q[0], trajectory.q[-1], atol=1e-9)
    assert trajectory.time[-1] == pytest.approx(16.0)


def test_the_reported_condition_number_is_that_of_the_identification_columns(proposed) -> None:
    robot, out, _ = proposed
    _, _, (q, qd, qdd) = _dense(out, robot)
    eps = robot.joints[0].drive.coulomb_smoothing
    blocks = []
    for j in range(robot.dof):  # Fc tanh(qd/eps) + Fv qd + tau_0 + I_a qdd, joint by joint
        block = np.zeros((q.shape[0], 4 * robot.dof))
        block[:, 4 * j:4 * j + 4] = np.column_stack(
            [np.tanh(qd[:, j] / eps), qd[:, j], np.ones(q.shape[0]), qdd[:, j]])
        blocks.append(block)
    stacked = np.concatenate(blocks)
    expected = np.linalg.cond(stacked / np.linalg.norm(stacked, axis=0))
    reported = float(out.read_text().split('condition number ')[1].split()[0])
    assert reported == pytest.approx(expected, rel=CONDITION_AGREEMENT)


def test_trajectory_loads_reads_the_trajectory(proposed) -> None:
    _, out, tmp_path = proposed
    assert trajectory_loads_main([str(out), '-o', str(tmp_path / 'loads'), '--description',
                                  'ur5e', '--no-plots', '--quiet']) == 0
    assert (tmp_path / 'loads' / 'summary.json').is_file()


def test_a_recording_of_it_identifies_every_drive_parameter(proposed) -> None:
    robot, out, tmp_path = proposed
    trajectory = load_trajectory(out, robot)

    def reference(t):  # type: ignore[no-untyped-def]
        return interpolate(trajectory, np.clip(t, trajectory.time[0], trajectory.time[-1]))

    run = simulate(robot, reference, float(trajectory.time[-1]), DRIVES, position_noise=2e-6,
                   effort_noise=0.05, seed=2)
    bag = write_effort_bag(tmp_path / 'bag', robot, run.stamps_ns, run.q, run.effort,
                           velocity=run.qd)
    result = identify_dynamics(bag, description='ur5e', progress=False)
    for fit in result.joints:
        assert not fit.undetermined
        assert fit.values['coulomb'] == pytest.approx(2.0, abs=0.05)
        assert fit.values['armature'] == pytest.approx(0.05, abs=0.01)


def test_links_excitation_identifies_every_base_parameter_the_description_allows(
        tmp_path) -> None:
    robot = load_description('ur5e')
    out = tmp_path / 'links.yaml'
    assert main(['--description', 'ur5e', '-o', str(out), '--max-velocity', '1.5',
                 '--max-acceleration', '3', '--parameters', 'links', '--period', '10',
                 '--periods', '2', '--evaluations', '40', '--quiet']) == 0
    trajectory = load_trajectory(out, robot)

    def reference(t):  # type: ignore[no-untyped-def]
        return interpolate(trajectory, np.clip(t, trajectory.time[0], trajectory.time[-1]))

    run = simulate(robot, reference, float(trajectory.time[-1]), DRIVES, position_noise=2e-6,
                   effort_noise=0.05, seed=3)
    bag = write_effort_bag(tmp_path / 'bag', robot, run.stamps_ns, run.q, run.effort,
                           velocity=run.qd)
    result = identify_dynamics(bag, description='ur5e', progress=False, links=True)
    assert result.links is not None and not result.links.undetermined
    for fit in result.joints:
        assert set(fit.undetermined) <= {'armature'}
    # the armature of the wrist and elbow joints too; those of the shoulder joints are (nearly,
    # the first one exactly) the links' inertia about their axes
    assert all(not fit.undetermined for fit in result.joints[2:])


@pytest.mark.parametrize(('arguments', 'message'), [
    ([], 'joint shoulder_pan_joint: no velocity limit: give --max-velocity'),
    (['--max-velocity', '1'], 'no acceleration limit: give --max-acceleration'),
    (['--max-velocity', '1', '--max-acceleration', '2', '--urdf', str(URDF),
      '--position-margin', '4'], 'leave no range with --position-margin 4'),
    (['--max-velocity', '-1', '--max-acceleration', '2'], '--max-velocity must be > 0'),
    (['--max-velocity', '1', '--max-acceleration', '2', '--velocity-scale', '1.5'],
     '--velocity-scale must be in (0, 1]'),
    (['--max-velocity', '1', '--max-acceleration', '2', '--harmonics', '1'],
     '--harmonics must be >= 2'),
])
def test_missing_or_impossible_limits_are_refused_with_the_option(
        tmp_path, capsys, arguments, message) -> None:
    out = tmp_path / 'x.yaml'
    assert main(['--description', 'ur5e', '-o', str(out), '--quiet', *arguments]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_limits_file_with_a_bad_key_is_refused_with_its_key(tmp_path, capsys) -> None:
    limits = tmp_path / 'limits.yaml'
    limits.write_text(yaml.safe_dump({'elbow': {'velocity': 1.0},
                                      'wrist_1_joint': {'speed': 1.0, 'lower': 'low'}}))
    assert main(['--description', 'ur5e', '-o', str(tmp_path / 'x.yaml'), '--limits',
                 str(limits), '--max-velocity', '1', '--max-acceleration', '2']) == 2
    err = capsys.readouterr().err
    assert 'elbow: no such joint in the description' in err
    assert 'wrist_1_joint.speed: unknown key' in err
    assert "wrist_1_joint.lower: expected a finite number, got 'low'" in err


def test_help_names_the_options(capsys) -> None:
    text = help_text(main, capsys)
    for option in ('--urdf', '--limits', '--max-velocity', '--max-acceleration',
                   '--position-margin', '--parameters', '--period', '--force'):
        assert option in text
