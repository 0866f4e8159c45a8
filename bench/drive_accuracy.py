"""
Drive identification and external wrench accuracy on an arm simulated by forward dynamics.

The issue-21 targets, measured on ``test/support/drive_sim.py`` (the bundled ur5e, Pinocchio
``aba`` with its own friction and armature, 2 kHz, sampled at 500 Hz): Coulomb ``Fc`` and viscous
1 N m s/rad, armature 0.05 kg m^2, offset 0.2 N m on every joint, position noise ``sigma_q``,
effort noise 0.05 N m. For each case:

1. an excitation recording (finite Fourier series, ``length`` s) is written as a rosbag2 and
   identified by ``identify_dynamics`` (the tool's function, as the command runs it);
2. a different trajectory (another seed, another base frequency; 20 s; the same for every row)
   is simulated twice: free motion, and a 20 N force on the gripper (base axes, at M; ramped in
   over 0.5 s, the first second not scored); each is estimated as ``process_bag`` does
   (offline Savitzky-Golay 15/3 on positions with the measured velocities, ``tau_rb`` of the
   description, the identified drives, the damped least squares of
   ``estimate_external_wrench``);
3. the same estimate with the description's rigid body only (today's model) is the baseline.

Reported: drive effort error (predicted minus the simulator's motor torque plus offset, rms per
joint, worst joint), |F_ext| in free motion (rms, peak), the 20 N contact's error (rms of the
force error vector, base axes), for torques and for currents (unknown torque constants, a 1.7 kg
tool on the gripper in the description so that the last wrist carries a load), and the
mock-hardware case through the node's per-sample rules (``ExternalLoads``).

The payload rows: the drives identified from the 60 s excitation as above (for currents with the
1.7 kg tool in the description, which then comes off), then a 2.3 kg payload on the gripper and
a 30 s recording of another excitation, identified by ``identify_payload`` with ``--description``
the identified one (its drives, and for currents its torque constants), against the same with
the bundled description (no drives: today's model). Mass error (%), COM error (mm). Then the
rows of ``identify_dynamics --payload``: the payload with the drives from one 60 s excitation
recording with the payload on, on the bare description (for currents: no tool, every torque
constant unknown).

Then the time of ``identify_dynamics`` on the 60 s recording against ``identify_payload`` on the
same bag, and of ``identify_dynamics --links`` and ``--payload``.

    python bench/drive_accuracy.py [--quick | --only payload] [--out FILE]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from manip_kinematics.method.drive import DriveModel  # noqa: E402
from manip_kinematics.method.external import (  # noqa: E402
    chain_frames,
    estimate_external_wrench,
    gripper_jacobian,
)
from manip_kinematics.method.identification import Fit  # noqa: E402
from manip_kinematics.method.outputs import compute_outputs  # noqa: E402
from manip_kinematics.model.description import (  # noqa: E402
    EffortMeaning,
    inertia_matrix,
    load_description,
    RigidBody,
)
from manip_kinematics.stream.external_loads import ExternalLoads  # noqa: E402
from manip_kinematics.tools.identify_dynamics import (  # noqa: E402
    description_yaml,
    identify_dynamics,
)
from manip_kinematics.tools.identify_payload import identify  # noqa: E402
from manip_kinematics.tools.process_bag import Differentiator  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
from support.drive_sim import Drives, fourier_reference, simulate  # noqa: E402
from support.payload_recordings import TOOL, write_effort_bag  # noqa: E402
from support.reference_pinocchio import build  # noqa: E402
import yaml  # noqa: E402

CONTACT = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0])
"""The constant contact: 20 N down at M (base axes)."""
EVALUATION_SECONDS = 20.0
EVALUATION_SEED = 101
"""The evaluation trajectory, the same for every row (the excitation uses seed 1)."""
EFFORT_NOISE = 0.05
GEAR = 100.0
K_T = np.array([0.12, 0.12, 0.1, 0.09, 0.09, 0.08])


def drives(coulomb: float) -> Drives:
    return Drives(coulomb=coulomb, viscous=1.0, armature=0.05, offset=0.2, torque_constant=K_T,
                  gear_ratio=GEAR, sign=np.array([1, 1, -1, 1, -1, 1]))


def tool_description(folder: Path) -> str:
    data = yaml.safe_load(open(Path(__file__).resolve().parent.parent / 'config/robots/ur5e.yaml'))
    data['payload'] = {'mass': TOOL.mass, 'com': [float(v) for v in TOOL.com],
                       'inertia': {'ixx': 0.0041, 'iyy': 0.0052, 'izz': 0.0033}}
    data['drive'] = {'gear_ratio': GEAR}
    path = folder / 'ur5e_tool.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def estimate(robot, model, run):  # type: ignore[no-untyped-def]
    """Return ``(drive effort error (N, n), wrench in base axes (N, 6))``, as process_bag."""
    t = (run.stamps_ns - run.stamps_ns[0]) * 1e-9
    qd, qdd = Differentiator('savgol', 15, 3).derivatives(t, run.q, run.qd)
    rigid = compute_outputs(robot, run.q, qd, qdd).reactions.effort
    drive = model.drive_effort(qd, qdd, rigid)
    torque = model.joint_torque_from_effort(run.effort)
    frames = chain_frames(robot, run.q)
    fit = estimate_external_wrench(gripper_jacobian(robot, frames, in_gripper_axes=True),
                                   torque - drive)
    arm = build(robot)
    base = np.empty_like(fit.wrench)
    for k, q in enumerate(run.true_q):  # gripper axes -> base axes, by Pinocchio
        pin.forwardKinematics(arm.model, arm.data, q)
        pin.updateFramePlacements(arm.model, arm.data)
        rotation = arm.data.oMf[arm.gripper_frame].rotation
        base[k] = np.concatenate([rotation @ fit.wrench[k, :3], rotation @ fit.wrench[k, 3:]])
    return drive - (run.motor_torque + 0.2 + run.external_torque), base


EDGE = 25
"""Samples dropped at each end (the differentiator's reach)."""
CONTACT_SETTLE = 500
"""Samples (1 s) dropped at the start of the contact run: the contact ramps in over 0.5 s."""


def contact_ramp(t: float) -> np.ndarray:
    """Return the contact at time ``t``: ramped in over 0.5 s, then constant."""
    return CONTACT * min(t / 0.5, 1.0)


def edge(values: np.ndarray, cut: int = EDGE) -> np.ndarray:
    """Drop the first ``cut`` and the last :data:`EDGE` samples."""
    return values[cut:-EDGE]


def case(folder: Path, coulomb: float, sigma_q: float, length: float, seed: int,
         report: str = 'torque', velocity: bool = True) -> dict[str, object]:
    """
    Return one row: identify from ``length`` s, evaluate on another trajectory.

    ``velocity``: whether the JointStates carry the simulated velocities (else every velocity
    and acceleration is differentiated from the noisy positions).
    """
    description = tool_description(folder) if report == 'current' else 'ur5e'
    robot = load_description(description)
    truth = drives(coulomb)
    excitation = simulate(robot, fourier_reference(robot, seed), length, truth, report=report,
                          position_noise=sigma_q, effort_noise=EFFORT_NOISE, seed=seed,
                          velocity=velocity)
    bag = write_effort_bag(
        folder / f'bag_{seed}_{report}_{length:g}_{coulomb:g}_{sigma_q:g}_{velocity}',
        robot, excitation.stamps_ns, excitation.q, excitation.effort, velocity=excitation.qd)
    meaning = EffortMeaning.CURRENT if report == 'current' else None
    started = time.perf_counter()
    result = identify_dynamics(bag, description=description, effort_meaning=meaning,
                               progress=False)
    seconds = time.perf_counter() - started
    out = folder / f'identified_{seed}_{report}.yaml'
    out.write_text(description_yaml(description, result))
    identified = DriveModel.from_robot(load_description(str(out)))
    rigid_only = DriveModel.from_robot(robot).with_meaning(meaning)
    if report == 'current':  # today's model, but with the torque constants known
        rigid_only = rigid_only.with_values(scale=truth.per_joint('sign', 6) * K_T * GEAR)
    reference = fourier_reference(robot, EVALUATION_SEED, amplitude=0.6, base_hz=0.13)
    row: dict[str, object] = {'report': report, 'Fc': coulomb, 'sigma_q': sigma_q,
                              'velocity': 'measured' if velocity else 'from q',
                              'length': length, 'identify_s': seconds,
                              'undetermined': sum(len(j.undetermined) for j in result.joints)}
    for contact in (False, True):
        run = simulate(robot, reference, EVALUATION_SECONDS, truth, report=report,
                       wrench=contact_ramp if contact else None, position_noise=sigma_q,
                       effort_noise=EFFORT_NOISE, seed=seed + 1, velocity=velocity)
        for label, model in (('identified', identified), ('rigid', rigid_only)):
            error, wrench = estimate(robot, model, run)
            force = edge(wrench[:, :3], CONTACT_SETTLE if contact else EDGE)
            if contact:
                miss = np.linalg.norm(force - CONTACT[:3], axis=1)
                row[f'{label} contact rms'] = float(np.sqrt(np.mean(miss ** 2)))
            else:
                size = np.linalg.norm(force, axis=1)
                row[f'{label} free rms'] = float(np.sqrt(np.mean(size ** 2)))
                row[f'{label} free peak'] = float(size.max())
                row[f'{label} drive rms'] = float(np.sqrt(np.mean(edge(error) ** 2, axis=0)).max())
    return row


PAYLOAD = RigidBody(2.3, np.array([0.012, 0.021, 0.055]),
                    inertia_matrix(0.006, 0.007, 0.004, 0.0003, -0.0002, 0.0001))
"""The payload the payload rows identify (the tool of the current rows is taken off first)."""
PAYLOAD_SECONDS = 30.0
PAYLOAD_SEED = 21


def payload_case(folder: Path, report: str) -> dict[str, object]:
    """Return one payload row: drives identified, then :data:`PAYLOAD` by identify_payload."""
    description = tool_description(folder) if report == 'current' else 'ur5e'
    robot = load_description(description)
    truth = drives(2.0)
    meaning = EffortMeaning.CURRENT if report == 'current' else None
    excitation = simulate(robot, fourier_reference(robot, 1), 60.0, truth, report=report,
                          position_noise=2e-6, effort_noise=EFFORT_NOISE, seed=1)
    bag = write_effort_bag(folder / f'payload_drives_{report}', robot, excitation.stamps_ns,
                           excitation.q, excitation.effort, velocity=excitation.qd)
    result = identify_dynamics(bag, description=description, effort_meaning=meaning,
                               progress=False)
    out = folder / f'payload_drives_{report}.yaml'
    out.write_text(description_yaml(description, result))
    loaded = replace(robot, payload=PAYLOAD)
    run = simulate(loaded, fourier_reference(loaded, PAYLOAD_SEED), PAYLOAD_SECONDS, truth,
                   report=report, position_noise=2e-6, effort_noise=EFFORT_NOISE,
                   seed=PAYLOAD_SEED)
    recording = write_effort_bag(folder / f'payload_{report}', loaded, run.stamps_ns, run.q,
                                 run.effort, velocity=run.qd)
    row: dict[str, object] = {'report': report}
    bare = tool_description(folder) if report == 'current' else 'ur5e'
    for label, used in (('identified', str(out)), ('rigid', bare)):
        if label == 'rigid' and report == 'current':
            row['rigid mass %'] = row['rigid com mm'] = float('nan')  # no torque constants
            continue
        fit = identify(recording, description=used, fit=Fit.AUTO, progress=False,
                       effort_meaning=meaning).fit
        body = fit.payload
        assert body is not None
        row[f'{label} mass %'] = 100.0 * abs(body.mass / PAYLOAD.mass - 1.0)
        row[f'{label} com mm'] = 1000.0 * float(np.linalg.norm(body.com - PAYLOAD.com))
    return row


def payload_with_drives_case(folder: Path, report: str) -> dict[str, object]:
    """
    Return a payload row of ``identify_dynamics --payload``: one excitation with the payload on.

    The bare ur5e description (no drives, no payload, no tool: for currents every torque
    constant unknown), 60 s of the drive rows' excitation with :data:`PAYLOAD` on the gripper.
    """
    robot = load_description('ur5e')
    loaded = replace(robot, payload=PAYLOAD)
    meaning = EffortMeaning.CURRENT if report == 'current' else None
    run = simulate(loaded, fourier_reference(loaded, 1), 60.0, drives(2.0), report=report,
                   position_noise=2e-6, effort_noise=EFFORT_NOISE, seed=1)
    bag = write_effort_bag(folder / f'payload_with_drives_{report}', loaded, run.stamps_ns,
                           run.q, run.effort, velocity=run.qd)
    result = identify_dynamics(bag, description='ur5e', effort_meaning=meaning,
                               progress=False, payload=True)
    assert result.payload is not None and result.payload.body is not None
    body = result.payload.body
    row: dict[str, object] = {
        'report': f'{report}, identify_dynamics --payload',
        'identified mass %': 100.0 * abs(body.mass / PAYLOAD.mass - 1.0),
        'identified com mm': 1000.0 * float(np.linalg.norm(body.com - PAYLOAD.com)),
        'rigid mass %': float('nan'), 'rigid com mm': float('nan'),
        'inertia': ('not determined' if result.payload.inertia_kept else
                    f'worst term {np.abs(body.inertia - PAYLOAD.inertia).max():.1e} kg m^2 off'),
    }
    if report == 'current':
        truth = drives(2.0).per_joint('sign', 6) * K_T * GEAR
        scale = np.array([j.values['scale'] for j in result.joints])
        row['inertia'] = (f"{row['inertia']}; torque constants: worst "
                          f'{100.0 * np.abs(scale / truth - 1.0).max():.2f} % off')
    return row


def mock_hardware() -> str:
    """Return what the node's rules do with all-zero efforts of a moving ur5e."""
    robot = load_description('ur5e')
    run = simulate(robot, fourier_reference(robot, 5), 2.0, drives(2.0), report='zeros')
    loads = ExternalLoads(robot, None)
    outputs = compute_outputs(robot, run.true_q, run.true_qd, run.true_qdd)
    _, estimates = loads.apply(outputs, run.true_q, list(run.stamps_ns.tolist()),
                               list(run.effort), run.true_qd, run.true_qdd)
    published = sum(1 for e in estimates if e is not None and e.wrench is not None)
    warning, _ = loads.report()
    return (f'{len(estimates)} samples with all-zero efforts: {published} wrenches or '
            f'residuals published; /diagnostics WARN: "{warning[:160]}..."')


def timing(folder: Path) -> str:
    """Return the time of identify_dynamics on a 60 s recording, against identify_payload."""
    robot = load_description('ur5e')
    run = simulate(robot, fourier_reference(robot, 9), 60.0, drives(2.0),
                   position_noise=2e-6, effort_noise=EFFORT_NOISE)
    bag = write_effort_bag(folder / 'bag_timing', robot, run.stamps_ns, run.q, run.effort,
                           velocity=run.qd)
    times: dict[str, list[float]] = {'identify_dynamics': [], 'identify_payload': [],
                                     'links': [], 'payload': []}
    for _ in range(3):  # interleaved
        started = time.perf_counter()
        identify_dynamics(bag, description='ur5e', progress=False)
        times['identify_dynamics'].append(time.perf_counter() - started)
        started = time.perf_counter()
        identify(bag, description='ur5e', progress=False)
        times['identify_payload'].append(time.perf_counter() - started)
        started = time.perf_counter()
        identify_dynamics(bag, description='ur5e', progress=False, links=True)
        times['links'].append(time.perf_counter() - started)
        started = time.perf_counter()
        identify_dynamics(bag, description='ur5e', progress=False, payload=True)
        times['payload'].append(time.perf_counter() - started)
    dynamics, payload, links, with_payload = (float(np.median(times[k])) for k in times)
    return (f'60 s at 500 Hz (30 001 samples): identify_dynamics {dynamics:.2f} s, '
            f'identify_payload {payload:.2f} s on the same bag (median of 3, interleaved): '
            f'ratio {dynamics / payload:.2f}; identify_dynamics --links {links:.2f} s '
            f'(ratio {links / payload:.2f} to identify_payload); identify_dynamics --payload '
            f'{with_payload:.2f} s (ratio {with_payload / payload:.2f})')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true', help='the target rows only')
    parser.add_argument('--only', choices=('payload',), default=None,
                        help='only the payload rows and the timing')
    parser.add_argument('--out', type=Path, default=None, help='write the tables here too')
    args = parser.parse_args()
    rows = []
    cases = [(2.0, 2e-6, 60.0, 1, 'torque'), (2.0, 2e-6, 60.0, 1, 'current')]
    if args.only == 'payload':
        cases = []
    elif not args.quick:
        cases += [(0.5, 2e-6, 60.0, 1, 'torque'), (2.0, 2e-5, 60.0, 1, 'torque'),
                  (2.0, 2e-6, 15.0, 1, 'torque'), (2.0, 2e-6, 30.0, 1, 'torque'),
                  (2.0, 2e-6, 60.0, 1, 'torque', False), (2.0, 2e-5, 60.0, 1, 'torque', False)]
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        for spec in cases:
            rows.append(case(folder, *spec))
            print(rows[-1], file=sys.stderr)
        payload_rows = [payload_case(folder, report) for report in ('torque', 'current')]
        payload_rows += [payload_with_drives_case(folder, report)
                         for report in ('torque', 'current')]
        print(payload_rows, file=sys.stderr)
        mock = mock_hardware()
        speed = timing(folder)
    header = ('| efforts | Fc [N m] | sigma_q [rad] | velocities | length [s] | undetermined | '
              'drive rms, '
              'worst joint [N m] | free |F| rms / peak [N] | 20 N contact rms err [N] | '
              'rigid only: drive rms [N m] | rigid only: free rms / peak [N] | rigid only: '
              'contact rms err [N] |')
    lines = [header, '|' + ' --- |' * 12]
    for r in rows:
        lines.append(
            f"| {r['report']} | {r['Fc']:g} | {r['sigma_q']:g} | {r['velocity']} | "
            f"{r['length']:g} | "
            f"{r['undetermined']} | {r['identified drive rms']:.3f} | "
            f"{r['identified free rms']:.2f} / {r['identified free peak']:.2f} | "
            f"{r['identified contact rms']:.2f} | {r['rigid drive rms']:.2f} | "
            f"{r['rigid free rms']:.1f} / {r['rigid free peak']:.1f} | "
            f"{r['rigid contact rms']:.1f} |")
    lines += ['', '| efforts | payload mass err [%] | payload COM err [mm] | rigid only: mass '
              'err [%] | rigid only: COM err [mm] |', '|' + ' --- |' * 5]
    for r in payload_rows:
        lines.append(f"| {r['report']} | {r['identified mass %']:.2f} | "
                     f"{r['identified com mm']:.2f} | {r['rigid mass %']:.2f} | "
                     f"{r['rigid com mm']:.2f} |")
    lines += [''] + [f"{r['report']}: inertia {r['inertia']}" for r in payload_rows
                     if 'inertia' in r]
    text = '\n'.join(lines + ['', f'mock hardware: {mock}', '', f'speed: {speed}']) + '\n'
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
