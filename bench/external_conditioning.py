"""
The external wrench in free motion and in contact near ill-conditioned poses (issue 21).

The evaluation trajectory of ``bench/drive_accuracy.py`` (the bundled ur5e simulated by
``test/support/drive_sim.py``, 500 Hz, Coulomb 2 N m, viscous 1 N m s/rad, armature 0.05 kg m^2,
offset 0.2 N m, position noise 2e-6 rad, effort noise 0.05 N m, measured velocities; 20 s, seed
101) is simulated twice, free and with 20 N down at M (ramped in over 0.5 s, the first second not
scored). The drive model is the simulator's own (the identification is measured by
``drive_accuracy.py``; here only the step from the effort residual to the wrench varies). Each
row estimates the wrench by :func:`estimate_external_wrench` with one setting of its damping and
reports |F| in free motion (rms, 99th percentile, peak), the contact's force error (rms, peak),
the share of samples damped, and the noise gain's median and maximum (the effort-noise-to-wrench
gain, ``WrenchEstimate.noise_gain``). The first row is the damping before issue 21's fix.

    python bench/external_conditioning.py [--seconds 20]
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from manip_kinematics.method.drive import DriveModel  # noqa: E402
from manip_kinematics.method.external import (  # noqa: E402
    chain_frames,
    estimate_external_wrench,
    gripper_jacobian,
    MAX_DAMPING,
    SINGULAR_THRESHOLD,
    to_base_axes,
)
from manip_kinematics.method.outputs import compute_outputs  # noqa: E402
from manip_kinematics.model.description import load_description  # noqa: E402
from manip_kinematics.tools.process_bag import Differentiator  # noqa: E402
import numpy as np  # noqa: E402
from support.drive_sim import Drives, fourier_reference, simulate  # noqa: E402

CONTACT = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0])
"""20 N down at M (base axes)."""
EFFORT_NOISE = 0.05
EDGE = 25
"""Samples dropped at each end (the differentiator's reach)."""
CONTACT_SETTLE = 500
"""Samples (1 s) dropped at the start of the contact run: the contact ramps in over 0.5 s."""
TRUTH = Drives(coulomb=2.0, viscous=1.0, armature=0.05, offset=0.2)
SETTINGS = [
    ('before issue 21: threshold 0.01, lambda_max 0.1', 1e-2, 1e-1),
    ('threshold 0.02, lambda_max 0.1', 2e-2, 1e-1),
    ('threshold 0.025, lambda_max 0.1', 2.5e-2, 1e-1),
    ('threshold 0.05, lambda_max 0.1', 5e-2, 1e-1),
    ('threshold 0.025, lambda_max 0.05', 2.5e-2, 5e-2),
    ('threshold 0.02, lambda_max 0.02', 2e-2, 2e-2),
    ('threshold 0.025, lambda_max 0.025', 2.5e-2, 2.5e-2),
    ('threshold 0.03, lambda_max 0.03', 3e-2, 3e-2),
    (f'the default: threshold {SINGULAR_THRESHOLD:g}, lambda_max {MAX_DAMPING:g}',
     SINGULAR_THRESHOLD, MAX_DAMPING),
]


def contact_ramp(t: float) -> np.ndarray:
    """Return the contact at time ``t``: ramped in over 0.5 s, then constant."""
    return CONTACT * min(t / 0.5, 1.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=20.0)
    args = parser.parse_args()
    robot = load_description('ur5e')
    model = DriveModel.from_robot(robot).with_values(
        coulomb=[2.0] * 6, viscous=[1.0] * 6, armature=[0.05] * 6, offset=[0.2] * 6,
        smoothing=[TRUTH.eps] * 6)
    reference = fourier_reference(robot, 101, amplitude=0.6, base_hz=0.13)
    runs = {}
    for contact in (False, True):
        run = simulate(robot, reference, args.seconds, TRUTH,
                       wrench=contact_ramp if contact else None,
                       position_noise=2e-6, effort_noise=EFFORT_NOISE, seed=2)
        t = (run.stamps_ns - run.stamps_ns[0]) * 1e-9
        qd, qdd = Differentiator('savgol', 15, 3).derivatives(t, run.q, run.qd)
        rigid = compute_outputs(robot, run.q, qd, qdd).reactions.effort
        frames = chain_frames(robot, run.q)
        runs[contact] = (frames, gripper_jacobian(robot, frames, in_gripper_axes=True),
                         run.effort - model.drive_effort(qd, qdd, rigid))
    print(f'{args.seconds:g} s at 500 Hz, effort noise {EFFORT_NOISE} N m\n')
    print('| damping | free |F| rms / p99 / peak [N] | contact error rms / peak [N] | damped '
          '| noise gain median / max [N/(N m)] |')
    print('| --- | --- | --- | --- | --- |')
    for label, threshold, max_damping in SETTINGS:
        cells = []
        for contact in (False, True):
            frames, jacobian, residual = runs[contact]
            fit = estimate_external_wrench(jacobian, residual, threshold, max_damping)
            force = to_base_axes(frames, fit.wrench)[:, :3]
            force = force[(CONTACT_SETTLE if contact else EDGE):-EDGE]
            if contact:
                miss = np.linalg.norm(force - CONTACT[:3], axis=1)
                cells.append(f'{np.sqrt(np.mean(miss ** 2)):.2f} / {miss.max():.2f}')
            else:
                size = np.linalg.norm(force, axis=1)
                cells.append(f'{np.sqrt(np.mean(size ** 2)):.2f} / '
                             f'{np.percentile(size, 99):.2f} / {size.max():.2f}')
                gain = fit.noise_gain[EDGE:-EDGE]
                cells.append(f'{100.0 * np.mean(fit.damping[EDGE:-EDGE] > 0):.1f} %')
                cells.append(f'{np.median(gain):.1f} / {gain.max():.1f}')
        free, damped, gains, contact_cell = cells
        print(f'| {label} | {free} | {contact_cell} | {damped} | {gains} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
