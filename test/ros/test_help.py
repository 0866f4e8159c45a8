"""
``--help`` of every installed console script: usage on stdout, exit 0, nothing started.

Each script's ``main`` is loaded from the installed distribution's entry points, as the
console-script wrapper loads it, and run in a subprocess with ``sys.argv`` set to the help flag;
there ``rclpy.init`` and ``Node.__init__`` are replaced by a guard that ends the process with
:data:`STARTED`, so a script that starts a node (or even initialises rclpy) fails the test. The
node executables' help must name every parameter that the node, started for real in the test's
own Context, declares, with the default it declares.
"""

from __future__ import annotations

import functools
from importlib.metadata import distribution
import os
import subprocess
import sys
from typing import Any

from manip_kinematics.ros.demo import JointStateDemo
from manip_kinematics.ros.lifecycle_node import KinematicsLifecycleNode
from manip_kinematics.ros.node import KinematicsNode
import pytest

pytestmark = pytest.mark.ros

#: Exit status of a help run that reached rclpy.init or a Node.
STARTED = 71
#: Upper bound of one help run (s): imports only, on a loaded 2-core machine.
HELP_TIMEOUT_S = 60.0
#: Widest line of a node's help (the package's line length).
TERMINAL_COLUMNS = 99
#: The script run in the subprocess: the guard, then the entry point as its wrapper calls it.
RUNNER = f"""
import sys
from importlib.metadata import distribution

import rclpy
import rclpy.node


def started(*args, **kwargs):
    print('a node was started', file=sys.stderr)
    raise SystemExit({STARTED})


rclpy.init = started
rclpy.node.Node.__init__ = started
name, flag = sys.argv[1:]
(point,) = [e for e in distribution('manip_kinematics').entry_points
            if e.group == 'console_scripts' and e.name == name]
sys.argv = [name, flag]
sys.exit(point.load()())
"""
#: The executables whose settings are ROS parameters, and the node class each one runs.
NODES: dict[str, type] = {
    'kinematics_node': KinematicsNode,
    'kinematics_lifecycle_node': KinematicsLifecycleNode,
    'joint_state_demo': JointStateDemo,
}


def console_scripts() -> list[str]:
    """Return the names of the installed distribution's console scripts."""
    return sorted({e.name for e in distribution('manip_kinematics').entry_points
                   if e.group == 'console_scripts'})


@functools.cache
def run_help(name: str, flag: str = '--help') -> subprocess.CompletedProcess[str]:
    """Run ``name``'s main with ``flag`` under the guard (once per name and flag)."""
    return subprocess.run([sys.executable, '-c', RUNNER, name, flag], capture_output=True,
                          text=True, timeout=HELP_TIMEOUT_S, env=dict(os.environ),
                          stdin=subprocess.DEVNULL)


def declared(ros: Any, node_type: type) -> dict[str, Any]:
    """Return the parameters a node of ``node_type`` declares, by name, with their values."""
    node = ros.add(node_type(context=ros.context, namespace=ros.namespace))
    names = node.list_parameters([], 0).names
    return {name: node.get_parameter(name).value for name in names}


def test_the_installed_scripts_are_the_ones_this_test_knows() -> None:
    assert set(NODES) <= set(console_scripts())


def test_the_guard_catches_a_script_that_starts_a_node() -> None:
    result = run_help('kinematics_node', '--ros-args')  # not help: it starts
    assert result.returncode == STARTED, result.stdout + result.stderr
    assert 'a node was started' in result.stderr


@pytest.mark.parametrize('name', console_scripts())
def test_help_prints_the_usage_and_exits_0_without_starting_anything(name) -> None:
    result = run_help(name)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith('usage: '), result.stdout[:200]
    assert name in result.stdout.splitlines()[0]


@pytest.mark.parametrize('name', sorted(NODES))
def test_node_h_is_help_too(name) -> None:
    result = run_help(name, '-h')
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout == run_help(name).stdout


@pytest.mark.parametrize('name', sorted(NODES))
def test_node_help_names_every_declared_parameter_with_its_default(ros, name) -> None:
    text = run_help(name).stdout
    assert '--ros-args' in text and '-p NAME:=VALUE' in text and '--params-file' in text
    parameters = declared(ros, NODES[name])
    assert 'description' in parameters and 'use_sim_time' in parameters
    for parameter, value in parameters.items():
        if parameter.startswith('payload.'):  # the default is the description's: a note says so
            assert f'  {parameter} (default ' in text, parameter
        else:
            assert f'  {parameter} (default {value!r}' in text, parameter
    if name != 'joint_state_demo':
        assert "payload.*: the defaults shown are a massless payload's" in text


def test_node_help_lines_fit_in_a_terminal() -> None:
    for name in sorted(NODES):
        lines = run_help(name).stdout.splitlines()
        assert [line for line in lines if len(line) > TERMINAL_COLUMNS] == [], name
