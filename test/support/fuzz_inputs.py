"""
Seeded random robot descriptions (YAML) and URDFs, valid and hostile, for the loader fuzz.

Each generated case carries the attack classes it contains (issue 12: nested aliases, deep
nesting, huge and over-long integers, duplicate keys, floods of unknown keys, physically absurd
values, names that are not topic tokens, control characters, other encodings; URDF loops, links
with two parents, long runs of fixed joints, entity declarations, element floods) and whether
those classes must be refused. :func:`run` loads every case and reports outcomes as JSON; it is
meant to run in a child process under resource limits (``bounded_run``).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import io
import json
import math
from pathlib import Path
import random
import sys
import tempfile
import traceback
from typing import Any

import yaml

#: Classes whose presence alone makes a case invalid: the loader must refuse it.
REFUSED = {
    'nested_aliases',
    'deep_nesting',
    'long_integer',
    'huge_integer',
    'duplicate_key',
    'key_flood',
    'absurd_value',
    'control_character',
    'non_finite',
    'wrong_type',
    'negative_mass',
    'loop',
    'two_parents',
    'doctype',
    'element_flood',
    'broken_number',
    'truncated',
    'bad_policy',
    'absurd_tip_offset',
    'undeclared_latin1',
}
#: Classes that must load when nothing else is wrong with the case.
LOADS = {'awkward_names', 'utf16', 'declared_encoding', 'long_fixed_run', 'off_chain_lump'}
#: Every output of a loaded robot must be finite at these joint values (the JointState limits).
EXTREME_STATE = (1e4, 1e4, 1e8)
#: Longest message accepted from a refusal (characters): the problem list is capped.
MESSAGE_LIMIT = 20_000

AWKWARD_NAMES = ['joint-1', 'joint_1', 'elbow joint', 'épaule', '1st', '~tool', '肩', 'a/b',
                 'x' * 120, '_x']


@dataclass
class Case:
    kind: str  # "yaml" or "urdf"
    data: bytes
    classes: set[str] = field(default_factory=set)
    base: str = 'base'
    tip: str = ''
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def must_refuse(self) -> bool:
        return bool(self.classes & REFUSED)


# --- YAML descriptions ---------------------------------------------------------------------------


def _name(rng: random.Random, prefix: str, k: int, classes: set[str]) -> str:
    """
    Return a joint or link name: ``prefix + k``, or (15 %) an awkward one.

    Names are distinct within a case for distinct ``(prefix, k)``: ``joint-1`` and ``joint_1`` stay
    distinct names whose tokens would collide.
    """
    if rng.random() < 0.15:
        classes.add('awkward_names')
        return (
            rng.choice(AWKWARD_NAMES)
            + f'{prefix[0]}{k}' * rng.randint(0, 1)
            + ('' if k == 0 else f'.{k}')
        )
    return f'{prefix}{k}'


def _valid_description(rng: random.Random, classes: set[str]) -> dict[str, Any]:
    joints = []
    for k in range(rng.randint(1, 7)):
        joint: dict[str, Any] = {
            'name': _name(rng, 'j', k, classes),
            'type': rng.choice(['revolute', 'prismatic']),
        }
        if rng.random() < 0.3:
            joint['dh'] = {
                key: round(rng.uniform(-1, 1), 3) for key in ('a', 'alpha', 'd', 'theta')
            }
        else:
            joint['origin'] = {
                'xyz': [round(rng.uniform(-1, 1), 3) for _ in range(3)],
                'rpy': [round(rng.uniform(-3, 3), 3) for _ in range(3)],
            }
            joint['axis'] = [rng.choice([0.0, 1.0, -1.0, 0.5]) for _ in range(2)] + [1.0]
        moment = round(rng.uniform(0.01, 1.0), 3)
        joint['link'] = {
            'name': _name(rng, 'link', k, classes),
            'mass': round(rng.uniform(0, 20), 3),
            'com': [round(rng.uniform(-0.5, 0.5), 3) for _ in range(3)],
            'inertia': {'ixx': moment, 'iyy': moment, 'izz': moment},
        }
        joints.append(joint)
    data: dict[str, Any] = {
        'name': 'fuzz',
        'base_frame': 'base',
        'joints': joints,
        'gripper': {'name': 'gripper', 'origin': {'xyz': [0, 0, 0.1]}},
    }
    if rng.random() < 0.5:
        data['payload'] = {
            'mass': round(rng.uniform(0, 5), 3),
            'com': [0.0, 0.0, 0.05],
            'inertia': {'ixx': 0.01, 'iyy': 0.01, 'izz': 0.01},
        }
    return data


def _leaves(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if isinstance(data, dict):
        return [p for k, v in data.items() for p in _leaves(v, path + (k,))]
    if isinstance(data, list):
        return [p for k, v in enumerate(data) for p in _leaves(v, path + (k,))]
    return [path]


def _set(data: Any, path: tuple[Any, ...], value: Any) -> None:
    for key in path[:-1]:
        data = data[key]
    data[path[-1]] = value


def _numeric_leaves(data: Any) -> list[tuple[Any, ...]]:
    def value(path: tuple[Any, ...]) -> Any:
        node = data
        for key in path:
            node = node[key]
        return node

    return [
        p for p in _leaves(data) if isinstance(value(p), float) and 'axis' not in p
    ]  # axes are normalised


def random_description(rng: random.Random) -> Case:
    classes: set[str] = set()
    data = _valid_description(rng, classes)
    numeric = _numeric_leaves(data)
    roll = rng.random()
    if roll < 0.08:
        classes.add('absurd_value')
        _set(data, rng.choice(numeric), rng.choice([1e300, -1e200, 1e20]))
    elif roll < 0.14:
        classes.add('huge_integer')
        _set(
            data,
            rng.choice(numeric),
            rng.choice([10**330, -(10**99)]) if rng.random() < 0.5 else 10**400,
        )
    elif roll < 0.2:
        classes.add('non_finite')
        _set(data, rng.choice(numeric), rng.choice([math.nan, math.inf, -math.inf]))
    elif roll < 0.26:
        classes.add('wrong_type')
        _set(data, rng.choice(numeric), rng.choice(['1.0', [1.0], {'a': 1}, None, True]))
    elif roll < 0.3:
        classes.add('control_character')
        data['joints'][0]['name'] = rng.choice(['a\x00b', 'tab\tname', 'line\nbreak', 'bell\x07'])
    elif roll < 0.34:
        classes.add('negative_mass')
        data['joints'][-1]['link']['mass'] = -1.0
    elif roll < 0.38:
        classes.add('key_flood')
        data.update({f'unknown_{k}': k for k in range(rng.randint(30, 3000))})
    text = yaml.safe_dump(data, allow_unicode=True, sort_keys=False)
    roll = rng.random()
    if roll < 0.06:
        classes.add('nested_aliases')
        fan = rng.randint(8, 12)
        lines = ['l0: &l0 [' + ', '.join(['0.0'] * fan) + ']']
        lines += [
            f'l{k}: &l{k} [' + ', '.join([f'*l{k - 1}'] * fan) + ']'
            for k in range(1, rng.randint(6, 10))
        ]
        text = '\n'.join(lines) + '\n' + text
    elif roll < 0.11:
        classes.add('deep_nesting')
        depth = rng.choice([70, 500, 3000])
        text = (
            text.replace('name: fuzz', 'name: ' + '[' * depth + ']' * depth, 1)
            if rng.random() < 0.5
            else (
                text
                + 'extra:\n'
                + ''.join('  ' * (k + 1) + f'k{k}:\n' for k in range(depth // 10 + 65))
                + '  ' * (depth // 10 + 66)
                + 'x: 1\n'
            )
        )
    elif roll < 0.16:
        classes.add('long_integer')
        text = text.replace(
            'name: fuzz', 'name: fuzz\nmass_typo: ' + '9' * rng.choice([101, 4301, 20000]), 1
        )
    elif roll < 0.22:
        classes.add('duplicate_key')
        text = (
            text.replace('name: fuzz', 'name: fuzz\nname: fuzz2', 1)
            if rng.random() < 0.5
            else text.replace('    mass:', '    mass: 1.0\n    mass:', 1)
        )
    elif roll < 0.26:
        classes.add('truncated')
        text = text[: rng.randint(1, max(2, len(text) // 3))] + '\n  - [unclosed'
    encoding = 'utf-8'
    if rng.random() < 0.08:
        classes.add('utf16')
        encoding = 'utf-16'  # Python writes a byte order mark, as YAML requires for UTF-16
    elif rng.random() < 0.05 and any(ord(c) > 127 for c in text):
        classes.add('undeclared_latin1')
        encoding = 'latin-1'
    try:
        raw = text.encode(encoding)
    except UnicodeEncodeError:
        classes.discard('undeclared_latin1')
        raw = text.encode('utf-8')
    if 'duplicate_key' in classes and text.count('    mass:') == 0 and 'name: fuzz2' not in text:
        classes.discard('duplicate_key')
    return Case('yaml', raw, classes)


# --- URDFs ---------------------------------------------------------------------------------------


def _inertial(rng: random.Random, mass: Any = None) -> str:
    mass = round(rng.uniform(0.1, 10), 3) if mass is None else mass
    return (
        f'<inertial><origin xyz="0 0 {round(rng.uniform(0, 0.3), 3)}"/><mass value="{mass}"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def random_urdf(rng: random.Random) -> Case:
    classes: set[str] = set()
    links = ['<link name="base"/>']
    joints: list[str] = []
    names = ['base']
    count = rng.randint(1, 7)
    for k in range(count):
        link = _name(rng, 'l', k, classes).replace('"', '')
        joint = _name(rng, 'j', k, classes).replace('"', '')
        if link in names:
            link = f'l{k}'
        links.append(f'<link name="{link}">{_inertial(rng)}</link>')
        kind = rng.choice(['revolute', 'continuous', 'prismatic', 'fixed', 'revolute'])
        joints.append(
            f'<joint name="{joint}" type="{kind}"><parent link="{names[-1]}"/>'
            f'<child link="{link}"/>'
            f'<origin xyz="0 0 {round(rng.uniform(0.05, 0.5), 3)}" '
            f'rpy="0 {round(rng.uniform(-1, 1), 3)} 0"/>'
            f'<axis xyz="0 1 0"/></joint>'
        )
        names.append(link)
    if not any(
        'type="revolute"' in j or 'type="continuous"' in j or 'type="prismatic"' in j
        for j in joints
    ):
        joints[0] = joints[0].replace('type="fixed"', 'type="revolute"')
    options: dict[str, Any] = {}
    tip = names[-1]
    roll = rng.random()
    if roll < 0.07:
        classes.add('long_fixed_run')
        for k in range(rng.choice([50, 1200, 2500])):
            links.append(f'<link name="f{k}">{_inertial(rng, 0.01)}</link>')
            joints.append(
                f'<joint name="jf{k}" type="fixed"><parent link="{tip}"/><child link="f{k}"/>'
                '<origin xyz="0.001 0 0"/></joint>'
            )
            tip = f'f{k}'
    elif roll < 0.13:
        classes.add('loop')
        a, b = sorted(rng.sample(range(len(names)), 2)) if len(names) > 2 else (0, 1)
        joints.append(
            f'<joint name="closing" type="fixed"><parent link="{names[b]}"/>'
            f'<child link="{names[a]}"/></joint>'
        )
        if a != 0:
            classes.discard('loop')
            classes.add('two_parents')
    elif roll < 0.18:
        classes.add('two_parents')
        joints.append(
            f'<joint name="second" type="fixed"><parent link="base"/>'
            f'<child link="{names[-1]}"/></joint>'
        )
    elif roll < 0.24:
        classes.add('absurd_value')
        links[-1] = (
            f'<link name="{names[-1]}">'
            f'{_inertial(rng, rng.choice(["1e300", "1e7", "1e200"]))}</link>'
        )
    elif roll < 0.28:
        classes.add('broken_number')
        joints[-1] = (
            joints[-1].replace('xyz="0 0', 'xyz="0 NaN', 1)
            if rng.random() < 0.5
            else joints[-1].replace('xyz="0 0', 'xyz="0 ' + '1' * 5000, 1)
        )
    elif roll < 0.33:
        classes.add('off_chain_lump')
        links.append(f'<link name="finger">{_inertial(rng)}</link>')
        joints.append(
            f'<joint name="finger_joint" type="prismatic"><parent link="{names[-1]}"/>'
            '<child link="finger"/><axis xyz="1 0 0"/></joint>'
        )
        options['off_chain_links'] = 'lump'
    elif roll < 0.36:
        classes.add('bad_policy')
        options['off_chain_links'] = rng.choice(['keep', '', 'LUMP'])
    elif roll < 0.4:
        classes.add('absurd_tip_offset')
        options['tip_offset'] = (0.0, 0.0, rng.choice([1e200, 1e5, 10**400]), 0.0, 0.0, 0.0)
    body = '<robot name="fuzz">' + ''.join(links + joints)
    roll = rng.random()
    if roll < 0.05:
        classes.add('doctype')
        body = (
            '<!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">]>'
            + body
            + '<x>&b;</x>'
        )
    elif roll < 0.07:
        classes.add('element_flood')
        body += '<foo/>' * 200_001
    elif roll < 0.1:
        classes.add('deep_nesting')  # deep XML is not refused: expat is not recursive
        body += '<a>' * 5000 + '</a>' * 5000
    elif roll < 0.13:
        classes.add('truncated')
        body = body[: rng.randint(10, len(body) - 10)]
    body += '</robot>'
    encoding = 'utf-8'
    if rng.random() < 0.1:
        classes.add('declared_encoding')
        encoding = rng.choice(['ISO-8859-1', 'UTF-16'])
        if encoding == 'ISO-8859-1' and any(ord(c) > 255 for c in body):
            encoding = 'UTF-16'
        body = f'<?xml version="1.0" encoding="{encoding}"?>\n' + body
    classes.discard('deep_nesting')  # refused only in YAML
    if rng.random() < 0.15:
        tip = rng.choice(names)  # may be the base, or above a moving joint: refused or fine
    return Case('urdf', body.encode(encoding.lower()), classes, 'base', tip, options)


# --- running -------------------------------------------------------------------------------------


def _check_robot(robot: Any) -> str:
    """``""``, or what is wrong with a loaded robot (non-finite outputs, topic names)."""
    from manip_kinematics.method.outputs import compute_outputs
    import numpy as np

    n = robot.dof
    q, qd, qdd = (np.full(n, v) for v in EXTREME_STATE)
    outputs = compute_outputs(robot, q, qd, qdd)
    for array in (
        outputs.gripper.velocity,
        outputs.gripper.acceleration,
        outputs.reactions.force,
        outputs.reactions.moment,
        outputs.reactions.effort,
    ):
        if not np.isfinite(array).all():
            return 'non-finite outputs at the JointState limits'
    try:
        from manip_kinematics.model.names import topic_tokens
    except ImportError:  # a package without the topic-name rule (a run against old code)
        return ''
    tokens = topic_tokens(robot.joint_names)
    if len(set(tokens)) != len(tokens):
        return 'topic tokens collide'
    try:
        from rclpy.validate_topic_name import validate_topic_name
    except ImportError:
        return ''
    for token in tokens:
        try:
            validate_topic_name('reactions/' + token)
        except Exception as error:  # noqa: BLE001
            return f'invalid topic name reactions/{token}: {error}'
    return ''


def load_case(case: Case, folder: Path) -> tuple[str, str]:
    """
    Load a case and return ``(outcome, detail)``.

    The outcome is ``loaded``, ``refused`` (DescriptionError with a message) or ``failed``
    (anything else, or a check that did not hold).
    """
    from manip_kinematics.model.description import load_description
    from manip_kinematics.errors import DescriptionError
    from manip_kinematics.model.urdf import robot_from_urdf_file

    path = folder / ('case.yaml' if case.kind == 'yaml' else 'case.urdf')
    path.write_bytes(case.data)
    try:
        with contextlib.redirect_stderr(io.StringIO()), __import__('warnings').catch_warnings():
            __import__('warnings').simplefilter('ignore')
            if case.kind == 'yaml':
                robot = load_description(str(path))
            else:
                robot = robot_from_urdf_file(path, case.base, case.tip, **case.options)
    except DescriptionError as error:
        text = str(error)
        if not error.problems or not all(error.problems) or len(text) > MESSAGE_LIMIT:
            return 'failed', f'bad message ({len(text)} characters): {text[:300]}'
        return 'refused', error.problems[0][:200]
    except Exception:  # noqa: BLE001 - what the fuzz looks for
        return 'failed', traceback.format_exc(limit=3)[-1500:]
    problem = _check_robot(robot)
    return ('failed', problem) if problem else ('loaded', '')


def run_main(case: Case, folder: Path) -> tuple[int, str]:
    """
    Run the case through the command line and return its exit status and stderr.

    The tool is ``urdf_to_yaml`` for a URDF, ``trajectory_loads --description`` for a YAML
    description.
    """
    path = folder / ('case.yaml' if case.kind == 'yaml' else 'case.urdf')
    path.write_bytes(case.data)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        if case.kind == 'urdf':
            from manip_kinematics.tools.urdf_to_yaml import main

            argv = [str(path), '--base-link', case.base, '--tip-link', case.tip, '-o',
                    str(folder / 'out.yaml'), '--force']
            if 'off_chain_links' in case.options and case.options['off_chain_links'] in (
                'error',
                'ignore',
                'lump',
            ):
                argv += ['--off-chain-links', case.options['off_chain_links']]
            code = main(argv)
        else:
            from manip_kinematics.tools.trajectory_loads import main

            trajectory = folder / 'trajectory.yaml'
            trajectory.write_text(TRAJECTORY, encoding='utf-8')
            code = main(
                [str(trajectory), '-o', str(folder / 'out'), '--description', str(path),
                 '--dense-rate', '10', '--no-plots', '--quiet', '--force']
            )
    return code, err.getvalue()


#: A trajectory naming joints no generated description has: a description that loads is then
#: refused by name, which keeps trajectory_loads runs short.
TRAJECTORY = (
    'joint_names: [nobody]\npoints:\n'
    '  - {positions: [0], velocities: [0], accelerations: [0], time_from_start: {sec: 0}}\n'
    '  - {positions: [1], velocities: [0], accelerations: [0], time_from_start: {sec: 1}}\n'
)


def run(seed: int, descriptions: int, urdfs: int, mains: int) -> dict[str, Any]:
    """Generate and load every case; run ``mains`` of them through the command line too."""
    rng = random.Random(seed)
    cases = [random_description(rng) for _ in range(descriptions)] + [
        random_urdf(rng) for _ in range(urdfs)
    ]
    report: dict[str, Any] = {'outcomes': {}, 'classes': {}, 'failures': [], 'mains': {}}
    with tempfile.TemporaryDirectory() as folder:
        for index, case in enumerate(cases):
            outcome, detail = load_case(case, Path(folder))
            report['outcomes'][outcome] = report['outcomes'].get(outcome, 0) + 1
            for cls in case.classes:
                seen = report['classes'].setdefault(cls, {'loaded': 0, 'refused': 0, 'failed': 0})
                seen[outcome] += 1
            wrong = (outcome == 'loaded' and case.must_refuse) or (
                outcome == 'refused'
                and case.kind == 'yaml'
                and case.classes
                and case.classes <= LOADS
            )
            if outcome == 'failed' or wrong:
                report['failures'].append(
                    {
                        'index': index,
                        'kind': case.kind,
                        'classes': sorted(case.classes),
                        'outcome': outcome,
                        'detail': detail,
                    }
                )
        for index in rng.sample(range(len(cases)), min(mains, len(cases))):
            case = cases[index]
            try:
                code, err = run_main(case, Path(folder))
            except BaseException:  # noqa: BLE001 - SystemExit or a traceback: both are failures
                report['failures'].append(
                    {'index': index, 'main': True, 'detail': traceback.format_exc()[-1500:]}
                )
                continue
            report['mains'][str(code)] = report['mains'].get(str(code), 0) + 1
            if code not in (0, 2) or (code == 2 and ': error: ' not in err) or 'Traceback' in err:
                report['failures'].append(
                    {'index': index, 'main': True, 'code': code, 'detail': err[-1500:]}
                )
    return report


if __name__ == '__main__':
    print(json.dumps(run(*(int(a) for a in sys.argv[1:5]))))
