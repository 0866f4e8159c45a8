"""Structured problems (key path, message) and the one error base class of the package."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import manip_kinematics
from manip_kinematics.errors import DescriptionError, ManipKinematicsError, Problem
from manip_kinematics.model.description import load_description, load_description_text
from manip_kinematics.model.urdf import robot_from_urdf
import pytest

#: Exception classes of the package that are not errors a caller sees: the YAML loader's
#: refusal, raised inside PyYAML's composer and turned into an InputError by load_yaml.
INTERNAL = {'manip_kinematics.model.bounded_input.YamlRefused'}


def test_a_problem_renders_its_context_path_and_message():
    problem = Problem('joints[0].link.mass', 'negative mass -1.0')
    assert str(problem) == 'joints[0].link.mass: negative mass -1.0'
    assert str(Problem('', 'no moving joint')) == 'no moving joint'
    seen = problem.within('description', 'arm.yaml')
    assert seen.context == ('description', 'arm.yaml') and seen.path == problem.path
    assert str(seen) == 'description: arm.yaml: joints[0].link.mass: negative mass -1.0'


def test_within_says_a_name_given_twice_in_a_row_once():
    # the parameter robot_description is also the source's name; description is also the path
    assert str(Problem("link 'a'", 'm').within('robot_description', 'robot_description')) == (
        "robot_description: link 'a': m"
    )
    assert str(Problem('description', 'no file').within('description')) == 'description: no file'
    assert str(Problem('description', 'm').within('description', 'a.yaml')) == (
        'description: a.yaml: description: m'
    )


def test_a_description_error_keeps_items_and_their_lines():
    error = DescriptionError([Problem('gravity', 'expected a list'), 'whole'], 'a.yaml')
    assert error.items == [Problem('gravity', 'expected a list'), Problem('', 'whole')]
    assert error.problems == ['gravity: expected a list', 'whole']
    assert str(error) == (
        'invalid robot description a.yaml: 2 problem(s)\n  - gravity: expected a list\n  - whole'
    )


def test_named_puts_the_file_before_problems_inside_it_only(tmp_path):
    broken = tmp_path / 'arm.yaml'
    broken.write_text('name: arm\njoints: 3\n')
    with pytest.raises(DescriptionError) as inside:
        load_description(str(broken))
    assert [str(p) for p in inside.value.named('description')] == [
        f'description: {broken}: joints: expected a non-empty list of joints, got 3'
    ]
    missing = tmp_path / 'none.yaml'
    with pytest.raises(DescriptionError) as whole:
        load_description(str(missing))
    assert not whole.value.located
    (line,) = (str(p) for p in whole.value.named('description'))
    assert line.startswith(f"description: no file '{missing}' and no bundled description")


def test_urdf_problems_carry_the_element_as_their_path():
    urdf = ('<robot name="r"><link name="a"/><link name="b"><inertial><mass value="-1"/>'
            '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
            '<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(DescriptionError) as info:
        robot_from_urdf(urdf, 'a', 'b', source='robot_description')
    (problem,) = info.value.items
    assert problem == Problem("link 'b'", '<inertial> mass is negative (-1.0)')
    assert [str(p) for p in info.value.named('robot_description')] == [
        "robot_description: link 'b': <inertial> mass is negative (-1.0)"
    ]


def test_yaml_problems_keep_their_key_path():
    with pytest.raises(DescriptionError) as info:
        load_description_text('name: r\njoints: [{name: j, type: screw, link: {name: l}}]\n')
    assert info.value.items == [
        Problem('joints[0].type', "unknown joint type 'screw' (expected revolute or prismatic)")
    ]


def _package_exceptions() -> list[type[BaseException]]:
    found = []
    for info in pkgutil.walk_packages(manip_kinematics.__path__, 'manip_kinematics.'):
        if info.name.rsplit('.', 1)[-1].startswith('_'):
            continue
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if (inspect.isclass(value) and issubclass(value, Exception)
                    and not issubclass(value, Warning)
                    and value.__module__ == info.name and not name.startswith('_')):
                found.append(value)
    return found


def test_every_public_error_of_the_package_derives_from_one_base_class():
    exceptions = _package_exceptions()
    names = {f'{e.__module__}.{e.__qualname__}' for e in exceptions}
    # the scan sees errors of every layer: core, kernel, node parameters, tools
    assert {'manip_kinematics.errors.DescriptionError',
            'manip_kinematics.compiled.kernel.KernelUnavailable',
            'manip_kinematics.ros.params.ParameterError',
            'manip_kinematics.tools.common.ToolError'} <= names
    stray = sorted(names - INTERNAL - {
        f'{e.__module__}.{e.__qualname__}' for e in exceptions
        if issubclass(e, ManipKinematicsError)
    })
    assert stray == []
