"""
ament_pep257 on the whole package, with ROS Jazzy's settings.

The check is the one ``ros2 pkg create --build-type ament_python`` writes (ros2/ros2cli, jazzy:
ros2pkg/resource/ament_python/test_pep257.py.em): ``main(argv=['.', 'test'])`` checks every
``.py`` file under the working directory with pydocstyle's ``ament`` convention (all checks but
D100-D107, D203, D212 and D404). The package root is made the working directory, as ``colcon
test`` has it.
"""

from pathlib import Path

from ament_pep257.main import main
import pytest

PACKAGE = Path(__file__).resolve().parent.parent


@pytest.fixture
def in_package(monkeypatch):
    monkeypatch.chdir(PACKAGE)


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(in_package):
    rc = main(argv=['.', 'test'])
    assert rc == 0, 'Found code style errors / warnings'


def test_the_convention_is_ament_whatever_the_config_says(tmp_path, monkeypatch, capsys):
    """The ament convention holds against a project config: D213 and D400 fail, D100 is off."""
    (tmp_path / 'setup.cfg').write_text('[pydocstyle]\nconvention = google\nadd-ignore = D400\n')
    clean = 'def f():\n    """\n    Return one.\n\n    Body.\n    """\n'  # and no module docstring
    (tmp_path / 'clean.py').write_text(clean)
    (tmp_path / 'd213.py').write_text('def f():\n    """Return one.\n\n    Body.\n    """\n')
    (tmp_path / 'd400.py').write_text('def f():\n    """Return one"""\n')
    monkeypatch.chdir(tmp_path)
    assert main(argv=['.']) == 1
    found = sorted({(Path(line.split(':')[0]).name, line.split(': ')[1])
                    for line in capsys.readouterr().err.splitlines() if ': D' in line})
    assert found == [('d213.py', 'D213'), ('d400.py', 'D400'), ('d400.py', 'D415')], found
