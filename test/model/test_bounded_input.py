"""
Bounded input (manip_kinematics/model/bounded_input.py).

The YAML loader's node count, depth, duplicate keys, cycles and integer length, with libyaml's
parser and with PyYAML's own; limits raised by their environment variables; bounded file reads;
short quotes of any value.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from manip_kinematics.model.bounded_input import (
    InputError,
    Limit,
    load_yaml,
    quote,
    read_bounded,
    YAML_NODES,
)
import pytest

ROOT = Path(__file__).resolve().parents[2]

#: Each case: YAML text and a fragment of the refusal (None: it loads, to the value given).
CASES = {
    'plain data': ('a: [1, {b: 2.5}]\n', None, {'a': [1, {'b': 2.5}]}),
    'merge key': (
        'base: &b {x: 1}\nd:\n  <<: *b\n  y: 2\n',
        None,
        {'base': {'x': 1}, 'd': {'x': 1, 'y': 2}},
    ),
    'utf-16 with BOM': ('\ufeffa: é\n'.encode('utf-16-le'), None, {'a': 'é'}),
    'duplicate key': (
        'a:\n  b: 1\n  b: 2\n',
        'a.b: duplicate key (line 3, first given at line 2)',
        None,
    ),
    'alias cycle': ('a: &a [1, *a]\n', "a[1] (line 1): alias *'a' inside the node it names", None),
    'nested aliases': (
        'a: &a [0,0,0,0,0,0,0,0,0,0]\n'
        + ''.join(
            f'{c}: &{c} [' + ','.join([f'*{p}'] * 10) + ']\n' for p, c in zip('abcd', 'bcde')
        ),
        'more than 100000 nodes with aliases expanded',
        None,
    ),
    'deep block nesting': (
        ''.join('  ' * k + f'k{k}:\n' for k in range(70)) + '  ' * 70 + 'x: 1\n',
        'nested deeper than 64 levels',
        None,
    ),
    'long integer': (
        'a: ' + '1' * 101 + '\n',
        'an integer of 101 characters; at most 100 are read',
        None,
    ),
    'python tag': (
        'a: !!python/object/apply:os.system [ls]\n',
        'could not determine a constructor',
        None,
    ),
    'two documents': ('a: 1\n---\nb: 2\n', 'a second document', None),
}


def _check(text, refusal, value):
    if refusal is None:
        assert load_yaml(text, 't.yaml') == value
    else:
        with pytest.raises(InputError) as info:
            load_yaml(text, 't.yaml')
        assert str(info.value).startswith('t.yaml: ') and refusal in str(info.value)


@pytest.mark.parametrize('case', sorted(CASES))
def test_the_loader_reads_plain_data_and_refuses_what_breaks_a_rule(case):
    _check(*CASES[case])


def test_the_same_rules_hold_with_pyyaml_s_own_parser():
    """A child without libyaml's parser (``yaml.cyaml`` stubbed): the pure-Python bases."""
    code = (
        'import sys, types\n'
        "sys.modules['yaml.cyaml'] = types.ModuleType('yaml.cyaml')\n"
        'import pytest\n'
        'import test_bounded_input as test_inputs\n'
        'from manip_kinematics.model import bounded_input as inputs\n'
        "assert inputs._PARSER_BASES[-1].__module__ == 'yaml.parser', inputs._PARSER_BASES\n"
        'for case in test_inputs.CASES.values():\n'
        '    test_inputs._check(*case)\n'
        "print('checked', len(test_inputs.CASES))\n"
    )
    result = subprocess.run(
        [sys.executable, '-c', code],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT / 'test',
        env={'PYTHONPATH': f"{ROOT}:{ROOT / 'test'}:{ROOT / 'test' / 'model'}",
             'PATH': '/usr/bin'},
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert f'checked {len(CASES)}' in result.stdout


def test_a_limit_is_raised_by_its_environment_variable(monkeypatch):
    text = 'a: [' + ','.join(['0'] * 200) + ']\n'
    monkeypatch.setenv(YAML_NODES.variable, '100')
    with pytest.raises(
        InputError, match=r'more than 100 nodes .*set MANIP_KINEMATICS_MAX_YAML_NODES to raise it'
    ):
        load_yaml(text, 't.yaml')
    monkeypatch.setenv(YAML_NODES.variable, '1000')
    assert len(load_yaml(text, 't.yaml')['a']) == 200
    monkeypatch.setenv(YAML_NODES.variable, 'not a number')
    assert YAML_NODES.value() == YAML_NODES.default


def test_read_bounded_refuses_past_the_limit_and_reads_within_it(tmp_path):
    limit = Limit('size of a test file', 10, 'MANIP_KINEMATICS_TEST_LIMIT', 'bytes')
    small, big = tmp_path / 'small', tmp_path / 'big'
    small.write_bytes(b'0123456789')
    big.write_bytes(b'0123456789x')
    assert read_bounded(small, limit, 'test file') == b'0123456789'
    with pytest.raises(InputError) as info:
        read_bounded(big, limit, 'test file')
    assert str(info.value) == (
        f'test file {big}: 11 bytes, over the limit of 10 bytes (size of a test file; '
        'set MANIP_KINEMATICS_TEST_LIMIT to raise it)'
    )
    with pytest.raises(InputError, match='could not read file'):
        read_bounded(tmp_path / 'missing', limit, 'test file')


def test_a_file_that_grows_past_its_stat_size_is_cut_at_the_limit():
    limit = Limit('size of a test file', 1000, 'MANIP_KINEMATICS_TEST_LIMIT', 'bytes')
    with pytest.raises(InputError, match='more than 1000 bytes, over the limit'):
        read_bounded('/dev/zero', limit, 'device')  # st_size 0, endless content


@pytest.mark.parametrize(
    'value, expected',
    [(10**5000, '<an integer of about 5001 digits>'), ('x' * 10**6, None),
     ([[1] * 10**6] * 3, None), ('short', "'short'")],
    ids=['int of 5001 digits', 'string of 10^6', 'shared lists', 'short'],
)
def test_quote_is_short_whatever_the_value(value, expected):
    text = quote(value)
    assert len(text) <= 60
    if expected is not None:
        assert text == expected


def test_quote_of_a_self_referencing_list_ends():
    cycle: list = []
    cycle.append(cycle)
    assert quote(cycle) == '[[[...]]]'
