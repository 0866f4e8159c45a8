"""
``identify_dynamics`` on recordings of an arm simulated by forward dynamics (test/support).

The simulator (Pinocchio ``aba``, its own friction and armature) knows the true drive
parameters; the tool sees only a rosbag2 of JointStates, as ``ros2 bag record`` writes one.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from conftest import help_text
from manip_kinematics.compiled.kernel import kernel_available
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import (
    EffortMeaning,
    inertia_matrix,
    load_description,
    RigidBody,
)
from manip_kinematics.tools.common import ToolError
from manip_kinematics.tools.identify_dynamics import identify_dynamics, main, report_lines
from manip_kinematics.tools.process_bag import process_bag
import numpy as np
import pytest
from support.drive_sim import Drives, fourier_reference, simulate
from support.payload_recordings import TOOL, write_effort_bag
import yaml

SECONDS = 6.0
DRIVES = Drives(coulomb=2.0, viscous=1.0, armature=0.05, offset=0.2,
                torque_constant=np.array([0.12, 0.12, 0.1, 0.09, 0.09, 0.08]), gear_ratio=100.0,
                sign=np.array([1, 1, -1, 1, -1, 1]))
POSITION_NOISE, EFFORT_NOISE = 2e-6, 0.05
#: Errors allowed against the simulator's truth: friction and offset (N m, N m s/rad), armature
#: (kg m^2; the 500 Hz differentiation of positions biases it by a few 1e-3).
FRICTION_TOLERANCE, ARMATURE_TOLERANCE = 0.05, 0.01
DRIVE_EFFORT_RMS = 0.3
"""The issue's target for predicted drive efforts on another trajectory (N m rms per joint)."""
TORQUE_CONSTANT_RELATIVE = 0.01
PHANTOM_PEAK = 15.0
"""|F_ext| (N) in free motion that effort noise near a wrist singularity can reach."""


def _bag(tmp_path: Path, robot, report='torque', seed=1, reference=None, name='bag',
         seconds=SECONDS):
    reference = reference or fourier_reference(robot, seed)
    run = simulate(robot, reference, seconds, DRIVES, report=report,
                   position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE, seed=seed)
    return write_effort_bag(tmp_path / name, robot, run.stamps_ns, run.q, run.effort,
                            velocity=run.qd), run


@pytest.fixture(scope='module')
def torque_case(tmp_path_factory):  # type: ignore[no-untyped-def]
    tmp_path = tmp_path_factory.mktemp('torque')
    robot = load_description('ur5e')
    bag, _ = _bag(tmp_path, robot)
    out = tmp_path / 'identified.yaml'
    assert main([str(bag), '-o', str(out), '--description', 'ur5e', '--quiet']) == 0
    return robot, out, tmp_path


def test_friction_offset_and_armature_are_the_simulated_ones(torque_case) -> None:
    _, out, _ = torque_case
    drives = DriveModel.from_robot(load_description(str(out)))
    assert np.abs(drives.coulomb - 2.0).max() < FRICTION_TOLERANCE
    assert np.abs(drives.viscous - 1.0).max() < FRICTION_TOLERANCE
    assert np.abs(drives.offset - 0.2).max() < FRICTION_TOLERANCE
    assert np.abs(drives.armature - 0.05).max() < ARMATURE_TOLERANCE
    assert out.read_text().startswith('# identify_dynamics: ')


def test_the_identified_drives_predict_another_trajectory(torque_case) -> None:
    robot, out, _ = torque_case
    run = simulate(robot, fourier_reference(robot, 7, amplitude=0.6, base_hz=0.13), 4.0, DRIVES)
    drives = DriveModel.from_robot(load_description(str(out)))
    rigid = compute_outputs(robot, run.true_q, run.true_qd, run.true_qdd).reactions.effort
    predicted = drives.drive_effort(run.true_qd, run.true_qdd, rigid)
    error = np.sqrt(np.mean((predicted - (run.motor_torque + 0.2)) ** 2, axis=0))
    assert error.max() < DRIVE_EFFORT_RMS
    # positive control: the description without drives misses by the friction
    bare = np.sqrt(np.mean((rigid - run.motor_torque) ** 2, axis=0))
    assert bare.min() > 1.0


def test_a_joint_that_does_not_move_is_named_and_its_values_not_written(tmp_path) -> None:
    robot = load_description('ur5e')
    moving = fourier_reference(robot, 2)

    def still_wrist(t):  # type: ignore[no-untyped-def]
        q, qd, qdd = moving(t)
        q[:, 5], qd[:, 5], qdd[:, 5] = 0.4, 0.0, 0.0
        return q, qd, qdd

    bag, _ = _bag(tmp_path, robot, reference=still_wrist)
    result = identify_dynamics(bag, description='ur5e', progress=False)
    wrist = result.joints[5]
    assert {'coulomb', 'viscous', 'armature'} <= set(wrist.undetermined)
    assert all(np.isinf(wrist.errors[k]) for k in ('coulomb', 'viscous', 'armature'))
    assert not result.joints[0].undetermined
    out = tmp_path / 'out.yaml'
    assert main([str(bag), '-o', str(out), '--description', 'ur5e', '--quiet']) == 0
    written = load_description(str(out)).joints[5].drive
    assert written.coulomb == 0.0 and written.armature == 0.0  # the description's
    assert 'wrist_3_joint: NOT DETERMINED by this recording' in out.read_text()


def test_torque_constants_of_currents_are_identified_with_a_tool_on(tmp_path) -> None:
    data = yaml.safe_load(open('config/robots/ur5e.yaml'))
    data['payload'] = {'mass': TOOL.mass, 'com': TOOL.com.tolist(),
                       'inertia': {'ixx': 0.0041, 'iyy': 0.0052, 'izz': 0.0033}}
    data['drive'] = {'gear_ratio': 100.0}
    description = tmp_path / 'with_tool.yaml'
    description.write_text(yaml.safe_dump(data))
    robot = load_description(str(description))
    bag, _ = _bag(tmp_path, robot, report='current')
    result = identify_dynamics(bag, description=str(description),
                               effort_meaning=EffortMeaning.CURRENT, progress=False)
    assert result.meaning is EffortMeaning.CURRENT
    truth = DRIVES.per_joint('sign', 6) * DRIVES.per_joint('torque_constant', 6) * 100.0
    scale = np.array([j.values['scale'] for j in result.joints])
    assert np.abs(scale / truth - 1.0).max() < TORQUE_CONSTANT_RELATIVE
    coulomb = np.array([j.values['coulomb'] for j in result.joints])
    assert np.abs(coulomb - 2.0).max() < FRICTION_TOLERANCE


def test_currents_without_a_load_on_the_last_joint_leave_its_constant_undetermined(
        tmp_path) -> None:
    robot = load_description('ur5e')
    bag, _ = _bag(tmp_path, robot, report='current', seed=4)
    out = tmp_path / 'out.yaml'
    assert main([str(bag), '-o', str(out), '--description', 'ur5e', '--effort-meaning',
                 'current', '--quiet']) == 0
    written = load_description(str(out))
    assert written.joints[5].drive.effort_meaning is EffortMeaning.NONE
    assert written.joints[1].drive.effort_meaning is EffortMeaning.CURRENT
    assert 'wrist_3_joint: the torque constant needs a rigid-body load' in out.read_text()


#: The compiled and the numpy batch paths: the determined drive parameters of a torque fit
#: (the two compute tau_rb to rounding, ~1e-15 relative, and the fit's condition carries that).
PATH_AGREEMENT = 1e-12
#: The same for a current fit (the parameters divided by the fitted 1 / c, the delta method's
#: standard errors) and for every fit's standard errors and rms errors, which come from the
#: residual sum of squares ``y^T y - 2 theta^T X^T y + theta^T X^T X theta``: it cancels
#: |y|^2 / rss ~ 1e5 times, so the 1e-15 of tau_rb is 1e-10 there.
PATH_AGREEMENT_CANCELLING = 1e-9


def _same_identification(numpy_fit, compiled_fit, values_tolerance: float,
                         errors_tolerance: float = PATH_AGREEMENT_CANCELLING) -> None:
    assert numpy_fit.settings['batch path'] == 'numpy'
    assert compiled_fit.settings['batch path'] == 'compiled'
    for ours, theirs in zip(compiled_fit.joints, numpy_fit.joints):
        assert ours.undetermined == theirs.undetermined and ours.clipped == theirs.clipped
        for key in theirs.values:
            if key in theirs.undetermined:
                continue
            assert ours.values[key] == pytest.approx(theirs.values[key], rel=values_tolerance)
            assert ours.errors[key] == pytest.approx(theirs.errors[key], rel=errors_tolerance)
        assert ours.condition == pytest.approx(theirs.condition, rel=values_tolerance)
        for field in ('rms_fit', 'rms_held_out'):
            assert getattr(ours, field) == pytest.approx(  # NaN: a current without its c
                getattr(theirs, field), rel=errors_tolerance, nan_ok=True)


def test_the_compiled_batch_path_identifies_the_drives_the_numpy_path_does(
        torque_case, tmp_path) -> None:
    assert kernel_available(), 'CI builds the kernel (test/compiled/test_kernel.py)'
    _, _, case_path = torque_case
    torque = {path: identify_dynamics(case_path / 'bag', description='ur5e', progress=False,
                                      kernel=path) for path in ('numpy', 'compiled')}
    _same_identification(torque['numpy'], torque['compiled'], PATH_AGREEMENT)
    bag, _ = _bag(tmp_path, load_description('ur5e'), report='current', seed=4)
    current = {path: identify_dynamics(bag, description='ur5e', progress=False, kernel=path,
                                       effort_meaning=EffortMeaning.CURRENT)
               for path in ('numpy', 'compiled')}
    _same_identification(current['numpy'], current['compiled'], PATH_AGREEMENT_CANCELLING)
    assert 'batch path (tau_rb): compiled' in report_lines(torque['compiled'])[0]


def test_an_unknown_batch_path_is_refused_by_name(torque_case) -> None:
    _, _, case_path = torque_case
    with pytest.raises(ToolError, match="--kernel must be one of auto, numpy, compiled, got 'c'"):
        identify_dynamics(case_path / 'bag', description='ur5e', progress=False, kernel='c')


def test_an_existing_output_is_not_replaced_without_force(torque_case, capsys) -> None:
    _, out, tmp_path = torque_case
    before = out.read_text()
    assert main([str(tmp_path / 'bag'), '-o', str(out), '--description', 'ur5e',
                 '--quiet']) == 2
    assert 'exists (use --force' in capsys.readouterr().err
    assert out.read_text() == before


def test_help_names_the_options(capsys) -> None:
    text = help_text(main, capsys)
    for option in ('--effort-meaning', '--held-out', '--description', '--force', '--payload',
                   '--kernel'):
        assert option in text


def test_process_bag_uses_the_identified_drives_for_the_external_wrench(torque_case) -> None:
    robot, out, tmp_path = torque_case
    later, _ = _bag(tmp_path, robot, seed=11, name='later', seconds=2.0)
    with_drives = process_bag(later, tmp_path / 'with_drives', description=str(out),
                              plots=False, csv=False, progress=False)
    rigid = process_bag(later, tmp_path / 'rigid', description='ur5e', plots=False, csv=False,
                        progress=False)
    assert with_drives.notes['external wrench estimates'] == with_drives.samples
    assert with_drives.notes['peak |F_ext| [N]'] < PHANTOM_PEAK
    assert rigid.notes['peak |F_ext| [N]'] > 5 * PHANTOM_PEAK  # the friction it misses (damped)
    ignored = process_bag(later, tmp_path / 'ignored', description=str(out), plots=False,
                          csv=False, progress=False, effort_meaning=EffortMeaning.NONE)
    assert ignored.notes['external wrench estimates'] == 0
    assert ignored.notes['samples with efforts ignored (effort_meaning none)'] > 0


# --- the links' base parameters (--links) -------------------------------------------------------

LINKS_SECONDS = 30.0
"""Excitation for the links and drives together (the issue allows up to 60 s)."""


def _perturbed_ur5e(tmp_path: Path) -> Path:
    """Return a UR5e description with every link's mass (+-20 %) and COM (+-2 cm) changed."""
    data = yaml.safe_load(open('config/robots/ur5e.yaml'))
    rng = np.random.default_rng(5)
    for joint in data['joints']:
        link = joint['link']
        link['mass'] *= float(rng.uniform(0.8, 1.2))
        link['com'] = (np.array(link['com']) + rng.uniform(-0.02, 0.02, 3)).tolist()
    path = tmp_path / 'true_arm.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope='module')
def links_case(tmp_path_factory):  # type: ignore[no-untyped-def]
    tmp_path = tmp_path_factory.mktemp('links')
    true_arm = load_description(str(_perturbed_ur5e(tmp_path)))
    reference = fourier_reference(true_arm, 3, amplitude=1.0, base_hz=0.1)
    bag, _ = _bag(tmp_path, true_arm, reference=reference, seed=3, seconds=LINKS_SECONDS)
    out = tmp_path / 'identified.yaml'
    assert main([str(bag), '-o', str(out), '--description', 'ur5e', '--links', '--quiet']) == 0
    return true_arm, out, bag


def test_identified_links_predict_the_drive_efforts_of_another_trajectory(links_case) -> None:
    true_arm, out, _ = links_case
    run = simulate(true_arm, fourier_reference(true_arm, 7, amplitude=0.6, base_hz=0.13), 4.0,
                   DRIVES)
    truth = run.motor_torque + 0.2
    identified = load_description(str(out))
    for robot, below in ((identified, True), (load_description('ur5e'), False)):
        rigid = compute_outputs(robot, run.true_q, run.true_qd, run.true_qdd).reactions.effort
        predicted = DriveModel.from_robot(identified).drive_effort(
            run.true_qd, run.true_qdd, rigid)
        error = np.sqrt(np.mean((predicted - truth) ** 2, axis=0))
        # positive control: the description's links miss by more than the target
        assert bool(error.max() < DRIVE_EFFORT_RMS) is below


def test_identified_links_are_physical_bodies(links_case) -> None:
    _, out, _ = links_case
    for joint in load_description(str(out)).joints:
        body = joint.link.body
        principal = np.linalg.eigvalsh(body.inertia)
        assert body.mass > 0.0 and principal.min() >= 0.0
        assert all(principal[k] <= principal[(k + 1) % 3] + principal[(k + 2) % 3] + 1e-12
                   for k in range(3))


def test_the_report_names_what_the_recording_cannot_determine(links_case) -> None:
    _, out, _ = links_case
    text = out.read_text()
    assert '# links: 36 base parameters of 60' in text
    assert 'never in any effort: shoulder_link.m' in text
    assert 'shoulder_pan_joint: NOT DETERMINED by this recording' in text  # its armature


def test_links_with_currents_are_refused(links_case, capsys) -> None:
    _, _, bag = links_case
    assert main([str(bag), '-o', str(bag.parent / 'x.yaml'), '--description', 'ur5e',
                 '--links', '--effort-meaning', 'current', '--quiet']) == 2
    assert '--links needs the efforts as torques' in capsys.readouterr().err


def test_links_from_a_description_link_that_is_no_body_are_refused(tmp_path, capsys) -> None:
    data = yaml.safe_load(open('config/robots/ur5e.yaml'))
    data['joints'][2]['link']['inertia'] = {'ixx': 1.0, 'iyy': 0.1, 'izz': 0.1}
    description = tmp_path / 'bad.yaml'
    description.write_text(yaml.safe_dump(data))
    robot = load_description('ur5e')
    bag, _ = _bag(tmp_path, robot, seconds=0.5)
    code = main([str(bag), '-o', str(tmp_path / 'x.yaml'), '--description', str(description),
                 '--links', '--quiet'])
    assert code == 2
    err = capsys.readouterr().err
    assert 'joints[2].link.inertia: principal moments break the triangle' in err


# --- the payload with the drives (--payload) ----------------------------------------------------

PAYLOAD = RigidBody(2.3, np.array([0.012, 0.021, 0.055]),
                    inertia_matrix(0.006, 0.007, 0.004, 0.0003, -0.0002, 0.0001))
"""The payload on the simulated gripper (its COM 6 cm from M)."""
PAYLOAD_SECONDS = 30.0
PAYLOAD_AMPLITUDE = 1.2
"""An excitation that turns the gripper enough to show the payload's inertia."""
MASS_RELATIVE, COM_TOLERANCE = 0.01, 0.002
"""The issue's targets: payload mass within 1 %, COM within 2 mm."""
INERTIA_TOLERANCE = 2e-3
"""Inertia terms about the COM (kg m^2), against the simulated payload's."""
SCALE_RELATIVE = 0.03
"""A torque constant identified on the payload alone (the last wrist's)."""


def _payload_bag(tmp_path: Path, report: str, *, seconds: float = PAYLOAD_SECONDS,
                 amplitude: float = PAYLOAD_AMPLITUDE):  # type: ignore[no-untyped-def]
    loaded = replace(load_description('ur5e'), payload=PAYLOAD)
    reference = fourier_reference(loaded, 1, amplitude=amplitude)
    return _bag(tmp_path, loaded, report=report, reference=reference, seconds=seconds,
                name=f'payload_{report}')[0]


@pytest.fixture(scope='module')
def payload_torque_case(tmp_path_factory):  # type: ignore[no-untyped-def]
    tmp_path = tmp_path_factory.mktemp('payload_torque')
    bag = _payload_bag(tmp_path, 'torque')
    out = tmp_path / 'identified.yaml'
    assert main([str(bag), '-o', str(out), '--description', 'ur5e', '--payload',
                 '--quiet']) == 0
    return out, bag


def test_the_payload_is_identified_with_the_drives_and_written(payload_torque_case) -> None:
    out, _ = payload_torque_case
    identified = load_description(str(out))
    body = identified.payload
    assert abs(body.mass / PAYLOAD.mass - 1.0) < MASS_RELATIVE
    assert np.linalg.norm(body.com - PAYLOAD.com) < COM_TOLERANCE
    assert np.abs(body.inertia - PAYLOAD.inertia).max() < INERTIA_TOLERANCE
    drives = DriveModel.from_robot(identified)
    assert np.abs(drives.coulomb - 2.0).max() < FRICTION_TOLERANCE
    assert np.abs(drives.armature - 0.05).max() < ARMATURE_TOLERANCE
    text = out.read_text()
    assert '# payload (with the drives, one weighted fit' in text
    assert 'payload: inertia about the COM ixx' in text


def test_the_identified_payload_and_drives_predict_another_trajectory(
        payload_torque_case) -> None:
    out, _ = payload_torque_case
    loaded = replace(load_description('ur5e'), payload=PAYLOAD)
    run = simulate(loaded, fourier_reference(loaded, 7, amplitude=0.6, base_hz=0.13), 4.0,
                   DRIVES)
    identified = load_description(str(out))
    rigid = compute_outputs(identified, run.true_q, run.true_qd, run.true_qdd).reactions.effort
    predicted = DriveModel.from_robot(identified).drive_effort(run.true_qd, run.true_qdd, rigid)
    error = np.sqrt(np.mean((predicted - (run.motor_torque + 0.2)) ** 2, axis=0))
    assert error.max() < DRIVE_EFFORT_RMS


@pytest.fixture(scope='module')
def payload_current_bag(tmp_path_factory):  # type: ignore[no-untyped-def]
    return _payload_bag(tmp_path_factory.mktemp('payload_current'), 'current')


def test_payload_from_currents_of_unknown_torque_constants(payload_current_bag) -> None:
    result = identify_dynamics(payload_current_bag, description='ur5e',
                               effort_meaning=EffortMeaning.CURRENT, progress=False,
                               payload=True)
    assert result.payload is not None and result.payload.body is not None
    body = result.payload.body
    assert abs(body.mass / PAYLOAD.mass - 1.0) < MASS_RELATIVE
    assert np.linalg.norm(body.com - PAYLOAD.com) < COM_TOLERANCE
    truth = DRIVES.per_joint('sign', 6) * DRIVES.per_joint('torque_constant', 6) * 100.0
    scale = np.array([j.values['scale'] for j in result.joints])
    # the last wrist's constant too: the payload loads that joint, and the payload is fitted
    assert np.abs(scale / truth - 1.0).max() < SCALE_RELATIVE
    assert not any(j.undetermined for j in result.joints)


def test_a_recording_that_cannot_see_the_inertia_says_so(tmp_path) -> None:
    bag = _payload_bag(tmp_path, 'torque', seconds=10.0, amplitude=0.7)
    out = tmp_path / 'out.yaml'
    assert main([str(bag), '-o', str(out), '--description', 'ur5e', '--payload',
                 '--quiet']) == 0
    text = out.read_text()
    assert ("payload: NOT DETERMINED by this recording (the description's kept): Ixx, Iyy, "
            'Izz, Ixy, Ixz, Iyz') in text
    assert 'the recording cannot see the inertia' in text
    body = load_description(str(out)).payload
    assert abs(body.mass / PAYLOAD.mass - 1.0) < MASS_RELATIVE
    assert np.linalg.norm(body.com - PAYLOAD.com) < COM_TOLERANCE
    assert np.abs(body.inertia).max() == 0.0  # the description's (no payload)


def test_payload_with_links_is_refused(payload_torque_case, capsys) -> None:
    _, bag = payload_torque_case
    assert main([str(bag), '-o', str(bag.parent / 'x.yaml'), '--description', 'ur5e',
                 '--links', '--payload', '--quiet']) == 2
    assert "payload is not separable from the last link's parameters" in capsys.readouterr().err


#: The compiled and the numpy batch paths of ``--payload`` (``tau_rb`` and the payload's effort
#: rows from the kernel's outputs and link frames) on a torque fit: the payload relative to its
#: size (the mass, ``|c|``, the largest inertia term) and the drives' parameters. The rows agree
#: to rounding of their largest terms (gravity's, ~10 m/s^2 times the lever); the inertia
#: columns, driven by ``eps`` and ``omega^2`` of a few rad/s^2, carry that as ~1e-12 of their own
#: size, and the inertia about the COM cancels about half of ``I_M``: measured 0.5 to 1.6e-11 on
#: the inertia (as the rounding of the rows moves), 1.5e-12 on the drives' parameters. The
#: standard errors and rms errors are held to :data:`PATH_AGREEMENT_CANCELLING` (measured
#: 1.5e-10).
PAYLOAD_PATH_AGREEMENT = 1e-10
#: The same for a current fit, values and errors alike: Gauss-Newton on the bilinear ``b_j pi``,
#: the payload fitted with every ``1 / c_j`` (condition 48 against the torque fit's 12), each
#: value divided by its fitted ``1 / c``, the errors from the cancelling residual sum of squares:
#: measured at most 2.5e-10 on the values (the inertia) and 8.4e-10 on the errors (a drive's).
PAYLOAD_CURRENT_PATH_AGREEMENT = 1e-8


def _same_payload(numpy_fit, compiled_fit,  # type: ignore[no-untyped-def]
                  tolerance: float, errors_tolerance: float) -> None:
    ours, theirs = compiled_fit.payload, numpy_fit.payload
    assert ours.undetermined == theirs.undetermined and ours.problem == theirs.problem
    assert ours.inertia_kept == theirs.inertia_kept
    assert ours.body.mass == pytest.approx(theirs.body.mass, rel=tolerance)
    com, inertia = theirs.body.com, theirs.body.inertia
    np.testing.assert_allclose(ours.body.com, com, rtol=0.0,
                               atol=tolerance * np.linalg.norm(com))
    np.testing.assert_allclose(ours.body.inertia, inertia, rtol=0.0,
                               atol=tolerance * np.abs(inertia).max())
    finite = np.isfinite(theirs.errors)
    assert np.array_equal(np.isfinite(ours.errors), finite) and finite.any()
    np.testing.assert_allclose(ours.errors[finite], theirs.errors[finite], rtol=errors_tolerance)


def test_the_compiled_batch_path_identifies_the_payload_and_drives_the_numpy_path_does(
        payload_torque_case, payload_current_bag) -> None:
    assert kernel_available(), 'CI builds the kernel (test/compiled/test_kernel.py)'
    _, bag = payload_torque_case
    torque = {path: identify_dynamics(bag, description='ur5e', progress=False, payload=True,
                                      kernel=path) for path in ('numpy', 'compiled')}
    _same_identification(torque['numpy'], torque['compiled'], PAYLOAD_PATH_AGREEMENT)
    _same_payload(torque['numpy'], torque['compiled'], PAYLOAD_PATH_AGREEMENT,
                  PATH_AGREEMENT_CANCELLING)
    current = {path: identify_dynamics(payload_current_bag, description='ur5e', progress=False,
                                       effort_meaning=EffortMeaning.CURRENT, payload=True,
                                       kernel=path) for path in ('numpy', 'compiled')}
    _same_identification(current['numpy'], current['compiled'], PAYLOAD_CURRENT_PATH_AGREEMENT,
                         PAYLOAD_CURRENT_PATH_AGREEMENT)
    _same_payload(current['numpy'], current['compiled'], PAYLOAD_CURRENT_PATH_AGREEMENT,
                  PAYLOAD_CURRENT_PATH_AGREEMENT)
    assert 'batch path (tau_rb, payload rows): compiled' in report_lines(torque['compiled'])[0]
    assert 'batch path (tau_rb, payload rows): numpy' in report_lines(torque['numpy'])[0]
