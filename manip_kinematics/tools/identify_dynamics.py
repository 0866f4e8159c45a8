"""
``identify_dynamics``: each joint's drive (friction, offset, armature, torque constant) from a bag.

    identify_dynamics BAG -o OUT.yaml --description D [--topic T] [--effort-meaning M]
                      [--held-out F] [--differentiator savgol|central] [--window N] [--order P]
                      [--max-samples N] [--quiet] [--force]

The recording is of excitation motion with measured efforts. The samples are read and
differentiated as ``identify_payload`` and ``process_bag`` do (the live node's rules; measured
velocities where finite). The rigid-body efforts ``tau_rb`` of the description (its links and
payload, :func:`~manip_kinematics.method.outputs.compute_outputs`) are held, and the drive model
(:mod:`manip_kinematics.method.drive`) is linear in its parameters, joint by joint:

    torque (N m):   e_j - tau_rb,j = Fc tanh(qd_j/eps) + Fv qd_j + tau_0 + I_a qdd_j
    current (A):    e_j = (tau_rb,j + Fc tanh(qd_j/eps) + Fv qd_j + tau_0 + I_a qdd_j) / c_j,
                    c_j = sign_j k_t,j G_j

so each joint is a linear least-squares fit of 4 parameters (torque) or 5 (current: ``beta =
(1/c, Fc/c, Fv/c, tau_0/c, I_a/c)``, the error in the measured current; then ``c = 1/beta_0``,
the others ``beta_k / beta_0``, their standard errors by the delta method). ``eps`` is held at
the description's ``coulomb_smoothing``; a current offset ``i0`` is not separable from
``tau_0`` and is folded into it (``tau_0 + c i0``). The torque constant is determined only
where the rigid body loads the joint: a joint whose ``tau_rb`` is small next to the noise (a
last wrist joint without a tool) gets a relative standard error of ``c`` above
:data:`SCALE_RELATIVE_ERROR`, and then none of its parameters is determined (they are all
divided by ``c``). The first ``1 - held_out`` of the samples are fitted; the rest predict, and
the report gives the prediction error there (N m; for currents times ``|c|``).

For each joint the report gives every parameter with its standard error (``sigma^2 (X^T
X)^-1``, ``sigma^2`` the residual variance), the condition number of the columns scaled to unit
RMS, and the parameters the recording **cannot determine** (a scaled singular value below
:data:`UNDETERMINED` of the largest: a joint that does not move, never reverses, or never
accelerates), or whose standard error is above :data:`MAX_STANDARD_ERROR`. Those are not
written: the description's values stay and the report names them.
A negative friction or armature is written as 0 and said so.

OUT is D with each joint's ``drive:`` block replaced by what was identified, and the report as
comments: a description the node (``description:=OUT``) and every tool (``--description OUT``)
accept. The links' inertial parameters are not identified (docs/drives.md).
"""

from __future__ import annotations

import argparse
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
import sys
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import Problem
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.bounded_input import DESCRIPTION_BYTES, load_yaml, read_bounded
from manip_kinematics.model.description import (
    bundled_descriptions,
    DRIVE_KEYS,
    EffortMeaning,
    JointDrive,
    load_description,
    load_description_text,
)
from manip_kinematics.tools.bag.common import absolute_topic, BagError, ReadStats
from manip_kinematics.tools.bag.reader import JointStateBag
from manip_kinematics.tools.common import option_problem, Progress, run_tool, ToolError
from manip_kinematics.tools.external_estimate import (
    add_effort_meaning_argument,
    effort_meaning_option,
)
from manip_kinematics.tools.identify_payload import check_output_file, write_file_atomic
from manip_kinematics.tools.process_bag import (
    DEFAULT_METHOD,
    DEFAULT_ORDER,
    DEFAULT_TOPIC,
    DEFAULT_WINDOW,
    differentiate_chunks,
    Differentiator,
)
import numpy as np
import yaml

DEFAULT_CHUNK = 5_000
"""Samples per processing chunk."""
DEFAULT_MAX_SAMPLES = 2_000_000
"""Most messages read (about 1 hour at 500 Hz)."""
DEFAULT_HELD_OUT = 0.25
"""Share of the recording, at its end, kept out of the fit to measure the prediction error."""
UNDETERMINED = 1e-3
"""A scaled singular value below this times the largest marks its parameters undetermined."""
MAX_STANDARD_ERROR = {'coulomb': 0.1, 'viscous': 0.1, 'offset': 0.1, 'armature': 0.01}
"""A parameter with a larger standard error is not determined (N m or N, N m s/rad or N s/m,
kg m^2 or kg): a column that only noise excites (a joint held still: its accelerations are
differentiated encoder noise) is well conditioned but carries no information."""
SCALE_RELATIVE_ERROR = 0.05
"""A torque constant with a larger relative standard error is not determined."""
PARTICIPATION = 0.3
"""A parameter takes part in an undetermined direction when its share of it is above this."""
TORQUE_PARAMETERS = ('coulomb', 'viscous', 'offset', 'armature')
CURRENT_PARAMETERS = ('scale', 'coulomb', 'viscous', 'offset', 'armature')


@dataclass
class _Joint:
    """The normal equations of one joint, and its held-out rows."""

    parameters: tuple[str, ...]
    xtx: FloatArray
    xty: FloatArray
    yty: float = 0.0
    count: int = 0
    held_x: list[FloatArray] = field(default_factory=list)
    held_y: list[FloatArray] = field(default_factory=list)

    @staticmethod
    def empty(parameters: tuple[str, ...]) -> _Joint:
        p = len(parameters)
        return _Joint(parameters, np.zeros((p, p)), np.zeros(p))

    def add(self, x: FloatArray, y: FloatArray) -> None:
        self.xtx += x.T @ x
        self.xty += x.T @ y
        self.yty += float(y @ y)
        self.count += int(y.shape[0])


@dataclass(frozen=True)
class JointFit:
    """
    One joint's identified drive.

    ``values`` and ``errors`` (standard errors) by parameter name (``scale``: ``sign k_t G``,
    N m/A), ``undetermined`` the names the recording cannot determine, ``clipped`` those fitted
    negative and written as 0; ``condition`` of the scaled columns; ``rms_fit`` and
    ``rms_held_out`` the effort error (N m or N) on the fitted and the held-out samples.
    """

    name: str
    values: dict[str, float]
    errors: dict[str, float]
    undetermined: tuple[str, ...]
    clipped: tuple[str, ...]
    condition: float
    rms_fit: float
    rms_held_out: float
    samples: int
    held_out: int


@dataclass(frozen=True)
class DynamicsIdentification:
    """Every joint's fit and how it was made (for the report)."""

    joints: tuple[JointFit, ...]
    meaning: EffortMeaning
    stats: ReadStats
    settings: dict[str, Any]


def _columns(drives: DriveModel, j: int, effort: FloatArray, qd: FloatArray,
             qdd: FloatArray, tau_rb: FloatArray, current: bool) -> tuple[FloatArray, FloatArray]:
    """Return joint ``j``'s regressor ``X`` and target ``y`` (module doc)."""
    y_drive = drives.regressor(qd, qdd)[:, j, :]  # tanh, qd, 1, qdd
    if current:
        return np.column_stack([tau_rb[:, j], y_drive]), effort[:, j]
    return y_drive, effort[:, j] - tau_rb[:, j]


def _solve(joint: _Joint) -> tuple[FloatArray, FloatArray, list[int], float, float]:
    """
    Return the fit of one joint's normal equations.

    ``(theta, covariance, undetermined indices, condition, rms residual)``: least squares in
    columns scaled to unit RMS, the undetermined directions left out (minimum norm).
    """
    n = max(joint.count, 1)
    rms = np.sqrt(np.maximum(np.diag(joint.xtx) / n, 0.0))
    usable = rms > 0.0
    scale = np.where(usable, rms, 1.0)
    a = joint.xtx / np.outer(scale, scale) / n
    b = joint.xty / scale / n
    values, vectors = np.linalg.eigh(a)
    singular = np.sqrt(np.maximum(values, 0.0))
    largest = float(singular.max()) if singular.size else 0.0
    kept = singular > UNDETERMINED * largest
    undetermined = set(np.flatnonzero(~usable).tolist())
    for k in np.flatnonzero(~kept):
        undetermined.update(np.flatnonzero(vectors[:, k] ** 2 > PARTICIPATION).tolist())
    inverse = (vectors[:, kept] / values[kept]) @ vectors[:, kept].T
    theta_scaled = inverse @ b
    theta = theta_scaled / scale
    rss = max(joint.yty - 2 * float(theta @ joint.xty) + float(theta @ joint.xtx @ theta), 0.0)
    dof = max(joint.count - int(kept.sum()), 1)
    sigma2 = rss / dof
    covariance = sigma2 * inverse / n / np.outer(scale, scale)
    condition = float(largest / singular[kept].min()) if kept.any() else float('inf')
    return theta, covariance, sorted(undetermined), condition, float(np.sqrt(rss / n))


def _torque_units(beta: FloatArray, covariance: FloatArray,
                  undetermined: list[int]) -> tuple[FloatArray, FloatArray, list[int]]:
    """
    Return a current fit's ``(c, Fc, Fv, tau_0, I_a)``, their standard errors, undetermined.

    From ``beta = (1/c, Fc/c, ...)``: ``c = 1/beta_0``, ``theta_k = beta_k / beta_0``; by the
    delta method ``var(theta_k) = (var_k - 2 theta_k cov_k0 + theta_k^2 var_0) / beta_0^2`` and
    ``se(c) = se(beta_0) / beta_0^2``.
    """
    b0 = float(beta[0])
    if b0 == 0.0 or 0 in undetermined:
        return np.full(beta.shape, np.nan), np.full(beta.shape, np.inf), list(range(beta.size))
    theta = beta / b0
    theta[0] = 1.0 / b0
    errors = np.empty_like(beta)
    errors[0] = np.sqrt(max(covariance[0, 0], 0.0)) / b0 ** 2
    for k in range(1, beta.size):
        variance = (covariance[k, k] - 2 * theta[k] * covariance[k, 0]
                    + theta[k] ** 2 * covariance[0, 0]) / b0 ** 2
        errors[k] = np.sqrt(max(variance, 0.0))
    if errors[0] > SCALE_RELATIVE_ERROR * abs(theta[0]):
        return theta, np.full(beta.shape, np.inf), list(range(beta.size))
    return theta, errors, undetermined


def identify_dynamics(
    bag: Path | str,
    *,
    description: str,
    topic: str = DEFAULT_TOPIC,
    effort_meaning: EffortMeaning | None = None,
    held_out: float = DEFAULT_HELD_OUT,
    differentiator: Differentiator = Differentiator(DEFAULT_METHOD, DEFAULT_WINDOW, DEFAULT_ORDER),
    chunk: int = DEFAULT_CHUNK,
    max_samples: int = DEFAULT_MAX_SAMPLES,
    progress: bool = True,
) -> DynamicsIdentification:
    """
    Read the bag, fit every joint's drive, predict the held-out part (module doc).

    >>> result = identify_dynamics('excitation_bag', description='ur5e')  # doctest: +SKIP
    >>> [j.values['coulomb'] for j in result.joints]  # doctest: +SKIP
    [2.01, 1.98, 2.02, 1.99, 2.0, 2.01]
    """
    problems = differentiator.problems()
    if chunk < 1:
        problems.append(Problem('chunk', f'must be >= 1, got {chunk}'))
    if not 0.0 < held_out < 1.0:
        problems.append(Problem('held_out', f'must be in (0, 1), got {held_out}'))
    if problems:
        raise ToolError('; '.join(map(option_problem, problems)))
    robot = load_description(description)
    drives = DriveModel.from_robot(robot).with_meaning(effort_meaning)
    meanings = set(drives.meaning)
    if len(meanings) != 1 or meanings & {EffortMeaning.NONE, EffortMeaning.GRAVITY_COMPENSATED}:
        raise ToolError('identify_dynamics needs every effort to be a torque or every one a '
                        f"current (--effort-meaning); got {', '.join(m.value for m in meanings)}")
    meaning = meanings.pop()
    current = meaning is EffortMeaning.CURRENT
    names = CURRENT_PARAMETERS if current else TORQUE_PARAMETERS
    joints = [_Joint.empty(names) for _ in range(robot.dof)]
    bag = Path(bag)
    with JointStateBag(bag, topic, robot.joint_names, description, efforts=True) as source:
        if source.message_count > max_samples:
            raise ToolError(f'topic {source.topic} has {source.message_count} messages, more '
                            f'than --max-samples {max_samples}; raise --max-samples')
        boundary = int(round(source.message_count * (1.0 - held_out)))
        bar = Progress('identify_dynamics', source.message_count, progress)
        efforts: deque[FloatArray] = deque()
        pending = np.zeros((0, robot.dof))
        first_ns: list[int] = []
        seen = 0
        try:
            for part in differentiate_chunks(source.effort_chunks(chunk, efforts), differentiator,
                                             first_ns):
                count = len(part.samples)
                while pending.shape[0] < count:
                    pending = np.concatenate([pending, efforts.popleft()])
                measured, pending = pending[:count], pending[count:]
                q = part.samples.position
                tau_rb = compute_outputs(robot, q, part.qd, part.qdd).reactions.effort
                if not (np.isfinite(tau_rb).all() and np.isfinite(measured).all()):
                    raise ToolError(f'non-finite values near t = {part.t[0]:.6f} s')
                fitted = np.arange(seen, seen + count) < boundary
                for j, joint in enumerate(joints):
                    x, y = _columns(drives, j, measured, part.qd, part.qdd, tau_rb, current)
                    joint.add(x[fitted], y[fitted])
                    if (~fitted).any():
                        joint.held_x.append(x[~fitted])
                        joint.held_y.append(y[~fitted])
                seen += count
                bar.advance(count)
        finally:
            bar.close()
        stats = source.stats
    if joints[0].count < 2 * len(names):
        raise BagError(f'topic {absolute_topic(topic)} in bag {str(bag)!r} has '
                       f'{joints[0].count} usable samples before the held-out part; too few '
                       f'to fit {len(names)} parameters per joint ({dict(stats.skipped)})')
    fits = []
    for name, joint in zip(robot.joint_names, joints):
        beta, covariance, undetermined, condition, rms = _solve(joint)
        held = 0.0
        count = 0
        if joint.held_x:
            x, y = np.concatenate(joint.held_x), np.concatenate(joint.held_y)
            held, count = float(np.sqrt(np.mean((x @ beta - y) ** 2))), int(y.shape[0])
        if current:
            theta, errors, undetermined = _torque_units(beta, covariance, undetermined)
            to_torque = float('nan') if 0 in undetermined else abs(float(theta[0]))
            rms, held = rms * to_torque, held * to_torque
        else:
            theta, errors = beta, np.sqrt(np.maximum(np.diag(covariance), 0.0))
        undetermined = sorted(set(undetermined) | {
            k for k, name in enumerate(names)
            if name in MAX_STANDARD_ERROR and errors[k] > MAX_STANDARD_ERROR[name]})
        errors = np.where(np.isin(np.arange(theta.size), undetermined), np.inf, errors)
        values = dict(zip(names, (float(v) for v in theta)))
        clipped = tuple(k for k in ('coulomb', 'viscous', 'armature')
                        if values[k] < 0.0 and names.index(k) not in undetermined)
        fits.append(JointFit(name, values, dict(zip(names, (float(e) for e in errors))),
                             tuple(names[i] for i in undetermined), clipped, condition, rms,
                             held, joint.count, count))
    settings = {'bag': str(bag), 'topic': absolute_topic(topic), 'description': description,
                'differentiator': differentiator.method,
                'velocity source': stats.velocity_source, 'held out': held_out,
                'coulomb smoothing': ', '.join(f'{v:g}' for v in sorted(set(drives.smoothing)))}
    return DynamicsIdentification(tuple(fits), meaning, stats, settings)


# --- output -------------------------------------------------------------------------------------


def identified_drive(fit: JointFit, drive: JointDrive, meaning: EffortMeaning) -> JointDrive:
    """
    Return ``drive`` with what ``fit`` determined (undetermined terms kept).

    A current whose torque constant neither the fit nor ``drive`` gives is written as effort
    meaning ``none``: it cannot become a torque.
    """
    values: dict[str, Any] = {}
    for key in ('coulomb', 'viscous', 'offset', 'armature'):
        if key not in fit.undetermined:
            values[key] = 0.0 if key in fit.clipped else fit.values[key]
    if meaning is EffortMeaning.CURRENT:
        values['effort_meaning'] = meaning
        values['current_offset'] = 0.0  # folded into the offset (module doc)
        if 'scale' not in fit.undetermined:
            scale = fit.values['scale']
            values['sign'] = 1.0 if scale >= 0.0 else -1.0
            values['torque_constant'] = abs(scale) / drive.gear_ratio
        elif drive.torque_constant is None:  # no torque constant at all: not a torque
            values['effort_meaning'] = EffortMeaning.NONE
    base = {k: getattr(drive, k) for k in JointDrive.__dataclass_fields__}
    base.update(values)
    return JointDrive(**base)


def report_lines(result: DynamicsIdentification) -> list[str]:
    """Return the report, one line each (printed, and the comments of OUT)."""
    s = result.settings
    lines = [f"identify_dynamics: {s['bag']} ({s['topic']}, description {s['description']}); "
             f"efforts: {result.meaning.value}; velocities: {s['velocity source']}; "
             f"coulomb smoothing {s['coulomb smoothing']} (held); held out: the last "
             f"{s['held out']:.0%}"]
    skipped = {k: v for k, v in result.stats.skipped.items() if v}
    if skipped:
        lines.append(f'skipped: {skipped}')
    for fit in result.joints:
        terms = ', '.join(
            f'{k} {fit.values[k]:.5g} +- {fit.errors[k]:.2g}' for k in fit.values
            if k not in fit.undetermined)
        lines.append(f'{fit.name}: {terms}; condition {fit.condition:.3g}; rms error fit '
                     f'{fit.rms_fit:.3g}, held out {fit.rms_held_out:.3g} '
                     f'({fit.samples} + {fit.held_out} samples)')
        if fit.undetermined:
            lines.append(f'  {fit.name}: NOT DETERMINED by this recording (kept from the '
                         f"description): {', '.join(fit.undetermined)}")
        if 'scale' in fit.undetermined:
            lines.append(f'  {fit.name}: the torque constant needs a rigid-body load on the '
                         'joint (a tool, more acceleration); without one in the description '
                         'its effort meaning is written as none')
        if fit.clipped:
            lines.append(f"  {fit.name}: fitted negative, written as 0: {', '.join(fit.clipped)}")
    return lines


def description_yaml(description: str, result: DynamicsIdentification) -> str:
    """Return the description ``description`` with the identified drives, the report on top."""
    path = bundled_descriptions().get(description, Path(description).expanduser())
    tree = load_yaml(read_bounded(path, DESCRIPTION_BYTES, 'description file'), str(path))
    robot = load_description(description)
    for joint, data, fit in zip(robot.joints, tree['joints'], result.joints):
        drive = identified_drive(fit, joint.drive, result.meaning)
        # every key written, so that no robot-level drive: block fills one in
        block: dict[str, Any] = {key: float(getattr(drive, key)) for key in DRIVE_KEYS
                                 if getattr(drive, key) is not None}
        block['sign'] = int(drive.sign)
        block['effort_meaning'] = drive.effort_meaning.value
        data['drive'] = block
    text: str = '\n'.join(f'# {line}' for line in report_lines(result)) + '\n'
    text += str(yaml.safe_dump(tree, sort_keys=False, width=99))
    load_description_text(text, 'the identified description')  # it must load as it is
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='identify_dynamics',
        description="Identify each joint's drive (Coulomb and viscous friction, effort offset, "
                    'armature and, for currents, the torque constant) from a rosbag2 of '
                    'sensor_msgs/JointState with efforts, by linear least squares on the '
                    "description's rigid-body efforts. Writes the description with the "
                    'identified drive: blocks (docs/drives.md).')
    parser.add_argument('bag', type=Path, help='input rosbag2 directory')
    parser.add_argument('-o', '--output', type=Path, required=True,
                        help='description YAML file to write')
    parser.add_argument('--description', required=True,
                        help='bundled description name or YAML path (the links held)')
    parser.add_argument('--topic', default=DEFAULT_TOPIC,
                        help=f'JointState topic (default {DEFAULT_TOPIC})')
    add_effort_meaning_argument(parser)
    parser.add_argument('--held-out', type=float, default=DEFAULT_HELD_OUT,
                        help='share of the recording, at its end, used only to measure the '
                             f'prediction error (default {DEFAULT_HELD_OUT})')
    parser.add_argument('--differentiator', choices=('savgol', 'central', 'kalman'),
                        default=DEFAULT_METHOD, help='non-causal derivative estimator')
    parser.add_argument('--window', type=int, default=DEFAULT_WINDOW,
                        help=f'savgol window, odd (default {DEFAULT_WINDOW})')
    parser.add_argument('--order', type=int, default=DEFAULT_ORDER,
                        help=f'savgol polynomial order (default {DEFAULT_ORDER})')
    parser.add_argument('--max-samples', type=int, default=DEFAULT_MAX_SAMPLES,
                        help=f'refuse bags with more messages (default {DEFAULT_MAX_SAMPLES})')
    parser.add_argument('--quiet', action='store_true', help='no progress bar, no report')
    parser.add_argument('--force', action='store_true', help='replace an existing output file')
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    protected = [args.bag] + ([Path(args.description)] if Path(args.description).exists() else [])
    check_output_file(args.output, args.force, protected)
    result = identify_dynamics(
        args.bag, description=args.description, topic=args.topic,
        effort_meaning=effort_meaning_option(args.effort_meaning), held_out=args.held_out,
        differentiator=Differentiator(args.differentiator, args.window, args.order),
        max_samples=args.max_samples, progress=not args.quiet)
    text = description_yaml(args.description, result)
    if not args.quiet:
        print('\n'.join(report_lines(result)))
    write_file_atomic(args.output, text)
    if not args.quiet:
        print(f'identify_dynamics: wrote {args.output}', file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('identify_dynamics', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
