"""
Payload identification accuracy against effort noise, pose count and motion length.

Synthetic recordings of the bundled ur5e with the test payload (``test/payload_recordings.TOOL``:
1.7 kg, COM (15, -25, 70) mm, a full inertia tensor): efforts by Pinocchio's RNEA with the
payload as a body of its own, plus Gaussian noise of standard deviation ``sigma`` on every joint.

- Static poses (mass and COM): ``propose_payload_poses``' choice of K poses, each reached by a
  rest-to-rest quintic and held 2 s, sampled at 100 Hz. One recording per (K, sigma) goes through
  the whole tool (rosbag2 file written by rosbags, read, differentiated, fitted: ``bag``
  columns); then ``DRAWS`` noise draws on the same motion through the fit alone give the RMS
  error and the mean reported standard error.
- Exciting motion (all 10 parameters): two sines per joint, ``--fit all``, for several lengths.

    python bench/identification_accuracy.py [--quick] [--out docs/identification_accuracy.md]

Prints a Markdown table (and writes it with ``--out``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from manip_kinematics.method.identification import Fit, fit_payload, NormalEquations  # noqa: E402
from manip_kinematics.method.payload_poses import order_poses, propose_static_poses  # noqa: E402
from manip_kinematics.method.payload_regressor import effort_rows  # noqa: E402
from manip_kinematics.model.description import load_description  # noqa: E402
from manip_kinematics.tools.identify_payload import identify  # noqa: E402
from manip_kinematics.tools.propose_payload_poses import (  # noqa: E402
    parse_limits,
    trajectory_yaml,
)
import numpy as np  # noqa: E402
from support.payload_recordings import (  # noqa: E402
    pinocchio_efforts,
    sine_motion,
    TOOL,
    trajectory_motion,
    write_effort_bag,
)

RATE_HZ = 100.0
HOLD_S = 2.0
LIMITS = ['shoulder_lift_joint=-2.5:-0.5', 'elbow_joint=-2.5:2.5', 'wrist_2_joint=0.3:2.8']
POSE_COUNTS = (4, 6, 8, 12, 16)
NOISES = (0.01, 0.05, 0.2)
MOTION_SECONDS = (10.0, 30.0, 60.0)
DRAWS = 20


def _inertia_terms(inertia: np.ndarray) -> np.ndarray:
    return np.array(
        [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    )


def _row(*cells: object) -> str:
    return '| ' + ' | '.join(str(c) for c in cells) + ' |'


def _rms(values: list[float] | list[np.ndarray]) -> float:
    """RMS over draws (and vector components)."""
    return float(np.sqrt(np.mean(np.square(values))))


def static_rows(count: int, quick: bool) -> list[str]:
    robot = load_description('ur5e')
    lower, upper = parse_limits(robot, LIMITS)
    out = []
    for k in POSE_COUNTS[:3] if quick else POSE_COUNTS:
        chosen = propose_static_poses(robot, k, lower, upper, seed=k, candidates=600)
        with tempfile.TemporaryDirectory() as scratch:
            path = Path(scratch) / 'poses.yaml'
            path.write_text(
                trajectory_yaml(robot, order_poses(chosen.poses), HOLD_S, 1.0, 2.0, []),
                encoding='utf-8',
            )
            stamps, q, qd, qdd = trajectory_motion(robot, path, RATE_HZ)
            exact = pinocchio_efforts(robot, TOOL, q, qd, qdd)
            rows = effort_rows(robot, q, qd, qdd)
            for sigma in NOISES[:2] if quick else NOISES:
                rng = np.random.default_rng(1000 + k)
                bag = write_effort_bag(
                    Path(scratch) / f'bag_{sigma}',
                    robot,
                    stamps,
                    q,
                    exact + rng.normal(0.0, sigma, exact.shape),
                    qd,
                )
                tool_fit = identify(bag, description='ur5e', progress=False).fit
                mass_errors, com_errors, mass_se, com_se, held_errors = [], [], [], [], []
                fitted_inertia = 0
                for _ in range(count):
                    equations = NormalEquations(robot.dof)
                    equations.add(
                        rows.regressor,
                        exact + rng.normal(0.0, sigma, exact.shape) - rows.model_effort,
                    )
                    fit = fit_payload(equations, Fit.AUTO)
                    held = fit_payload(equations, Fit.MASS_COM)
                    assert fit.payload is not None and held.payload is not None
                    fitted_inertia += fit.inertia_se is not None
                    mass_errors.append(fit.payload.mass - TOOL.mass)
                    com_errors.append(fit.payload.com - TOOL.com)
                    mass_se.append(fit.mass_se)
                    com_se.append(fit.com_se)
                    held_errors.append(held.payload.com - TOOL.com)
                assert tool_fit.payload is not None
                out.append(
                    _row(
                        k,
                        f'{len(stamps) / RATE_HZ:.0f}',
                        f'{sigma:g}',
                        f'{chosen.min_singular_value:.2f}',
                        f'{_rms(mass_errors) * 1e3:.2f}',
                        f'{np.mean(mass_se) * 1e3:.2f}',
                        f'{_rms(com_errors) * 1e3:.3f}',
                        f'{np.mean(com_se) * 1e3:.3f}',
                        f'{_rms(held_errors) * 1e3:.3f}',
                        f'{(tool_fit.payload.mass - TOOL.mass) * 1e3:+.2f}',
                        f'{np.abs(tool_fit.payload.com - TOOL.com).max() * 1e3:.3f}',
                        f'{fitted_inertia}/{count}',
                    )
                )
    return out


def motion_rows(count: int, quick: bool) -> list[str]:
    robot = load_description('ur5e')
    truth = _inertia_terms(TOOL.inertia)
    out = []
    for seconds in MOTION_SECONDS[:2] if quick else MOTION_SECONDS:
        _, q, qd, qdd = sine_motion(robot, seconds, RATE_HZ, seed=7, amplitude=1.6, frequency=0.5)
        exact = pinocchio_efforts(robot, TOOL, q, qd, qdd)
        rows = effort_rows(robot, q, qd, qdd)
        for sigma in NOISES[:2] if quick else NOISES:
            rng = np.random.default_rng(2000)
            errors, ses, mass_errors = [], [], []
            for _ in range(count):
                equations = NormalEquations(robot.dof)
                equations.add(
                    rows.regressor, exact + rng.normal(0.0, sigma, exact.shape) - rows.model_effort
                )
                fit = fit_payload(equations, Fit.ALL)
                assert fit.payload is not None and fit.inertia_se is not None
                errors.append(_inertia_terms(fit.payload.inertia) - truth)
                ses.append(fit.inertia_se)
                mass_errors.append(fit.payload.mass - TOOL.mass)
            worst = np.sqrt(np.mean(np.square(errors), axis=0)).max()
            out.append(
                _row(
                    f'{seconds:.0f}',
                    f'{sigma:g}',
                    f'{_rms(mass_errors) * 1e3:.2f}',
                    f'{_rms(errors) * 1e6:.0f}',
                    f'{np.mean(ses) * 1e6:.0f}',
                    f'{worst * 1e6:.0f}',
                )
            )
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='fewer cases and draws')
    parser.add_argument('--out', type=Path, default=None, help='also write the tables here')
    args = parser.parse_args()
    draws = 5 if args.quick else DRAWS
    start = time.monotonic()
    lines = [
        f'Static poses, ur5e, mass and COM (`--fit auto`, the default), {draws} noise draws per '
        'row: RMS error and mean reported standard error (COM: per component); `held`: '
        '`--fit mass-com` with the inertia held at zero (biased by the moves between poses); '
        '`bag`: one recording through the whole tool.',
        '',
        _row(
            'poses',
            'length [s]',
            'sigma [N m]',
            's_min',
            'mass RMS err [g]',
            'mass SE [g]',
            'COM RMS err [mm]',
            'COM SE [mm]',
            'held: COM RMS err [mm]',
            'bag: mass err [g]',
            'bag: COM max err [mm]',
            'inertia kept as fitted',
        ),
        _row(*['---'] * 12),
        *static_rows(draws, args.quick),
        '',
        f'Exciting motion, ur5e, all 10 parameters (`--fit all`), {draws} noise draws per row; '
        'inertia about the COM, RMS over the 6 terms and the worst term.',
        '',
        '| length [s] | sigma [N m] | mass RMS err [g] | inertia RMS err [1e-6 kg m^2] | '
        'inertia SE [1e-6 kg m^2] | worst term RMS err [1e-6 kg m^2] |',
        '|---|---|---|---|---|---|',
        *motion_rows(draws, args.quick),
    ]
    text = '\n'.join(lines) + '\n'
    print(text)
    print(f'({time.monotonic() - start:.0f} s)', file=sys.stderr)
    if args.out is not None:
        args.out.write_text(text, encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
