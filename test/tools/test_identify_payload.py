"""
identify_payload and propose_payload_poses on real rosbag2 files of synthetic recordings.

The files are written by the rosbags Writer (mcap and sqlite3); the recordings carry Pinocchio's
efforts with the payload as a body of its own, plus
Gaussian effort noise, along poses the proposal tool planned and along exciting motion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rosbags', reason='the offline extra (rosbags) is not installed')

from manip_kinematics.compiled.kernel import kernel_available  # noqa: E402, I100
from manip_kinematics.method.identification import Fit  # noqa: E402
from manip_kinematics.model.description import (  # noqa: E402
    load_description,
    parse_body,
    RigidBody,
)
from manip_kinematics.tools import identify_payload as tool  # noqa: E402
from manip_kinematics.tools import propose_payload_poses as poses_tool  # noqa: E402
from manip_kinematics.tools.common import EXIT_BAD_INPUT, ToolError  # noqa: E402
from manip_kinematics.tools.trajectory_loads import interpolate, load_trajectory  # noqa: E402
from support.payload_recordings import (  # noqa: E402
    pinocchio_efforts,
    sine_motion,
    TOOL,
    trajectory_motion,
    write_effort_bag,
)

STANDARD_ERRORS = 4.0
"""Recovered values must lie within this many standard errors of the truth."""
NOISE = 0.05
"""Effort noise (N m)."""
RATE_HZ = 100.0
"""Sample rate of the synthetic recordings (lower than a driver's, to keep the tests quick)."""
LIMITS = ['shoulder_lift_joint=-2.5:-0.5', 'elbow_joint=-2.5:2.5', 'wrist_2_joint=0.3:2.8']
"""ur5e limits for the proposed poses: upper arm above the horizontal, wrist_2 away from 0."""


@pytest.fixture(scope='module')
def ur5e_poses(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('poses') / 'poses.yaml'
    code = poses_tool.main(
        [
            '--description',
            'ur5e',
            '-o',
            str(path),
            '--poses',
            '8',
            '--hold',
            '1.0',
            '--max-velocity',
            '1.0',
            '--max-acceleration',
            '2.0',
            '--candidates',
            '400',
            *[f'--limit={text}' for text in LIMITS],
        ]
    )
    assert code == 0
    return path


def _static_bag(tmp_path: Path, poses: Path, storage: str = 'mcap', velocity: bool = True) -> Path:
    robot = load_description('ur5e')
    stamps, q, qd, qdd = trajectory_motion(robot, poses, RATE_HZ)
    effort = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=NOISE, seed=51)
    return write_effort_bag(
        tmp_path / f'static_{storage}', robot, stamps, q, effort, qd if velocity else None, storage
    )


def test_proposed_poses_are_a_trajectory_that_trajectory_loads_reads_within_the_limits(
    ur5e_poses: Path,
) -> None:
    robot = load_description('ur5e')
    trajectory = load_trajectory(ur5e_poses, robot)
    assert len(trajectory.time) == 16  # 8 poses, each reached and held
    assert np.all(trajectory.qd == 0.0) and np.all(trajectory.qdd == 0.0)
    for text in LIMITS:
        name, span = text.split('=')
        lo, hi = map(float, span.split(':'))
        column = trajectory.q[:, robot.joint_names.index(name)]
        assert np.all(column >= lo) and np.all(column <= hi), name
    t = np.linspace(0.0, trajectory.time[-1], 20001)
    _, qd, qdd = interpolate(trajectory, t)
    assert np.abs(qd).max() <= 1.0 and np.abs(qdd).max() <= 2.0 + 1e-9


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_static_poses_recover_mass_and_com_within_their_standard_errors(
    tmp_path: Path, ur5e_poses: Path, storage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _static_bag(tmp_path, ur5e_poses, storage)
    out = tmp_path / 'payload.yaml'
    assert tool.main([str(bag), '-o', str(out), '--description', 'ur5e', '--quiet']) == 0
    result = tool.identify(bag, description='ur5e', progress=False)
    fit = result.fit
    assert fit.payload is not None and fit.fit is Fit.AUTO and fit.inertia_se is None
    assert result.stats.skipped['no_effort'] == 0 and result.stats.velocity_source == 'measured'
    assert abs(fit.payload.mass - TOOL.mass) < STANDARD_ERRORS * fit.mass_se
    assert np.all(np.abs(fit.payload.com - TOOL.com) < STANDARD_ERRORS * fit.com_se)
    assert fit.mass_se < 0.01 and np.all(fit.com_se < 0.002)  # what 8 poses give at this noise
    written = yaml.safe_load(out.read_text(encoding='utf-8'))
    body = parse_body(written['payload'], 'payload')
    np.testing.assert_allclose(body.mass, fit.payload.mass, rtol=1e-5)
    np.testing.assert_allclose(body.com, fit.payload.com, atol=1e-6)
    params = yaml.safe_load(tool.default_params_path(out).read_text(encoding='utf-8'))
    block = params['/**']['ros__parameters']['payload']
    assert (
        block['mass'] == written['payload']['mass'] and block['com'] == written['payload']['com']
    )
    assert 'inertia' not in block  # poses at rest do not determine it: the node keeps its own
    assert '# not written, the recording does not determine them: inertia' in (
        tool.default_params_path(out).read_text())
    assert '# fit: auto (inertia about the COM kept from the prior: ' in out.read_text()
    assert (
        body.inertia.tolist() == np.zeros((3, 3)).tolist()
    )  # kept from the massless prior, exactly


def test_positions_only_bag_is_differentiated_and_still_recovers_mass_and_com(
    tmp_path: Path, ur5e_poses: Path
) -> None:
    bag = _static_bag(tmp_path, ur5e_poses, velocity=False)
    result = tool.identify(bag, description='ur5e', progress=False)
    fit = result.fit
    assert result.stats.velocity_source == 'differentiated positions' and fit.payload is not None
    assert abs(fit.payload.mass - TOOL.mass) < STANDARD_ERRORS * fit.mass_se
    assert np.all(np.abs(fit.payload.com - TOOL.com) < STANDARD_ERRORS * fit.com_se)


def _motion_bag(tmp_path: Path) -> Path:
    robot = load_description('ur5e')
    stamps, q, qd, qdd = sine_motion(
        robot, seconds=30.0, rate_hz=RATE_HZ, seed=52, amplitude=1.6, frequency=0.5
    )
    effort = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=0.01, seed=53)
    return write_effort_bag(tmp_path / 'motion', robot, stamps, q, effort, qd)


@pytest.mark.parametrize('kernel', ['numpy', 'compiled'])
def test_exciting_motion_recovers_the_inertia_too(tmp_path: Path, kernel: str) -> None:
    bag = _motion_bag(tmp_path)
    result = tool.identify(bag, description='ur5e', fit=Fit.ALL, progress=False, kernel=kernel)
    assert result.settings['batch path'] == kernel
    fit = result.fit
    assert fit.payload is not None and fit.inertia_se is not None and fit.problems == ()
    truth = np.array(
        [
            TOOL.inertia[0, 0],
            TOOL.inertia[1, 1],
            TOOL.inertia[2, 2],
            TOOL.inertia[0, 1],
            TOOL.inertia[0, 2],
            TOOL.inertia[1, 2],
        ]
    )
    got = fit.payload.inertia
    estimate = np.array([got[0, 0], got[1, 1], got[2, 2], got[0, 1], got[0, 2], got[1, 2]])
    assert np.all(np.abs(estimate - truth) < STANDARD_ERRORS * fit.inertia_se), (
        estimate,
        truth,
        fit.inertia_se,
    )
    assert np.all(fit.inertia_se < 1e-3)
    assert abs(fit.payload.mass - TOOL.mass) < STANDARD_ERRORS * fit.mass_se


#: The compiled and the numpy batch paths of the effort rows compute the payload-free efforts,
#: the gripper's motion and the link frames to rounding (~1e-15 relative); the body fitted on
#: them, relative to its size (the mass, |c|, the largest inertia term). The inertia about the
#: COM is ``I_M - m (c^T c E - c c^T)``, half of ``I_M`` cancelling, and the inertia columns of
#: the rows are ~1e-2 of the mass column, so there the 1e-15 shows as ~1e-12 (measured 1.1 to
#: 1.2e-12 on the exciting motion as the rounding of the rows moves; the mass and the COM below
#: 3e-13).
PATH_AGREEMENT = 1e-11
#: The standard errors and the residual RMS per joint: they come from the residual sum of
#: squares ``y^T y - 2 pi^T A^T y + pi^T A^T A pi``, which cancels ``|y|^2 / rss`` ~ 1e7 times
#: on the exciting motion (efforts of tens of N m, noise 0.01 N m), so the 1e-15 of the rows is
#: ~1e-9 there (measured 0.4 to 1.9e-9 on the residual RMS, below 4e-10 on the standard
#: errors).
PATH_AGREEMENT_CANCELLING = 1e-8


def _same_payload(numpy_result: tool.Identification, compiled_result: tool.Identification) -> None:
    assert numpy_result.settings['batch path'] == 'numpy'
    assert compiled_result.settings['batch path'] == 'compiled'
    ours, theirs = compiled_result.fit, numpy_result.fit
    assert (ours.fit, ours.fitted, ours.undetermined, ours.problems) == (
        theirs.fit, theirs.fitted, theirs.undetermined, theirs.problems
    )
    assert ours.payload is not None and theirs.payload is not None
    assert ours.payload.mass == pytest.approx(theirs.payload.mass, rel=PATH_AGREEMENT)
    com, inertia = theirs.payload.com, theirs.payload.inertia
    np.testing.assert_allclose(
        ours.payload.com, com, rtol=0.0, atol=PATH_AGREEMENT * np.linalg.norm(com)
    )
    np.testing.assert_allclose(  # a kept inertia (zero here) is the prior's on both, exactly
        ours.payload.inertia, inertia, rtol=0.0, atol=PATH_AGREEMENT * np.abs(inertia).max()
    )
    finite = np.isfinite(theirs.standard_errors)
    assert np.array_equal(np.isfinite(ours.standard_errors), finite) and finite.any()
    np.testing.assert_allclose(
        ours.standard_errors[finite], theirs.standard_errors[finite],
        rtol=PATH_AGREEMENT_CANCELLING,
    )
    np.testing.assert_allclose(
        ours.joint_noise, theirs.joint_noise, rtol=PATH_AGREEMENT_CANCELLING
    )


def test_the_compiled_batch_path_identifies_the_payload_the_numpy_path_does(
    tmp_path: Path, ur5e_poses: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert kernel_available(), 'CI builds the kernel (test/compiled/test_kernel.py)'
    cases = ((_static_bag(tmp_path, ur5e_poses), Fit.AUTO), (_motion_bag(tmp_path), Fit.ALL))
    for bag, fit in cases:
        results = {
            kernel: tool.identify(bag, description='ur5e', fit=fit, progress=False, kernel=kernel)
            for kernel in ('numpy', 'compiled')
        }
        _same_payload(results['numpy'], results['compiled'])
    first_line = tool.report_lines(results['compiled'])[0]
    assert first_line.endswith('batch path (payload rows): compiled')
    out = tmp_path / 'payload.yaml'
    assert tool.main([str(bag), '-o', str(out), '--description', 'ur5e', '--kernel', 'numpy']) == 0
    assert 'batch path (payload rows): numpy' in capsys.readouterr().out
    assert out.read_text().splitlines()[0].endswith('batch path (payload rows): numpy')


def test_an_unknown_batch_path_is_refused_by_name(tmp_path: Path, ur5e_poses: Path) -> None:
    bag = _static_bag(tmp_path, ur5e_poses)
    with pytest.raises(ToolError, match="--kernel must be one of auto, numpy, compiled, got 'c'"):
        tool.identify(bag, description='ur5e', progress=False, kernel='c')


def test_samples_without_efforts_are_skipped_and_counted(tmp_path: Path, ur5e_poses: Path) -> None:
    robot = load_description('ur5e')
    stamps, q, qd, qdd = trajectory_motion(robot, ur5e_poses, RATE_HZ)
    effort = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=NOISE, seed=54)
    effort[::10, 2] = np.nan  # the effort interface of one joint absent in every 10th message
    bag = write_effort_bag(tmp_path / 'gaps', robot, stamps, q, effort, qd)
    result = tool.identify(bag, description='ur5e', progress=False)
    assert result.stats.skipped['no_effort'] == len(stamps[::10])
    assert result.fit.samples == len(stamps) - len(stamps[::10])


def test_a_nan_velocity_is_an_absent_interface_not_a_bad_sample(
    tmp_path: Path, ur5e_poses: Path
) -> None:
    """
    The live node's rule (process_bag's reader).

    A NaN velocity of one joint in some messages is estimated from positions for that joint; the
    sample is used, not skipped.
    """
    robot = load_description('ur5e')
    stamps, q, qd, qdd = trajectory_motion(robot, ur5e_poses, RATE_HZ)
    effort = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=NOISE, seed=55)
    measured = qd.copy()
    measured[::10, 0] = np.nan  # shoulder_pan's velocity interface absent in every 10th message
    bag = write_effort_bag(tmp_path / 'nan_velocity', robot, stamps, q, effort, measured)
    result = tool.identify(bag, description='ur5e', progress=False)
    fit = result.fit
    assert result.stats.skipped['non_finite'] == 0 and fit.samples == len(stamps)
    first = robot.joint_names[0]
    assert f'{first}: differentiated positions where NaN' in result.stats.velocity_source
    assert fit.payload is not None
    assert abs(fit.payload.mass - TOOL.mass) < STANDARD_ERRORS * fit.mass_se


def test_a_bag_without_efforts_is_refused_with_a_reason(
    tmp_path: Path, ur5e_poses: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = load_description('ur5e')
    stamps, q, qd, qdd = trajectory_motion(robot, ur5e_poses, RATE_HZ)
    bag = write_effort_bag(
        tmp_path / 'none', robot, stamps[:50], q[:50], np.full((50, 6), np.nan), qd[:50]
    )
    out = tmp_path / 'payload.yaml'
    assert (
        tool.main([str(bag), '-o', str(out), '--description', 'ur5e', '--quiet']) == EXIT_BAD_INPUT
    )
    assert 'no sample with finite efforts for every joint' in capsys.readouterr().err
    assert not out.exists()


def test_existing_outputs_and_the_input_bag_are_never_overwritten(
    tmp_path: Path, ur5e_poses: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _static_bag(tmp_path, ur5e_poses)
    mine = tmp_path / 'mine.yaml'
    mine.write_text('my notes\n', encoding='utf-8')
    assert (
        tool.main([str(bag), '-o', str(mine), '--description', 'ur5e', '--quiet'])
        == EXIT_BAD_INPUT
    )
    assert 'exists (use --force' in capsys.readouterr().err and mine.read_text() == 'my notes\n'
    inside = bag / 'metadata.yaml'
    assert (
        tool.main([str(bag), '-o', str(inside), '--description', 'ur5e', '--quiet', '--force'])
        == EXIT_BAD_INPUT
    )
    assert 'inside) the input' in capsys.readouterr().err
    assert (
        tool.main([str(bag), '-o', str(mine), '--description', 'ur5e', '--quiet', '--force']) == 0
    )
    assert 'payload' in yaml.safe_load(mine.read_text(encoding='utf-8'))


def test_a_max_samples_below_one_is_refused_naming_the_option(
    tmp_path: Path, ur5e_poses: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _static_bag(tmp_path, ur5e_poses)
    out = tmp_path / 'payload.yaml'
    code = tool.main([str(bag), '-o', str(out), '--description', 'ur5e', '--max-samples', '-1'])
    assert code == EXIT_BAD_INPUT
    assert '--max-samples must be >= 1, got -1' in capsys.readouterr().err
    assert not out.exists()


def test_a_non_physical_estimate_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Efforts of a negative payload (the arm lighter than its model) give no body to write."""
    robot = load_description('ur5e')
    stamps, q, qd, qdd = sine_motion(robot, seconds=5.0, rate_hz=RATE_HZ, seed=55)
    lighter = 2.0 * pinocchio_efforts(robot, RigidBody.massless(), q, qd, qdd) - pinocchio_efforts(
        robot, TOOL, q, qd, qdd
    )
    bag = write_effort_bag(tmp_path / 'lighter', robot, stamps, q, lighter, qd)
    out = tmp_path / 'payload.yaml'
    assert (
        tool.main([str(bag), '-o', str(out), '--description', 'ur5e', '--quiet']) == EXIT_BAD_INPUT
    )
    assert 'not a physical payload, nothing written' in capsys.readouterr().err
    assert not out.exists() and not tool.default_params_path(out).exists()


def test_propose_poses_needs_limits_for_prismatic_joints_and_names_unknown_joints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'poses.yaml'
    assert (
        poses_tool.main(['--description', 'cartesian_3dof', '-o', str(out), '--limit', 'q9=0:1'])
        == EXIT_BAD_INPUT
    )
    err = capsys.readouterr().err
    assert "unknown joint 'q9'" in err and "prismatic joint 'x' needs --limit x=LO:HI" in err
    assert not out.exists()
    args = [
        '--description',
        'cartesian_3dof',
        '-o',
        str(out),
        '--poses',
        '3',
        '--candidates',
        '50',
    ]
    assert poses_tool.main(args + ['--limit=x=0:0.5', '--limit=y=0:0.5', '--limit=z=0.1:0.4']) == 0
    assert 'no static pose of this arm determines: m*cx; m*cy; m*cz' in out.read_text()


# --- what a recording cannot determine ----------------------------------------------------------

#: One ur5e pose at rest within LIMITS.
ONE_POSE = np.array([0.4, -1.3, 1.2, -0.9, 1.4, 0.3])


def _poses_file(tmp_path: Path, poses: np.ndarray) -> Path:
    robot = load_description('ur5e')
    path = tmp_path / 'poses.yaml'
    path.write_text(poses_tool.trajectory_yaml(robot, poses, 1.0, 1.0, 2.0, []))
    return path


def _static_gravity_rank(poses: np.ndarray) -> int:
    """
    Rank of the mass-and-COM rows at rest, from Pinocchio's gravity regressor.

    Independent of the package: ``computeStaticRegressor`` of the payload's body at the tool
    flange gives the static wrench rows in ``(m, m c)`` at each pose.
    """
    import pinocchio as pin
    from support.reference_pinocchio import build

    arm = build(load_description('ur5e'))
    rows = []
    for q in poses:
        pin.computeJointJacobians(arm.model, arm.data, q)
        pin.updateFramePlacements(arm.model, arm.data)
        jacobian = pin.getFrameJacobian(arm.model, arm.data, arm.gripper_frame, pin.LOCAL)
        gravity = arm.data.oMf[arm.gripper_frame].rotation.T @ arm.model.gravity.linear
        # the static wrench on the flange of a body (m, h = m c): F = m g, M = h x g
        wrench_rows = np.zeros((6, 4))
        wrench_rows[:3, 0] = gravity
        wrench_rows[3:, 1:] = -pin.skew(gravity)
        rows.append(jacobian.T @ wrench_rows)
    singular = np.linalg.svd(np.vstack(rows), compute_uv=False)
    return int((singular > 1e-7 * singular[0]).sum())


@pytest.mark.parametrize('copies', [1, 3])
def test_one_pose_or_identical_ones_do_not_write_the_com_they_cannot_determine(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], copies: int
) -> None:
    poses = np.repeat(ONE_POSE[None, :], copies, axis=0)
    assert _static_gravity_rank(poses) == 3  # the COM along gravity is unseen (Pinocchio)
    robot = load_description('ur5e')
    stamps, q, qd, qdd = trajectory_motion(robot, _poses_file(tmp_path, poses), RATE_HZ)
    effort = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=NOISE, seed=52)
    bag = write_effort_bag(tmp_path / 'one', robot, stamps, q, effort, qd)
    out = tmp_path / 'payload.yaml'
    assert tool.main([str(bag), '-o', str(out), '--description', 'ur5e']) == 0
    printed = capsys.readouterr().out
    assert 'not determined, so not written to the parameters file: com, inertia' in printed
    text = tool.default_params_path(out).read_text(encoding='utf-8')
    block = yaml.safe_load(text)['/**']['ros__parameters']['payload']
    assert set(block) == {'mass'}  # the COM is not written as a value
    assert abs(block['mass'] - TOOL.mass) < 0.05
    assert '# not written, the recording does not determine them: com, inertia' in text
    com_line = next(line for line in out.read_text().splitlines() if line.startswith('  com:'))
    assert com_line.endswith(tool.KEPT_COMMENT)


def test_propose_refuses_poses_that_determine_less_than_the_arm_can(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'poses.yaml'
    args = ['--description', 'ur5e', '-o', str(out), '--candidates', '100',
            *[f'--limit={text}' for text in LIMITS]]
    assert poses_tool.main(args + ['--poses', '1']) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert '--poses 1: the poses determine 3 of the 4 mass-and-COM directions' in err, err
    assert 'give more --poses' in err and not out.exists()
    assert poses_tool.main(args + ['--poses', '2']) == 0  # two poses can: rank 4
    assert 'rank 4 of 4 (singular values above 1e-07 x the largest)' in capsys.readouterr().out
    poses = load_trajectory(out, load_description('ur5e')).q[::2]
    assert _static_gravity_rank(poses) == 4


@pytest.mark.parametrize(
    ('extra', 'says'),
    [
        (['--max-velocity', '1e-300'], '--max-velocity must be in [0.001, 1e+06], got 1e-300'),
        (['--max-velocity', '0'], '--max-velocity must be in [0.001, 1e+06], got 0.0'),
        (['--max-acceleration', 'nan'], '--max-acceleration must be in [0.001, 1e+06]'),
        (['--hold', '-1'], '--hold must be a number of seconds in [0, 1e+06], got -1.0'),
        (['--limit', 'elbow_joint=-1e308:1e308'], 'need LO < HI within [-10000, 10000]'),
        (['--seed', '-1'], '--seed must be a whole number >= 0, got -1'),
        (['--limit', 'elbow_joint=-1:1', '--limit', 'elbow_joint=-2:2'],
         "--limit 'elbow_joint=-2:2': a second --limit for joint 'elbow_joint'"),
    ],
)
def test_propose_refuses_absurd_options_naming_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], says: str
) -> None:
    out = tmp_path / 'poses.yaml'
    code = poses_tool.main(['--description', 'ur5e', '-o', str(out), '--candidates', '50', *extra])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and says in err and 'Traceback' not in err, err
    assert 'hold may be 0' not in err and not out.exists()
