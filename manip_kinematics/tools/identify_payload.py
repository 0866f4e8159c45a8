"""
``identify_payload``: the payload's mass, centre of mass and inertia from a recording.

The recording is of JointState with measured efforts
(:mod:`manip_kinematics.method.identification`).

    identify_payload BAG -o PAYLOAD.yaml --description D [--params PARAMS.yaml] [--topic T]
                     [--fit auto|all|mass-com] [--differentiator savgol|central] [--window N]
                     [--order P] [--max-samples N] [--effort-meaning M]
                     [--kernel auto|numpy|compiled] [--quiet] [--force]

The samples are read by ``process_bag``'s reader (:class:`~manip_kinematics.tools.bag.
JointStateBag`, the live node's rules); each one with a finite effort for every joint of the
chain is used (a NaN effort, as ros2_control's joint_state_broadcaster fills an absent
interface, skips the sample, counted as ``no_effort``). ``qd`` and ``qdd`` come from the same
offline differentiator as ``process_bag`` (measured velocities where finite, joint by joint,
else differentiated positions). The
fit is linear least squares of ``tau_meas - tau_drive(no payload) = A pi``: the efforts as joint
torques (``--effort-meaning``, else the description's drives; docs/drives.md) minus the drive
efforts of the arm without payload (rigid body plus the description's friction, armature and
offset). The description's own payload is the prior that undetermined directions keep. The
payload-free efforts, the gripper's motion and the link frames of each chunk come from the
compiled kernel's batch path when it is built (``--kernel``, :class:`PayloadRows`), else from
numpy's; the report's first line says which ran.
Gravity-compensated efforts are refused: the driver subtracted a gravity torque that includes
whatever payload it was told of.

Writes ``PAYLOAD.yaml`` (the ``payload:`` block of a description, the report as comments) and
``PARAMS.yaml`` (default ``PAYLOAD.params.yaml``: the matching ``payload.*`` parameters for
``--params-file``). Neither may exist unless ``--force``, which replaces only those two files and
never the bag or the description. Nothing is written when the estimate is not a physical body,
or when the recording does not determine the mass; the report says why (exit 2).

A quantity that depends on a direction the recording does not determine (rank against
:data:`~manip_kinematics.method.identification.RANK_TOLERANCE`: the COM from one static pose, or
from several identical ones; the inertia from poses at rest) is *not written* to ``PARAMS.yaml``:
the node keeps its description's value for it, the value the fit kept. That file's comments and
the report name what was left out; in ``PAYLOAD.yaml`` such a line carries the comment
``# not determined by the recording: the description's value``.
"""

from __future__ import annotations

import argparse
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
import os
from pathlib import Path
import sys
import tempfile
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled.kernel import Kernel, make_computer
from manip_kinematics.errors import Problem
from manip_kinematics.method.identification import Fit, fit_payload, NormalEquations, PayloadFit
from manip_kinematics.method.payload_regressor import (
    effort_rows,
    effort_rows_of,
    EffortRows,
    PARAMETER_NAMES,
)
from manip_kinematics.model.description import EffortMeaning, load_description, RigidBody, Robot
from manip_kinematics.model.payload import inertia_terms
from manip_kinematics.tools.bag.common import absolute_topic, BagError, ReadStats
from manip_kinematics.tools.bag.reader import JointStateBag
from manip_kinematics.tools.common import option_problem, Progress, run_tool, ToolError
from manip_kinematics.tools.external_estimate import drive_model, effort_meaning_option
from manip_kinematics.tools.identify_options import (
    add_identify_arguments,
    differentiator_option,
    kernel_problems,
    protected_inputs,
)
from manip_kinematics.tools.process_bag import (
    DEFAULT_METHOD,
    DEFAULT_ORDER,
    DEFAULT_TOPIC,
    DEFAULT_WINDOW,
    differentiate_chunks,
    Differentiator,
)
import numpy as np
import numpy.typing as npt

DEFAULT_CHUNK = 5_000
"""Samples per processing chunk (bounded memory for any recording length)."""
DEFAULT_MAX_SAMPLES = 5_000_000
"""Most messages read (about 3 hours at 500 Hz); ``--max-samples`` raises it."""
PARAMS_SUFFIX = '.params.yaml'


@dataclass(frozen=True)
class PayloadRows:
    """
    The payload's effort rows of chunks on one batch path (``--kernel``).

    ``kernel``: the compiled kernel of the arm with a massless payload, whose
    ``outputs_and_frames`` gives the payload-free efforts, the gripper's motion and the link
    frames in one pass (:func:`~manip_kinematics.method.payload_regressor.effort_rows_of` of
    them); ``None``: numpy's :func:`~manip_kinematics.method.payload_regressor.effort_rows`.
    ``path``: ``"compiled"`` or ``"numpy"``.
    """

    robot: Robot
    path: str
    kernel: Kernel | None

    @staticmethod
    def of(robot: Robot, prefer: str) -> PayloadRows:
        """Return the rows on the path ``prefer`` (``auto``, ``numpy``, ``compiled``) picks."""
        computer = make_computer(robot, RigidBody.massless(), prefer=prefer)
        return PayloadRows(robot, computer.path, computer.kernel)

    def __call__(self, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> EffortRows:
        """Return the effort rows of the ``(N, n)`` samples."""
        if self.kernel is None:
            return effort_rows(self.robot, q, qd, qdd)
        outputs, frames = self.kernel.outputs_and_frames(q, qd, qdd)
        return effort_rows_of(self.robot, outputs, frames)


@dataclass(frozen=True)
class Identification:
    """The fit and how it was made (for the report)."""

    fit: PayloadFit
    stats: ReadStats
    settings: dict[str, Any]


def identify(
    bag: Path | str,
    *,
    description: str,
    topic: str = DEFAULT_TOPIC,
    fit: Fit = Fit.AUTO,
    differentiator: Differentiator = Differentiator(DEFAULT_METHOD, DEFAULT_WINDOW, DEFAULT_ORDER),
    chunk: int = DEFAULT_CHUNK,
    max_samples: int = DEFAULT_MAX_SAMPLES,
    progress: bool = True,
    effort_meaning: EffortMeaning | None = None,
    kernel: str = 'auto',
) -> Identification:
    """
    Read the bag, accumulate the normal equations chunk by chunk, fit (module doc).

    ``effort_meaning``: what the bag's efforts are (``None``: the description's). ``kernel``:
    the batch path of the effort rows (:class:`PayloadRows`): ``auto`` (the compiled kernel when
    it is built, else numpy's), ``compiled`` or ``numpy`` (the tests hold the two
    identifications equal); ``settings['batch path']`` says which ran.
    """
    problems = differentiator.problems() + (
        [Problem('chunk', f'must be >= 1, got {chunk}')] if chunk < 1 else []) + (
        [Problem('max_samples', f'must be >= 1, got {max_samples}')] if max_samples < 1 else []
    ) + kernel_problems(kernel)
    if problems:
        raise ToolError('; '.join(map(option_problem, problems)))
    robot = load_description(description)
    drives = drive_model(robot, effort_meaning)
    if drives.needs_gravity or not drives.reads_efforts:
        which = 'gravity_compensated' if drives.needs_gravity else 'none'
        raise ToolError(f'effort meaning {which}: the payload cannot be identified from these '
                        'efforts (give torques or currents)')
    payload_rows = PayloadRows.of(robot, kernel)
    bag = Path(bag)
    equations = NormalEquations(robot.dof)
    with JointStateBag(bag, topic, robot.joint_names, description, efforts=True) as source:
        if source.message_count > max_samples:
            raise ToolError(
                f'topic {source.topic} has {source.message_count} messages, '
                'more than --max-samples '
                f'{max_samples}; raise --max-samples to read them all'
            )
        bar = Progress('identify_payload', source.message_count, progress)
        efforts: deque[FloatArray] = deque()
        pending = np.zeros((0, robot.dof))
        first_ns: list[int] = []
        try:
            for part in differentiate_chunks(
                source.effort_chunks(chunk, efforts), differentiator, first_ns
            ):
                count = len(part.samples)
                while pending.shape[0] < count:
                    pending = np.concatenate([pending, efforts.popleft()])
                measured, pending = pending[:count], pending[count:]
                rows = payload_rows(part.samples.position, part.qd, part.qdd)
                residual = drives.joint_torque_from_effort(measured) - drives.drive_effort(
                    part.qd, part.qdd, rows.model_effort)
                if not (np.all(np.isfinite(rows.regressor)) and np.all(np.isfinite(residual))):
                    raise ToolError(
                        f'non-finite regressor near t = {part.t[0]:.6f} s (absurd input values?)'
                    )
                equations.add(rows.regressor, residual)
                bar.advance(count)
        finally:
            bar.close()
        stats = source.stats
    if equations.samples == 0:
        raise BagError(
            f'topic {absolute_topic(topic)} in bag {str(bag)!r} has no sample '
            'with finite efforts for '
            f'every joint ({dict(stats.skipped)})'
        )
    result = fit_payload(equations, fit, prior=robot.payload)
    settings = {
        'bag': str(bag),
        'topic': absolute_topic(topic),
        'description': description,
        'fit': fit.value,
        'differentiator': differentiator.method,
        'velocity source': stats.velocity_source,
        'effort meaning': ', '.join(sorted({m.value for m in drives.meaning})),
        'batch path': payload_rows.path,
    }
    return Identification(result, stats, settings)


# --- output -------------------------------------------------------------------------------------


def _number(value: float) -> str:
    return f'{value:.6g}' if value != 0.0 else '0.0'


def report_lines(result: Identification) -> list[str]:
    """Return the report, one line each (printed, and the comments of the payload file)."""
    fit, stats = result.fit, result.stats
    lines = [
        f'identify_payload: {fit.samples} samples of {stats.messages} messages '
        f"from {result.settings['bag']} "
        f"({result.settings['topic']}, description {result.settings['description']}); "
        f"batch path (payload rows): {result.settings['batch path']}"
    ]
    skipped = {k: v for k, v in stats.skipped.items() if v}
    if skipped or stats.zero_stamps:
        lines.append(f'skipped: {skipped}; zero stamps (bag time used): {stats.zero_stamps}')
    lines.append(
        f"fit: {fit.fit.value} ({', '.join(fit.notes)}); velocities: {stats.velocity_source}; "
        f"effort meaning: {result.settings['effort meaning']}"
    )
    lines.append(
        f'condition of the regressor (columns equilibrated): {fit.condition:.4g}; '
        f'singular values {np.array2string(fit.singular_values, precision=3)}'
    )
    if fit.undetermined:
        lines.append(
            "not determined by this recording (kept from the description's payload): "
            + '; '.join(fit.undetermined)
        )
    if fit.payload is not None:
        body = fit.payload
        lines.append(f'mass: {body.mass:.6g} kg +- {fit.mass_se:.3g}')
        lines.append(
            'com (gripper frame): '
            + ', '.join(
                f'{axis} {value:.6g} m +- {error:.3g}'
                for axis, value, error in zip('xyz', body.com, fit.com_se)
            )
        )
        terms = inertia_terms(body.inertia)
        if fit.inertia_se is None:
            lines.append(
                'inertia about the COM (kept): '
                + ', '.join(f'{k} {_number(v)}' for k, v in terms.items())
            )
        else:
            lines.append(
                'inertia about the COM (kg m^2): '
                + ', '.join(
                    f'{k} {_number(v)} +- {e:.3g}'
                    for (k, v), e in zip(terms.items(), fit.inertia_se)
                )
            )
    errors = fit.standard_errors
    lines.append(
        'parameters about M: '
        + ', '.join(
            f'{name} {value:.6g} +- {error:.3g}'
            for name, value, error in zip(PARAMETER_NAMES, fit.parameters, errors)
            if name in fit.fitted
        )
    )
    lines.append('residual RMS per joint: ' + ', '.join(f'{v:.4g}' for v in fit.joint_noise))
    left_out = Determined.of(fit).left_out()
    if left_out and fit.payload is not None:
        lines.append(
            f"not determined, so not written to the parameters file: {', '.join(left_out)} "
            "(the node keeps its description's values)"
        )
    lines.extend(f'NOT PHYSICAL: {problem}' for problem in fit.problems)
    return lines


#: The comment on a ``PAYLOAD.yaml`` line whose value the recording does not determine.
KEPT_COMMENT = "# not determined by the recording: the description's value"


@dataclass(frozen=True)
class Determined:
    """Which of the body's quantities the recording determines (finite standard errors)."""

    mass: bool
    com: bool
    inertia: bool

    @staticmethod
    def of(fit: PayloadFit) -> Determined:
        """Return what ``fit`` determines; a kept inertia (``inertia_se`` None) is not."""
        return Determined(
            bool(np.isfinite(fit.mass_se)),
            bool(np.all(np.isfinite(fit.com_se))),
            fit.inertia_se is not None and bool(np.all(np.isfinite(fit.inertia_se))),
        )

    def left_out(self) -> list[str]:
        """Return the names of the quantities not determined."""
        known = {'mass': self.mass, 'com': self.com, 'inertia': self.inertia}
        return [name for name, determined in known.items() if not determined]


def payload_yaml(
    body: RigidBody, comments: Sequence[str], determined: Determined | None = None
) -> str:
    """
    Return the ``payload:`` block of a description (gripper frame, inertia about the COM).

    A quantity ``determined`` says the recording does not fix carries :data:`KEPT_COMMENT`.
    """
    terms = inertia_terms(body.inertia)
    known = determined if determined is not None else Determined(True, True, True)

    def mark(line: str, determined_here: bool) -> str:
        return line if determined_here else f'{line}  {KEPT_COMMENT}'

    lines = [f'# {line}' for line in comments]
    lines += [
        'payload:',
        mark(f'  mass: {_number(body.mass)}', known.mass),
        mark(f"  com: [{', '.join(_number(v) for v in body.com)}]", known.com),
        mark('  inertia: {' + ', '.join(f'{k}: {_number(v)}' for k, v in terms.items()) + '}',
             known.inertia),
    ]
    return '\n'.join(lines) + '\n'


def payload_params_yaml(
    body: RigidBody, source: str, determined: Determined | None = None
) -> str:
    """
    Return the matching ``payload.*`` parameters, for ``--ros-args --params-file``.

    Only the quantities ``determined`` (default all): the node keeps its description's value for
    the others, and a comment names them.
    """
    terms = inertia_terms(body.inertia)
    known = determined if determined is not None else Determined(True, True, True)
    lines = [
        '# payload.* parameters of kinematics_node, identified by identify_payload '
        f'from {source}',
    ]
    if known.left_out():
        lines.append(
            f"# not written, the recording does not determine them: {', '.join(known.left_out())}"
            " (the node keeps its description's values)"
        )
    lines += ['/**:', '  ros__parameters:', '    payload:']
    if known.mass:
        lines.append(f'      mass: {_number(body.mass)}')
    if known.com:
        lines.append(f"      com: [{', '.join(_number(v) for v in body.com)}]")
    if known.inertia:
        lines.append('      inertia: {' + ', '.join(f'{k}: {_number(v)}' for k, v in terms.items())
                     + '}')
    return '\n'.join(lines) + '\n'


def check_output_file(path: Path, force: bool, protected: Sequence[Path]) -> None:
    resolved = path.resolve()
    for other in protected:
        other = other.resolve()
        if resolved == other or other in resolved.parents:
            raise ToolError(
                f'refusing to write {str(path)!r}: it is (inside) the input {str(other)!r}'
            )
    if path.exists():
        if path.is_dir():
            raise ToolError(f'output {str(path)!r} is a directory; give a file name')
        if not force:
            raise ToolError(f'output file {str(path)!r} exists (use --force to replace it)')


def write_file_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f'.{path.name}.partial-', dir=path.parent)
    try:
        with os.fdopen(handle, 'w', encoding='utf-8') as stream:
            stream.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def default_params_path(output: Path) -> Path:
    name = output.name[: -len('.yaml')] if output.name.endswith('.yaml') else output.name
    return output.with_name(name + PARAMS_SUFFIX)


def write_outputs(result: Identification, output: Path, params: Path) -> None:
    """Write both files, or raise :class:`ToolError` when the payload is not physical."""
    fit = result.fit
    if fit.payload is None or fit.problems:
        raise ToolError(
            'the estimate is not a physical payload, nothing written: '
            + '; '.join(fit.problems)
            + (
                ' (try --fit mass-com, or record more motion)'
                if fit.fit is not Fit.MASS_COM
                else ''
            )
        )
    determined = Determined.of(fit)
    if not determined.mass:
        raise ToolError(
            'the recording does not determine the mass, nothing written (not determined: '
            + '; '.join(fit.undetermined) + '); record the poses propose_payload_poses gives'
        )
    write_file_atomic(output, payload_yaml(fit.payload, report_lines(result), determined))
    write_file_atomic(
        params, payload_params_yaml(fit.payload, result.settings['bag'], determined)
    )


# --- command line -------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='identify_payload',
        description='Estimate the payload (mass, centre of mass, inertia; gripper frame) from a '
        'rosbag2 of sensor_msgs/JointState with measured efforts, by linear least squares. '
        'Writes the payload: '
        'block of a description and the matching payload.* parameters. May overwrite only its two '
        'output files, and only with --force.',
    )
    add_identify_arguments(parser, 'payload YAML file', DEFAULT_MAX_SAMPLES)
    parser.add_argument(
        '--params',
        type=Path,
        default=None,
        help=f"parameters file to write (default: the output's name with {PARAMS_SUFFIX})",
    )
    parser.add_argument(
        '--fit',
        choices=[f.value for f in Fit],
        default=Fit.AUTO.value,
        help='parameters to fit: all 10, mass and COM only, or auto (all if the motion '
        'determines the inertia, default)',
    )
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    params = args.params if args.params is not None else default_params_path(args.output)
    protected = protected_inputs(args)
    for target in (args.output, params):
        check_output_file(target, args.force, protected)
    if args.output.resolve() == params.resolve():
        raise ToolError('--params must differ from -o')
    result = identify(
        args.bag,
        description=args.description,
        topic=args.topic,
        fit=Fit(args.fit),
        differentiator=differentiator_option(args),
        max_samples=args.max_samples,
        progress=not args.quiet,
        effort_meaning=effort_meaning_option(args.effort_meaning),
        kernel=args.kernel,
    )
    if not args.quiet:
        print('\n'.join(report_lines(result)))
    write_outputs(result, args.output, params)
    if not args.quiet:
        print(f'identify_payload: wrote {args.output} and {params}', file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('identify_payload', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
