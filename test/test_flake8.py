"""
ament_flake8 on the whole package, with ROS Jazzy's settings.

The check is the one ``ros2 pkg create --build-type ament_python`` writes (ros2/ros2cli, jazzy:
ros2pkg/resource/ament_python/test_flake8.py.em): ``main_with_errors(argv=[])`` lints every
``.py`` file under the working directory (folders starting with ``.`` or ``_`` are skipped) with
ament_flake8's own ``configuration/ament_flake8.ini`` (line length 99, google import order,
single quotes, pydocstyle's ament convention). The package root is made the working directory, as
``colcon test`` has it, so the result does not depend on where pytest was started.
"""

import os
from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

PACKAGE = Path(__file__).resolve().parent.parent


@pytest.fixture
def in_package(monkeypatch):
    monkeypatch.chdir(PACKAGE)


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(in_package):
    rc, errors = main_with_errors(argv=[])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)


def test_the_settings_are_ament_flake8s_own(tmp_path, monkeypatch):
    """A project config cannot relax them: a 100-column line fails, a 99-column one passes."""
    (tmp_path / 'setup.cfg').write_text('[flake8]\nmax-line-length = 200\nignore = E501,Q000\n')
    (tmp_path / 'fits.py').write_text("VALUE = '" + 'x' * 89 + "'\n")  # 99 columns
    (tmp_path / 'long.py').write_text("VALUE = '" + 'x' * 90 + "'\n")  # 100 columns
    (tmp_path / 'quotes.py').write_text('VALUE = "x"\n')
    monkeypatch.chdir(tmp_path)
    rc, errors = main_with_errors(argv=[])
    assert rc == 1
    found = sorted((os.path.basename(e.split(':')[0]), e.split(' ')[1]) for e in errors)
    assert found == [('long.py', 'E501'), ('quotes.py', 'Q000')], errors
