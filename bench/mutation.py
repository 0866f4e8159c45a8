"""
Mutation check: plant realistic bugs one at a time and see which tests catch them.

    .venv/bin/python bench/mutation.py              # every mutant
    .venv/bin/python bench/mutation.py -m payload_com_unrotated -m gravity_sign_one_sample
    .venv/bin/python bench/mutation.py --list       # the mutants and the tests that must kill them

Each mutant is a snippet of one file of the package (``original``, which must occur exactly once)
and its ``replacement``, plus optional further edits (``also``: one rule can live in two places,
e.g. the stream's vectorised and full checks). The tool copies the source tree (no .git, no
.venv) to a temporary folder (the baseline) and builds the compiled kernel there
(``python setup.py build_ext --inplace``); each mutant gets a copy of the baseline, edited, and,
when an edit touches a C source, the kernel rebuilt in that copy. Each named test selection runs
there with pytest, with the copy first on ``PYTHONPATH`` (the working tree is never edited); the
tool checks that the copy's package and kernel are the ones imported. A selection *kills* the
mutant when pytest reports a failing test (exit status 1); it *survives* when it passes. Before
the mutants, every selection must pass on the unmutated copy (the baseline), else the tool stops.

The table lists, per mutant, the selections that killed it and those it survived. Exit status 0
when every selection killed every mutant it must kill, 1 otherwise, 2 when a snippet is not found
exactly once (the code moved on: update the mutant) or the baseline fails.

Selections are fast subsets (a file, ``file::test`` or ``file -k expr``), not the whole suite.
A node-level selection uses real DDS: ROS_DOMAIN_ID is taken from the environment.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
COPY_IGNORE = shutil.ignore_patterns(
    '.git',
    '.venv',
    '__pycache__',
    '.pytest_cache',
    '.mypy_cache',
    '*.egg-info',
    'build',
    'install',
    'log',
    'out',
)
#: A selection that runs longer than this is stopped and reported as an error (s).
SELECTION_TIMEOUT_S = 600


@dataclass(frozen=True)
class Mutant:
    name: str
    bug: str
    path: str
    original: str
    replacement: str
    killers: tuple[str, ...]
    """Test selections that must each kill the mutant (pytest arguments, space separated)."""
    also: tuple[tuple[str, str, str], ...] = ()
    """Further edits ``(path, original, replacement)`` of the same bug."""

    def edits(self) -> tuple[tuple[str, str, str], ...]:
        return ((self.path, self.original, self.replacement), *self.also)


GYROSCOPIC_DROPPED = """ @ T.swapaxes(-1, -2)  # Phi = H J T^T
    # MUTANT: the paper's -I_S eps alone. Rdd R^T = [eps]x + [w]x^2; the [w]x^2 part acting on the
    # central second moments is the gyroscopic term w x I_S w: take it out.
    R = T[..., :3, :3]
    rates = Tdd[..., :3, :3] @ R.swapaxes(-1, -2)
    w2 = 0.5 * (rates + rates.swapaxes(-1, -2))
    J = links.pseudo_inertia
    mass = np.where(J[:, 3, 3] > 0.0, J[:, 3, 3], 1.0)[:, None, None]
    central = J[:, :3, :3] - J[:, :3, 3, None] * J[:, None, 3, :3] / mass
    phi = phi.copy()
    phi[..., :3, :3] -= w2 @ R @ central @ R.swapaxes(-1, -2)"""

MUTANTS: tuple[Mutant, ...] = (
    Mutant(
        'gyroscopic_term_dropped',
        'inertia moment -I_S eps only, omega x I_S omega dropped (batch)',
        'manip_kinematics/method/kinetostatics.py',
        ' @ T.swapaxes(-1, -2)  # Phi = H J T^T',
        GYROSCOPIC_DROPPED,
        (
            "test/method/test_kinetostatics.py -k 'pinocchio and batch'",
            'test/method/test_paper_arms.py -k lagrang',
            "test/method/test_independent_refs.py -k 'dh_arm_matches and batch'",
        ),
    ),
    Mutant(
        'spatial_acceleration',
        'gripper acceleration a - omega x v (spatial) instead of d2r/dt2 (batch)',
        'manip_kinematics/method/kinematics.py',
        '    stacked = np.concatenate((point.reshape(samples, 2, 3), omega, epsilon), axis=1)\n',
        '    stacked = np.concatenate((point.reshape(samples, 2, 3), omega, epsilon), axis=1)\n'
        '    stacked[:, 1] -= np.cross(stacked[:, 2], stacked[:, 0])  # MUTANT: spatial\n',
        (
            "test/method/test_kinematics.py -k 'finite_differences'",
            'test/method/test_kinematics.py -k pinocchio',
            'test/method/test_independent_refs.py -k loader_and_core',
        ),
    ),
    Mutant(
        'moment_about_base_origin',
        'reaction moment about the base origin, not the joint origin O_i (batch)',
        'manip_kinematics/method/kinetostatics.py',
        '    shift = sums[..., 3::4, None] * T[..., None, :3, 3]  # F_i O_i^T',
        '    shift = 0.0 * sums[..., 3::4, None] * T[..., None, :3, 3]  # MUTANT: no F_i O_i^T',
        (
            "test/method/test_kinetostatics.py -k 'batch and (rest or pinocchio)'",
            'test/method/test_paper_arms.py -k lagrang',
        ),
    ),
    Mutant(
        'stamps_rounded_to_microseconds',
        'output stamps rounded to whole microseconds (the Python publish path)',
        'manip_kinematics/ros/live_path.py',
        '                stamp = stamp_message(sample.stamp)\n',
        '                stamp = stamp_message(sample.stamp // 1000 * 1000)  # MUTANT: us\n',
        (
            'test/ros/test_node_kernel.py -k output_stamps_equal',
            'test/ros/test_node_streams.py -k switch_of_timeline',
        ),
    ),
    Mutant(
        'dh_link_data_unrotated',
        'DH link COM and inertia not moved by Tx(a) Rx(alpha) into the link frame',
        'manip_kinematics/model/description.py',
        'rot @ body.com + trailing[:3, 3], rot @ body.inertia @ rot.T',
        'body.com + trailing[:3, 3], body.inertia  # MUTANT: not rotated',
        (
            'test/model/test_description.py -k dh',
            'test/method/test_independent_refs.py -k dh_arm_matches',
            'test/test_msg_examples.py -k core_on_the_loaded',
        ),
    ),
    Mutant(
        'non_finite_position_accepted',
        'a NaN or inf position of a configured joint is accepted',
        'manip_kinematics/stream/rules.py',
        "        pos = self._numbers(position, rows, name_list, 'position', nan_is_absent=False)",
        '        pos = [float(position[k]) for k in rows]  # MUTANT: positions not checked finite',
        ('test/stream/test_joint_stream.py -k rejects_bad_messages',),
    ),
    Mutant(
        'savgol_window_shifted',
        'offline Savitzky-Golay window shifted by one sample',
        'manip_kinematics/stream/estimation.py',
        '        starts = np.clip(centres - half, 0, count - window)',
        '        starts = np.clip(centres - half + 1, 0, count - window)  # MUTANT: shifted',
        ('test/stream/test_estimation.py -k centred_polyfit',
         'test/stream/test_savgol_reference.py'),
    ),
    Mutant(
        'payload_com_unrotated',
        'payload COM left in gripper axes when lumped into the last link',
        'manip_kinematics/method/kinetostatics.py',
        'in_last = RigidBody(payload.mass, g[:3, :3] @ payload.com + g[:3, 3],',
        'in_last = RigidBody(payload.mass, payload.com + g[:3, 3],  # MUTANT: unrotated\n',
        (
            "test/ros/test_node_reactions.py -k 'rotated and (description_payload or atomic)'",
            "test/method/test_kinetostatics.py -k 'payload_argument_match'",
            "test/method/test_kinetostatics.py -k 'pinocchio_rnea'",
        ),
    ),
    Mutant(
        'centripetal_term_dropped',
        'qd^2 Lambda^2 term of Add dropped (no centripetal acceleration)',
        'manip_kinematics/method/kinematics.py',
        '        step_basis[:, 3, :, 0:4, 8:12] = part_l2',
        '        step_basis[:, 3, :, 0:4, 8:12] = 0.0 * part_l2  # MUTANT: no qd^2 term',
        (
            'test/method/test_kinematics.py -k finite_differences',
            'test/method/test_independent_refs.py -k loader_and_core',
        ),
    ),
    Mutant(
        'link_omega_in_link_axes',
        'link omega from R^T Rd (link axes) instead of Rd R^T (batch chain)',
        'manip_kinematics/method/kinematics.py',
        '        np.matmul(rotations[:, :, 1:], rotations[:, :, :1].swapaxes(-1, -2), '
        'out=rates[:, part])',
        '        np.matmul(rotations[:, :, :1].swapaxes(-1, -2), rotations[:, :, 1:], '
        'out=rates[:, part])',
        (
            "test/method/test_independent_refs.py -k 'omega_and_epsilon and batch'",
            'test/method/test_kinematics.py -k pinocchio',
        ),
    ),
    Mutant(
        'effort_axis_swapped',
        'revolute effort read from the force, prismatic from the moment',
        'manip_kinematics/method/kinetostatics.py',
        '            offset = 3 if joint.type is JointType.REVOLUTE else 0',
        '            offset = 0 if joint.type is JointType.REVOLUTE else 3  # MUTANT',
        ('test/method/test_kinetostatics.py -k rest', 'test/method/test_paper_arms.py -k lagrang'),
    ),
    Mutant(
        'rpy_roll_yaw_swapped',
        'URDF rpy read as (yaw, pitch, roll)',
        'manip_kinematics/model/transforms.py',
        '    r, p, y = rpy\n',
        '    y, p, r = rpy  # MUTANT: roll and yaw swapped\n',
        ('test/method/test_independent_refs.py -k loader_and_core',
         'test/model/test_description.py'),
    ),
    Mutant(
        'wrench_local_axes_transposed',
        'link-axes wrench as R x instead of R^T x (batch)',
        'manip_kinematics/method/kinetostatics.py',
        '    local = wrench @ T[..., :3, :3]  # rows: x^T R = (R^T x)^T',
        '    local = wrench @ T[..., :3, :3].swapaxes(-1, -2)  # MUTANT: R x',
        (
            "test/method/test_kinetostatics.py -k 'pinocchio and batch'",
            'test/method/test_independent_refs.py -k dh_arm_matches',
        ),
    ),
    Mutant(
        'non_finite_outputs_published',
        'outputs published although a value is NaN or inf',
        'manip_kinematics/ros/messages.py',
        '        if not np.isfinite(row).all():\n            return False\n',
        '        if False:  # MUTANT: no finiteness check\n            return False\n',
        ('test/ros/test_node.py -k non_finite_outputs',),
    ),
    Mutant(
        'stale_joint_accepted',
        'freshness judged by the newest joint, not the oldest (max_age)',
        'manip_kinematics/stream/joint_stream.py',
        '        if time - int(times.min()) <= self._max_age:  # False when any time is NEVER',
        '        if time - int(times.max()) <= self._max_age:  # MUTANT: newest joint',
        ('test/stream/test_joint_stream.py -k stale',),
    ),
    Mutant(
        'nan_velocity_rejected',
        'a NaN velocity (broadcaster: no velocity interface) rejects the message, not estimated',
        'manip_kinematics/stream/rules.py',
        "            vel = self._numbers(velocity, rows, name_list, 'velocity', "
        'nan_is_absent=True)',
        "            vel = self._numbers(velocity, rows, name_list, 'velocity', "
        'nan_is_absent=False)',
        (
            "test/stream/test_joint_stream.py -k 'nan_velocit'",
            'test/ros/test_node_broadcaster.py -k matches_pinocchio',
        ),
        also=(('manip_kinematics/stream/rules.py',
               '            if not np.abs(velocity).max() <= config.max_abs_velocity:\n',
               '            if not np.abs(velocity).max() <= config.max_abs_velocity:\n'
               '                return None  # MUTANT: to the full rules\n'),),
    ),
    Mutant(
        'nan_effort_rejected',
        'a NaN effort (broadcaster: no effort interface) rejects the message, not ignored',
        'manip_kinematics/stream/rules.py',
        "            eff = self._numbers(effort, rows, name_list, 'effort', nan_is_absent=True)",
        "            eff = self._numbers(effort, rows, name_list, 'effort', nan_is_absent=False)",
        (
            "test/stream/test_joint_stream.py -k 'nan_effort or nan_velocities_throughout'",
            'test/ros/test_node_broadcaster.py -k matches_pinocchio',
        ),
        also=(('manip_kinematics/stream/rules.py',
               '            if not np.abs(effort).max() <= config.max_abs_effort:\n',
               '            if not np.abs(effort).max() <= config.max_abs_effort:\n'
               '                return None  # MUTANT: to the full rules\n'),),
    ),
    Mutant(
        'negative_stamp_republished',
        'a stamp before 1970 is accepted (and republished) instead of rejected',
        'manip_kinematics/stream/rules.py',
        '        if is_integer(stamp) and stamp < 0:\n',
        '        if False:  # MUTANT: negative stamps accepted\n',
        (
            'test/stream/test_joint_stream.py -k rejects_bad_messages',
            'test/ros/test_node_streams.py -k negative_stamps',
        ),
    ),
    Mutant(
        'topic_tokens_not_unique',
        'two joint names mapped to one topic token (collisions not suffixed)',
        'manip_kinematics/model/names.py',
        '        while token in taken:\n',
        '        while False and token in taken:  # MUTANT: collisions kept\n',
        ('test/model/test_names.py',),
    ),
    Mutant(
        'force_removes_unlisted_files',
        '--force replaces an output directory holding files its manifest does not list',
        'manip_kinematics/tools/common.py',
        '            if relative != MANIFEST and relative not in listed:\n',
        "            if False:  # MUTANT: every file taken as the tool's own\n",
        (
            'test/tools/test_process_bag.py -k force_keeps_files',
            'test/tools/test_record.py -k force_keeps',
        ),
    ),
    Mutant(
        'kernel_gyroscopic_term_dropped',
        'compiled kernel: omega x I_S omega left out of the inertia moment (rebuilt in the copy)',
        'manip_kinematics/compiled/reactions.c',
        '        cross_add(omega, iw, mo);\n',
        '        /* MUTANT: gyroscopic term dropped */\n',
        (
            'test/compiled/test_kernel.py -k matches_pinocchio',
            'test/compiled/test_kernel.py -k equals_the_numpy_core_one_sample',
            'test/compiled/test_kernel.py -k equals_the_reference',
        ),
    ),
    Mutant(
        'kernel_gravity_sign',
        'compiled kernel: gravity added instead of subtracted in m_i (a_S,i - g)',
        'manip_kinematics/compiled/reactions.c',
        '            weighted[k] = m * (accel[k] + tdd[4 * k + 3] - gravity[k]);',
        '            weighted[k] = m * (accel[k] + tdd[4 * k + 3] + gravity[k]); /* MUTANT */',
        (
            'test/compiled/test_kernel.py -k matches_pinocchio',
            'test/compiled/test_fast_path.py -k decides_and_publishes',
            'test/ros/test_node_reactions.py -k statics',
        ),
    ),
    Mutant(
        'kernel_moment_not_transferred',
        'compiled kernel: M_{i+1} not moved from O_{i+1} to O_i (no (O_{i+1} - O_i) x F_{i+1})',
        'manip_kinematics/compiled/reactions.c',
        '            cross_add(arm, f_next, mo);\n',
        '            (void)arm; /* MUTANT: moment not transferred */\n',
        (
            'test/compiled/test_kernel.py -k matches_pinocchio',
            'test/ros/test_node_reactions.py -k description_payload',
        ),
    ),
    Mutant(
        'kernel_centripetal_sign',
        'compiled kernel: the qd^2 A Lambda^2 term of Add subtracted (the fast path uses it)',
        'manip_kinematics/compiled/chain.c',
        '                add[k] = w * al[k] + v2 * (c * ol2[k] - s * ol[k]);',
        '                add[k] = w * al[k] - v2 * (c * ol2[k] - s * ol[k]); /* MUTANT */',
        (
            'test/compiled/test_fast_path.py -k decides_and_publishes',
            'test/compiled/test_kernel.py -k equals_the_reference',
        ),
    ),
    Mutant(
        'frame_prefix_not_on_reaction_frames',
        'frame_prefix not applied to the link frames of reactions/<joint>',
        'manip_kinematics/wire/output_table.py',
        '            link = frame_prefix + joint.link.name\n',
        '            link = joint.link.name  # MUTANT\n',
        (
            "test/ros/test_frames.py -k 'prefix and not node'",
            'test/ros/test_frames.py -k node_publishes_prefixed',
        ),
    ),
)


@dataclass
class Outcome:
    selection: str
    status: str  # "killed", "survived", "error"
    detail: str


def copy_tree(destination: Path, source: Path = ROOT) -> Path:
    tree = destination / 'src'
    shutil.copytree(source, tree, ignore=COPY_IGNORE)
    return tree


def apply(tree: Path, mutant: Mutant) -> str | None:
    """Edit the copy; the reason when a snippet is not found exactly once."""
    texts: dict[str, str] = {}
    for path, original, replacement in mutant.edits():
        text = texts.get(path, (tree / path).read_text(encoding='utf-8'))
        count = text.count(original)
        if count != 1:
            return f'snippet found {count} times in {path}: {original.strip()[:60]!r}'
        texts[path] = text.replace(original, replacement)
    for path, text in texts.items():
        (tree / path).write_text(text, encoding='utf-8')
    return None


def touches_c(mutant: Mutant) -> bool:
    return any(path.endswith('.c') for path, _, _ in mutant.edits())


def build_kernel(tree: Path) -> str | None:
    """Build the compiled kernel in place in the copy; the reason when that fails."""
    for old in (tree / 'manip_kinematics' / 'compiled').glob('_kernel*.so'):
        old.unlink()  # so that a failed build cannot leave the working tree's build in use
    done = subprocess.run(
        [sys.executable, 'setup.py', '-q', 'build_ext', '--inplace'],
        cwd=tree, capture_output=True, text=True, timeout=SELECTION_TIMEOUT_S,
    )
    built = list((tree / 'manip_kinematics' / 'compiled').glob('_kernel*.so'))
    if done.returncode != 0 or not built:
        lines = (done.stdout + done.stderr).strip().splitlines()
        return f'kernel build failed: {lines[-1] if lines else done.returncode}'
    return None


def run_selection(tree: Path, selection: str) -> Outcome:
    import shlex

    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(tree), str(tree / 'test')] + [p for p in [env.get('PYTHONPATH')] if p]
    )
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    args = [
        sys.executable,
        '-m',
        'pytest',
        '-x',
        '-q',
        '-p',
        'no:cacheprovider',
        *shlex.split(selection),
    ]
    try:
        done = subprocess.run(
            args, cwd=tree, env=env, capture_output=True, text=True, timeout=SELECTION_TIMEOUT_S
        )
    except subprocess.TimeoutExpired:
        return Outcome(selection, 'error', f'no result within {SELECTION_TIMEOUT_S} s')
    lines = (done.stdout + done.stderr).strip().splitlines()
    failed = [
        line.split(' ', 1)[1].split(' - ')[0] for line in lines if line.startswith('FAILED ')
    ]
    summary = lines[-1] if lines else ''
    if done.returncode == 0:
        return Outcome(selection, 'survived', summary)
    if done.returncode == 1:
        return Outcome(selection, 'killed', failed[0] if failed else summary)
    return Outcome(selection, 'error', f'pytest exit {done.returncode}: {summary}')


def check_copy_is_imported(tree: Path) -> None:
    """
    Check that the tests import the copy, not the working tree.

    Both the package and its compiled kernel (an editable install's finder could supply the
    working tree's).
    """
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = ('import sys, manip_kinematics, manip_kinematics.compiled._kernel as k; '
            "sys.stdout.write(manip_kinematics.__file__ + '\\n' + k.__file__)")
    done = subprocess.run(
        [sys.executable, '-c', code], cwd=tree, env=env, capture_output=True, text=True
    )
    found = done.stdout.splitlines()
    if len(found) != 2 or not all(
        Path(f).resolve().is_relative_to(tree.resolve()) for f in found
    ):
        raise SystemExit(f'the copy is not imported first (got {found!r}; {done.stderr.strip()})')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument(
        '-m', '--mutant', action='append', help='run only this mutant (repeatable)'
    )
    parser.add_argument('--list', action='store_true', help='list the mutants and exit')
    parser.add_argument('--markdown', type=Path, help='also write the result table to this file')
    args = parser.parse_args(argv)
    chosen = [m for m in MUTANTS if not args.mutant or m.name in args.mutant]
    unknown = set(args.mutant or ()) - {m.name for m in MUTANTS}
    if unknown:
        parser.error(f"unknown mutant(s): {', '.join(sorted(unknown))}")
    if args.list:
        for m in chosen:
            print(f'{m.name}: {m.bug}\n  {m.path}\n  must be killed by: ' + '; '.join(m.killers))
        return 0
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='mutation-') as scratch:
        baseline = copy_tree(Path(scratch) / 'baseline')
        problem = build_kernel(baseline)
        if problem is not None:
            print(f'baseline: {problem}')
            return 2
        check_copy_is_imported(baseline)
        selections = sorted({s for m in chosen for s in m.killers})
        for selection in selections:
            outcome = run_selection(baseline, selection)
            if outcome.status != 'survived':
                print(f'baseline fails: {selection}: {outcome.detail}')
                return 2
        print(f'baseline: {len(selections)} selections pass on the unmutated copy')
        rows, missed, stale = [], 0, 0
        for mutant in chosen:
            tree = copy_tree(Path(scratch) / mutant.name, baseline)
            problem = apply(tree, mutant)
            if problem is None and touches_c(mutant):
                problem = build_kernel(tree)
                if problem is None:
                    check_copy_is_imported(tree)
            if problem is not None:
                stale += 1
                rows.append((mutant, [], problem))
                print(f'{mutant.name}: STALE ({problem})')
                continue
            outcomes = [run_selection(tree, s) for s in mutant.killers]
            missed += sum(o.status != 'killed' for o in outcomes)
            rows.append((mutant, outcomes, ''))
            print(f'{mutant.name}: ' + ', '.join(f'{o.status}' for o in outcomes))
            shutil.rmtree(tree)
    table = render(rows)
    print()
    print(table)
    print(
        f'\n{len(chosen)} mutants, {missed} selection(s) not killing, {stale} stale; '
        f'{time.monotonic() - started:.0f} s'
    )
    if args.markdown:
        args.markdown.write_text(table + '\n', encoding='utf-8')
    if stale:
        return 2
    return 1 if missed else 0


def render(rows: list[tuple[Mutant, list[Outcome], str]]) -> str:
    lines = ['| mutant | bug | killed by | survived |', '|---|---|---|---|']
    for mutant, outcomes, problem in rows:
        if problem:
            lines.append(f'| `{mutant.name}` | {mutant.bug} | STALE: {problem} | |')
            continue
        killed = '<br>'.join(
            f'`{o.selection}` ({o.detail})' for o in outcomes if o.status == 'killed'
        )
        other = '<br>'.join(
            f'`{o.selection}` ({o.status}: {o.detail})' for o in outcomes if o.status != 'killed'
        )
        lines.append(f"| `{mutant.name}` | {mutant.bug} | {killed or '—'} | {other or '—'} |")
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
