"""
`colcon build` installs what `ros2 run` and `ros2 launch` look for.

`ros2 run manip_kinematics <exe>` finds the package through the ament index
(share/ament_index/resource_index/packages/manip_kinematics under a prefix of AMENT_PREFIX_PATH)
and runs lib/manip_kinematics/<exe>. The ros2 CLI is not installable here, so these tests check
that layout after a real colcon build, and run an installed executable from it.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import sysconfig

import pytest

REPO = Path(__file__).resolve().parent.parent
EXECUTABLES = ('kinematics_node', 'kinematics_lifecycle_node', 'joint_state_demo', 'process_bag',
               'trajectory_loads', 'record_outputs', 'urdf_to_yaml', 'identify_payload',
               'propose_payload_poses', 'identify_dynamics',
               'propose_excitation')
BUNDLED = ('angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof', 'ur5e')
BUILD_TIMEOUT_S = 300


@pytest.fixture(scope='module')
def install_prefix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    colcon = shutil.which('colcon') or str(Path(sys.executable).parent / 'colcon')
    if not Path(colcon).exists():
        pytest.skip('colcon is not installed')
    work = tmp_path_factory.mktemp('colcon')
    # Build from a copy so that colcon writes nothing into the checkout.
    source = work / 'src' / 'manip_kinematics'
    shutil.copytree(
        REPO, source, ignore=shutil.ignore_patterns(
            '.git', '.venv*', 'build', 'install', 'log', '__pycache__', '*.egg-info', '*.so')
    )
    result = subprocess.run(
        [colcon, 'build', '--base-paths', str(work / 'src'), '--build-base', str(work / 'build'),
         '--install-base', str(work / 'install')],
        cwd=work, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return work / 'install' / 'manip_kinematics'


def test_colcon_sees_an_ament_python_package() -> None:
    from catkin_pkg.package import parse_package

    package = parse_package(str(REPO / 'package.xml'))
    package.validate()
    assert package.name == 'manip_kinematics'
    assert [e.content for e in package.exports if e.tagname == 'build_type'] == ['ament_python']


def test_build_registers_the_package_in_the_ament_index(install_prefix: Path) -> None:
    marker = (
        install_prefix
        / 'share'
        / 'ament_index'
        / 'resource_index'
        / 'packages'
        / 'manip_kinematics'
    )
    assert marker.is_file()
    assert (install_prefix / 'share' / 'manip_kinematics' / 'package.xml').is_file()


@pytest.mark.parametrize('executable', EXECUTABLES)
def test_build_installs_each_executable_where_ros2_run_looks(
    install_prefix: Path, executable: str
) -> None:
    path = install_prefix / 'lib' / 'manip_kinematics' / executable
    assert path.is_file()
    assert os.access(path, os.X_OK)


def test_build_installs_the_bundled_descriptions_and_params(install_prefix: Path) -> None:
    share = install_prefix / 'share' / 'manip_kinematics'
    for name in BUNDLED:
        assert (share / 'config' / 'robots' / f'{name}.yaml').is_file()
        assert (share / 'urdf' / f'{name}.urdf').is_file()
    assert (share / 'config' / 'kinematics_node.params.yaml').is_file()
    assert (share / 'launch' / 'kinematics.launch.py').is_file()
    assert (share / 'rviz' / 'manip_kinematics.rviz').is_file()
    assert any((share / 'msg_examples').glob('*.yaml'))


def test_installed_package_resolves_bundled_descriptions_from_its_share(
    install_prefix: Path,
) -> None:
    site = next((install_prefix / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install_prefix), PYTHONPATH=str(site))
    code = (
        'import manip_kinematics.model.description as d; '
        "print(d.bundled_config_dir()); print(d.load_description('ur5e').dof)"
    )
    result = subprocess.run(
        [sys.executable, '-c', code], cwd=install_prefix, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    config_dir, dof = result.stdout.split()
    assert Path(config_dir) == install_prefix / 'share' / 'manip_kinematics' / 'config'
    assert dof == '6'


def test_build_installs_the_compiled_kernel_importable_from_the_install(
    install_prefix: Path,
) -> None:
    site = next((install_prefix / 'lib').glob('python3*/site-packages'))
    assert list(
        (site / 'manip_kinematics' / 'compiled').glob('_kernel*.so')
    ), 'colcon build did not install the kernel'
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install_prefix), PYTHONPATH=str(site))
    code = (
        'import manip_kinematics.compiled.kernel as k; '
        'print(k.kernel_available(), k._extension.__file__)'
    )
    result = subprocess.run(
        [sys.executable, '-c', code], cwd=install_prefix, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    available, path = result.stdout.split()
    assert available == 'True'
    assert Path(path).is_relative_to(site)


def test_the_source_folder_beside_its_install_finds_the_built_kernel(install_prefix: Path) -> None:
    # colcon test runs pytest in the source folder, which has no compiled kernel (colcon build
    # puts it into install/ only): the source's modules must still find the installed build.
    source = install_prefix.parent.parent / 'src' / 'manip_kinematics'
    assert not list((source / 'manip_kinematics' / 'compiled').glob('_kernel*.so'))
    site = next((install_prefix / 'lib').glob('python3*/site-packages'))
    # -S: not this venv's editable install of the checkout; numpy from the interpreter's own
    # site-packages, after the source folder and the install, as colcon test orders them.
    paths = [str(source), str(site), sysconfig.get_paths()['purelib'],
             sysconfig.get_paths()['platlib']]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    code = ('import manip_kinematics, manip_kinematics.compiled.kernel as k; '
            'print(k.BUILD_PROBLEM is None, manip_kinematics.__file__, k._extension.__file__)')
    result = subprocess.run([sys.executable, '-S', '-c', code], cwd=source, env=env,
                            capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    assert result.returncode == 0, result.stderr
    available, package, extension = result.stdout.split()
    assert available == 'True'
    assert Path(package).is_relative_to(source)  # the source's modules, the install's kernel
    assert Path(extension).is_relative_to(site)


def test_installed_node_executable_runs_and_rejects_a_broken_description(
    install_prefix: Path, tmp_path: Path
) -> None:
    broken = tmp_path / 'broken.yaml'
    broken.write_text(
        'name: broken\njoints:\n  - {name: j, type: helical, link: {name: l, mass: -1}}\n'
    )
    site = next((install_prefix / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install_prefix), PYTHONPATH=str(site))
    exe = install_prefix / 'lib' / 'manip_kinematics' / 'kinematics_node'
    result = subprocess.run(
        [str(exe), '--ros-args', '-p', f'description:={broken}'],
        env=env, capture_output=True, text=True, timeout=60,
    )
    output = result.stdout + result.stderr
    assert result.returncode != 0
    assert 'joints[0].type' in output and 'joints[0].link.mass' in output
    assert 'Traceback' not in output
