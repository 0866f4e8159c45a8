"""
Fuzz of the description loaders (issue 12), seeded, valid and hostile.

Random YAML descriptions and URDFs, seeded, valid and hostile (the attack classes of
``fuzz_inputs``), each ending in a clean load or a DescriptionError with a message, and the
command-line tools in exit 0 or 2 with a message, no traceback. Bounded time and memory are
asserted by resource limits on the child process that runs them (1 GiB of address space, 120 CPU
seconds; ``bounded_run``), not by timing.
"""

from __future__ import annotations

import json
from pathlib import Path
import sys

import pytest
from support.bounded_run import MEMORY_LIMIT_BYTES, run_bounded
from support.fuzz_inputs import LOADS, REFUSED

TEST_DIR = Path(__file__).resolve().parents[1]
SEED = 20261215
DESCRIPTIONS = 400
URDFS = 300
#: Cases that also go through urdf_to_yaml / trajectory_loads --description.
MAINS = 40


def fuzz(seed: int) -> dict:
    result = run_bounded(
        [sys.executable, str(TEST_DIR / 'support' / 'fuzz_inputs.py'), str(seed),
         str(DESCRIPTIONS), str(URDFS), str(MAINS)],
        cwd=TEST_DIR,
    )
    assert (
        result.returncode == 0
    ), f'the fuzz child died (limits: {MEMORY_LIMIT_BYTES} B):\n{result.stderr[-3000:]}'
    return json.loads(result.stdout)


@pytest.fixture(scope='module')
def report() -> dict:
    return fuzz(SEED)


def test_every_case_loads_cleanly_or_is_refused_with_a_message(report):
    assert report['failures'] == []
    assert report['outcomes'].get('failed', 0) == 0


def test_the_fuzz_covers_every_attack_class_and_both_outcomes(report):
    """
    The fuzz covers every attack class and both outcomes.

    Positive controls: the generator made every class, valid cases load, hostile ones are
    refused (a loader that refused everything, or accepted everything, fails here).
    """
    classes = report['classes']
    assert sorted(REFUSED - set(classes)) == [] and sorted(LOADS - set(classes)) == []
    assert (
        report['outcomes']['loaded'] > DESCRIPTIONS // 4
        and report['outcomes']['refused'] > DESCRIPTIONS // 4
    )
    for name in REFUSED:
        assert classes[name]['loaded'] == 0 and classes[name]['refused'] > 0, name
    for name in LOADS:
        assert classes[name]['loaded'] > 0, name


def test_the_command_line_tools_exit_0_or_2_with_a_message(report):
    assert set(report['mains']) <= {'0', '2'}
    assert report['mains'].get('0', 0) > 0 and report['mains'].get('2', 0) > 0


HOSTILE_YAML = {
    'nested aliases': 'a: &a [0,0,0,0,0,0,0,0,0]\n'
    + ''.join(
        f'{c}: &{c} [' + ','.join([f'*{p}'] * 9) + ']\n' for p, c in zip('abcdefgh', 'bcdefghi')
    )
    + 'name: x\njoints: *i\n',
    'integer of 5000 digits': 'name: x\njoints: [{name: j, type: revolute, link: {name: l, mass: '
    + '9' * 5000
    + '}}]\n',
    'deep nesting': 'name: x\njoints: ' + '[' * 900 + ']' * 900 + '\n',
    'duplicate key': 'name: x\nname: y\njoints: []\n',
    'absurd payload': (
        'name: x\njoints: [{name: j, type: revolute, link: {name: l, mass: 1}}]\n'
        'payload: {mass: 1.0e+300}\n'
    ),
}


@pytest.mark.parametrize('case', sorted(HOSTILE_YAML))
def test_the_node_executable_exits_2_with_a_message_in_bounded_memory(tmp_path, case):
    from conftest import DOMAIN_ID

    path = tmp_path / 'hostile.yaml'
    path.write_text(HOSTILE_YAML[case], encoding='utf-8')
    env = dict(__import__('os').environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    result = run_bounded(
        [sys.executable, '-m', 'manip_kinematics.ros.node', '--ros-args', '-p',
         f'description:={path}'],
        env=env,
    )
    assert result.returncode == 2, result.stderr[-2000:]
    assert 'cannot start: invalid parameters' in result.stderr and 'Traceback' not in result.stderr


@pytest.mark.parametrize('case', sorted(HOSTILE_YAML))
def test_trajectory_loads_with_a_hostile_description_exits_2_with_a_message(tmp_path, case):
    path = tmp_path / 'hostile.yaml'
    path.write_text(HOSTILE_YAML[case], encoding='utf-8')
    trajectory = TEST_DIR / 'data' / 'trajectories' / 'angular_3dof_pick.yaml'
    result = run_bounded(
        [sys.executable, '-m', 'manip_kinematics.tools.trajectory_loads', str(trajectory), '-o',
         str(tmp_path / 'out'), '--description', str(path), '--quiet']
    )
    assert result.returncode == 2, result.stderr[-2000:]
    assert 'trajectory_loads: error: invalid robot description' in result.stderr
    assert 'Traceback' not in result.stderr and not (tmp_path / 'out').exists()
