"""
scripts/build_tf2_msgs.py, the step of setup.sh that gives a wheel venv tf2_msgs.

The install is made into a temporary folder standing for the venv (its prefix and its
site-packages), never into the environment running the tests; a fresh interpreter that reads the
folder's ``.pth`` file, as the venv's site module does, then round-trips a TFMessage through
rclpy's serializer. The refusals touch nothing: a folder of the install's name that the script did
not make, an interpreter that is not a venv's, and a tf2_msgs that imports from elsewhere.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest
from support.tf2_msgs_build import BUILD

#: Upper bound of a build on a loaded 2-core machine (s), or of a refusal.
BUILD_TIMEOUT_S = 600
#: A fresh interpreter reads the .pth file of SITE (argv[1]) and round-trips a TFMessage.
ROUND_TRIP = """
import site
import sys

before = list(sys.path)
site.addsitedir(sys.argv[1])  # what its .pth file adds goes first: ahead of a venv's own tf2_msgs
sys.path[:0] = [p for p in sys.path if p not in before]
from geometry_msgs.msg import TransformStamped
from rclpy.serialization import deserialize_message, serialize_message
import tf2_msgs
from tf2_msgs.msg import TFMessage

sent = TFMessage(transforms=[TransformStamped(child_frame_id='tool0_gripper')])
sent.transforms[0].transform.translation.z = 0.25
back = deserialize_message(serialize_message(sent), TFMessage)
print(tf2_msgs.__file__)
print(back.transforms[0].child_frame_id, back.transforms[0].transform.translation.z)
"""


@pytest.mark.slow
def test_an_install_is_imported_through_its_path_file_by_a_fresh_interpreter(tmp_path) -> None:
    build = BUILD
    prefix, site = tmp_path / 'venv', tmp_path / 'venv' / 'site-packages'
    python = build.install(prefix, site)
    assert (site / build.PATH_FILE).read_text() == f'{python}\n'
    assert not (prefix / build.INSTALL_FOLDER / 'generated').exists()  # sources removed
    result = subprocess.run([sys.executable, '-c', ROUND_TRIP, str(site)], capture_output=True,
                            text=True, timeout=BUILD_TIMEOUT_S, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    origin, values = result.stdout.splitlines()
    assert Path(origin).is_relative_to(prefix / build.INSTALL_FOLDER)
    assert values == 'tool0_gripper 0.25'
    build.install(prefix, site)  # its own earlier build is replaced
    assert (site / build.PATH_FILE).read_text() == f'{python}\n'


def test_a_folder_the_script_did_not_make_is_refused_untouched(tmp_path) -> None:
    build = BUILD
    folder = tmp_path / build.INSTALL_FOLDER
    folder.mkdir()
    (folder / 'theirs.txt').write_text('someone else')
    with pytest.raises(build.BuildError, match='exists and was not made by this script'):
        build.install(tmp_path, tmp_path / 'site-packages')
    assert [p.name for p in folder.iterdir()] == ['theirs.txt']
    assert not (tmp_path / 'site-packages').exists()


def test_a_python_that_is_not_a_venvs_is_refused_writing_nothing(
        tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(sys, 'prefix', str(tmp_path))  # every path the script writes derives
    monkeypatch.setattr(sys, 'base_prefix', str(tmp_path))  # from the prefix: all in tmp_path
    assert BUILD.main(['--install']) == 1
    assert "is not a virtual environment's python: nothing is installed into it" in \
        capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_tf2_msgs_importable_from_elsewhere_is_left_alone(tmp_path, monkeypatch, capsys) -> None:
    apt = tmp_path / 'opt_ros' / 'tf2_msgs'
    apt.mkdir(parents=True)
    (apt / '__init__.py').write_text('')
    monkeypatch.syspath_prepend(str(apt.parent))
    for name in ('tf2_msgs', 'tf2_msgs.msg'):  # one imported by an earlier test is forgotten
        monkeypatch.delitem(sys.modules, name, raising=False)
    venv = tmp_path / 'venv'
    monkeypatch.setattr(sys, 'prefix', str(venv))
    assert BUILD.main(['--install']) == 0
    assert f'tf2_msgs is already importable from {apt}: nothing built' in capsys.readouterr().out
    assert not venv.exists()
