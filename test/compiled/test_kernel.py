"""
The compiled kernel (``compiled/*.c``) against the reference, the numpy core and Pinocchio.

The kernel's reactions are the paper's backward pass link by link; the numpy core sums a
pseudo-inertia; Pinocchio runs RNEA; ``method/reference.py`` states the method line by line.
Checked: every output of ``compute_outputs`` to 1e-12 on random chains (revolute only, prismatic
only, mixed, DH rows, with and without payloads, run-time payload overrides, any gravity
direction) and on the bundled arms; to the reference's tolerance against ``reference.compute``;
to 1e-9 against Pinocchio; the buffer layout (``layout.h``, read by ``OutputLayout``); bad
arguments; objects initialised once; the ``make_computer`` switch, with the joint limit; an
optional build without a compiler; the compiled Savitzky-Golay update against
``CausalSavitzkyGolay`` step by step.

CI builds the extension (scripts/setup.sh), so a missing build FAILS these tests, it does not
skip them.
"""

from __future__ import annotations

import array
import os
from pathlib import Path
import shutil
import subprocess
import sys
import sysconfig
from typing import Any
import zlib

from manip_kinematics.compiled import kernel
from manip_kinematics.compiled.kernel import (
    CompiledCausalSavitzkyGolay,
    FitStatus,
    GRIPPER_FIELDS,
    Kernel,
    layout_rows,
    make_computer,
    OutputLayout,
    REACTION_FIELDS,
    read_layout_header,
)
from manip_kinematics.method import reference as paper
from manip_kinematics.method.external import (
    chain_frames,
    estimate_external_wrench,
    gripper_jacobian,
)
from manip_kinematics.method.outputs import compute_outputs, Outputs, WrenchFrame
from manip_kinematics.model.description import (
    bundled_descriptions,
    load_description,
    RigidBody,
    Robot,
    robot_from_dict,
)
from manip_kinematics.stream.estimation import CausalSavitzkyGolay
import numpy as np
import pytest
from support.external_pinocchio import pin_efforts
from support.random_chains import (
    random_chain,
    random_chain_dict,
    random_inertia,
    random_states,
    seven_joint_chain,
)
from support.reference_pinocchio import build, reference

REPO = Path(__file__).resolve().parents[2]
CORE_TOLERANCE = 1e-12
"""Kernel against the numpy core: the same equations up to rounding (values up to a few hundred
N m; the largest difference seen is below 1e-12 absolute)."""
PINOCCHIO_TOLERANCE = 1e-9
"""Absolute agreement with Pinocchio, as in the other core tests."""
REFERENCE_TOLERANCE = 1e-10
"""Absolute agreement with ``method/reference.py`` (its loops and Rodrigues matrices round
differently), as the numpy core is held to it in test/method/test_reference.py."""


def _dh_chain(seed: int, dof: int) -> Robot:
    """
    Return a random chain placed by DH rows (theta offsets, alpha != 0).

    Its link data are rotated by the loader; revolute and prismatic joints, a payload and a
    random gravity.
    """
    data = random_chain_dict(seed, dof)
    rng = np.random.default_rng(seed + 1)
    for joint in data['joints']:
        del joint['origin'], joint['axis']
        a, d = rng.uniform(-0.4, 0.4, size=2)
        alpha, theta = rng.uniform(-np.pi, np.pi, size=2)
        joint['dh'] = {'a': float(a), 'alpha': float(alpha), 'd': float(d), 'theta': float(theta)}
    return robot_from_dict(data, f'dh_chain({seed})')


def _payload(seed: int) -> RigidBody:
    rng = np.random.default_rng(seed)
    mass = float(rng.uniform(0.3, 3.0))
    return RigidBody(mass, rng.uniform(-0.1, 0.1, 3), random_inertia(rng, mass))


ROBOTS: list[tuple[str, Robot]] = [
    *((name, load_description(name)) for name in bundled_descriptions()),
    ('seven_joint', seven_joint_chain()),
    *((f'mixed_{s}', random_chain(s, dof=1 + s % 7)) for s in range(500, 514)),
    *((f'revolute_{s}', random_chain(s, dof=6, prismatic_fraction=0.0, mixed=False))
      for s in range(520, 524)),
    *((f'prismatic_{s}', random_chain(s, dof=3, prismatic_fraction=1.0, mixed=False))
      for s in range(530, 533)),
    *((f'no_payload_{s}', random_chain(s, dof=5, payload=False)) for s in range(540, 543)),
    ('zero_gravity', random_chain(550, dof=6, gravity=(0.0, 0.0, 0.0))),
    *((f'dh_{s}', _dh_chain(s, dof=2 + s % 6)) for s in range(560, 566)),
]
ROBOT_IDS = [name for name, _ in ROBOTS]


def _fields(outputs: Outputs) -> dict[str, np.ndarray]:
    values = {name: getattr(outputs.gripper, name) for name in GRIPPER_FIELDS}
    values.update({name: getattr(outputs.reactions, name) for name in REACTION_FIELDS})
    return values


def _assert_close(ours: Outputs, expected: Outputs, tolerance: float, context: object) -> None:
    theirs = _fields(expected)
    for name, value in _fields(ours).items():
        assert value.shape == theirs[name].shape, (context, name)
        error = float(np.max(np.abs(value - theirs[name])))
        assert error < tolerance, (context, name, error)


def test_the_compiled_kernel_is_built() -> None:
    """CI builds the extension: a missing or stale build is a failure, with the reason."""
    assert kernel.kernel_available(), kernel.BUILD_PROBLEM
    assert kernel.BUILD_PROBLEM is None


def test_the_robots_cover_every_kind_of_chain() -> None:
    kinds = [{j.type.value for j in robot.joints} for _, robot in ROBOTS]
    assert {'revolute'} in kinds and {'prismatic'} in kinds and {'revolute', 'prismatic'} in kinds
    assert any(robot.payload.mass == 0.0 for _, robot in ROBOTS)
    assert any(robot.payload.mass > 0.0 for _, robot in ROBOTS)
    assert any(not np.any(robot.gravity) for _, robot in ROBOTS)
    assert any(abs(robot.gravity[0]) > 1.0 for _, robot in ROBOTS)  # not only along z
    assert {robot.dof for _, robot in ROBOTS} >= set(range(1, 8))


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_kernel_equals_the_numpy_core_one_sample_at_a_time(name: str, robot: Robot) -> None:
    states = random_states(robot, seed=zlib.crc32(name.encode()), samples=8, speed=3.0, accel=8.0)
    override = _payload(zlib.crc32(name.encode()) + 1)
    for payload in (None, override):
        computer = Kernel(robot, payload)
        out = computer.layout.new_buffer()
        for k in range(states.q.shape[0]):
            q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
            computer.compute(q, qd, qdd, out)
            expected = compute_outputs(robot, q, qd, qdd, payload)
            context = (name, payload is None, k)
            _assert_close(computer.layout.unpack(out), expected, CORE_TOLERANCE, context)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS[::3], ids=ROBOT_IDS[::3])
def test_kernel_over_many_samples_equals_the_numpy_batch_path(name: str, robot: Robot) -> None:
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 2, samples=300)
    computer = Kernel(robot)
    ours = computer.outputs(states.q, states.qd, states.qdd)
    expected = compute_outputs(robot, states.q, states.qd, states.qdd)
    _assert_close(ours, expected, CORE_TOLERANCE, name)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_kernel_matches_pinocchio(name: str, robot: Robot) -> None:
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 3, samples=3)
    override = _payload(zlib.crc32(name.encode()) + 4)
    for payload in (None, override):
        arm = build(robot, payload)
        computer = Kernel(robot, payload)
        for k in range(3):
            result = computer.outputs(states.q[k], states.qd[k], states.qdd[k])
            expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
            for field in (*GRIPPER_FIELDS[1:], *REACTION_FIELDS):
                source = result.gripper if field in GRIPPER_FIELDS else result.reactions
                error = float(np.max(np.abs(getattr(source, field)[0] - getattr(expected, field))))
                assert error < PINOCCHIO_TOLERANCE, (name, payload is None, k, field, error)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_kernel_equals_the_reference_implementation(name: str, robot: Robot) -> None:
    """
    Every output of the kernel equals ``reference.compute``, the paper's method line by line.

    With the description's payload and a run-time one; the gripper pose included.
    """
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 5, samples=3, speed=3.0,
                           accel=8.0)
    override = _payload(zlib.crc32(name.encode()) + 6)
    for payload in (None, override):
        computer = Kernel(robot, payload)
        out = computer.layout.new_buffer()
        for k in range(3):
            q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
            computer.compute(q, qd, qdd, out)
            ours = _fields(computer.layout.unpack(out))
            expected = paper.compute(robot, q, qd, qdd, payload)
            for field, value in ours.items():
                error = float(np.max(np.abs(value[0] - getattr(expected, field))))
                assert error < REFERENCE_TOLERANCE, (name, payload is None, k, field, error)


def test_the_gripper_pose_is_the_forward_kinematics() -> None:
    robot = seven_joint_chain()
    states = random_states(robot, seed=11, samples=4)
    result = Kernel(robot).outputs(states.q, states.qd, states.qdd)
    arm = build(robot)
    import pinocchio as pin

    for k in range(4):
        pin.framesForwardKinematics(arm.model, arm.data, states.q[k])
        expected = arm.data.oMf[arm.gripper_frame].homogeneous
        assert np.max(np.abs(result.gripper.pose[k] - expected)) < PINOCCHIO_TOLERANCE


def test_layout_offsets_are_the_documented_ones() -> None:
    layout = OutputLayout(7)
    fields = layout.slices()
    assert layout.size == 40 + 13 * 7
    assert fields['pose'] == (slice(0, 16), (4, 4))
    assert fields['velocity'][0] == slice(16, 19) and fields['epsilon_local'][0] == slice(37, 40)
    assert fields['force'] == (slice(40, 61), (7, 3))
    assert fields['moment_local'][0] == slice(40 + 63, 40 + 84)
    assert fields['effort'] == (slice(40 + 84, 40 + 91), (7,))
    covered = sorted(i for cut, _ in fields.values() for i in range(layout.size)[cut])
    assert covered == list(range(layout.size))  # every value belongs to exactly one field


def test_the_layout_is_read_from_the_header_the_module_is_built_from() -> None:
    """``layout.h`` is the one statement: the module exports its rows, the layout reads them."""
    rows = read_layout_header()
    assert rows == layout_rows()  # the built module's OUTPUT_FIELDS
    assert [row[0] for row in rows] == list(GRIPPER_FIELDS + REACTION_FIELDS)
    native = Kernel(load_description('ur5e')).native
    assert native.size == OutputLayout(native.dof).size  # what the C side writes per sample


def test_a_header_without_layout_rows_is_refused_naming_the_file(tmp_path: Path) -> None:
    header = tmp_path / 'layout.h'
    header.write_text('/* no rows */\n')
    with pytest.raises(ValueError, match=r'layout\.h: no LAYOUT_FIELDS rows'):
        read_layout_header(header)


def test_pack_then_unpack_returns_the_outputs() -> None:
    robot = load_description('ur5e')
    states = random_states(robot, seed=3, samples=5)
    expected = compute_outputs(robot, states.q, states.qd, states.qdd)
    layout = OutputLayout(robot.dof)
    buffer = layout.new_buffer(5)
    layout.pack(expected, buffer)
    _assert_close(layout.unpack(buffer), expected, 1e-300, 'round trip')


def test_wrench_slices_pick_the_chosen_axes() -> None:
    layout = OutputLayout(3)
    fields = layout.slices()
    local = (fields['force_local'][0], fields['moment_local'][0])
    assert layout.wrench_slices(WrenchFrame.LINK) == local
    assert layout.wrench_slices(WrenchFrame.BASE) == (fields['force'][0], fields['moment'][0])


def test_unpacked_outputs_do_not_alias_the_buffer_and_calls_do_not_interfere() -> None:
    robot = seven_joint_chain()
    states = random_states(robot, seed=9, samples=2)
    computer = Kernel(robot)
    out = computer.layout.new_buffer()
    computer.compute(states.q[0], states.qd[0], states.qdd[0], out)
    first = computer.layout.unpack(out)
    computer.compute(states.q[1], states.qd[1], states.qdd[1], out)
    second = computer.layout.unpack(out)
    for k, result in enumerate((first, second)):
        expected = compute_outputs(robot, states.q[k], states.qd[k], states.qdd[k])
        _assert_close(result, expected, CORE_TOLERANCE, k)
    # two kernels of one robot own separate buffers: one's call leaves the other's results alone
    other = Kernel(robot)
    other_out = other.layout.new_buffer()
    other.compute(states.q[0], states.qd[0], states.qdd[0], other_out)
    computer.compute(states.q[1], states.qd[1], states.qdd[1], out)
    _assert_close(other.layout.unpack(other_out), first, 1e-300, 'separate workspaces')


def test_any_float64_buffer_is_accepted_not_only_numpy() -> None:
    robot = load_description('angular_3dof')
    computer = Kernel(robot)
    q, qd, qdd = [0.3, -0.4, 0.5], [1.0, 0.5, -0.2], [0.1, 2.0, -1.0]
    out = array.array('d', bytes(8 * computer.layout.size))
    computer.compute(array.array('d', q), array.array('d', qd), array.array('d', qdd), out)
    expected = compute_outputs(robot, np.array(q), np.array(qd), np.array(qdd))
    _assert_close(computer.layout.unpack(np.array(out)), expected, CORE_TOLERANCE, 'array.array')


def test_bad_arguments_raise_naming_the_argument() -> None:
    robot = load_description('ur5e')
    computer = Kernel(robot)
    good, out = np.zeros(6), computer.layout.new_buffer()
    with pytest.raises(ValueError, match=r'qd: expected 6 values, got 5'):
        computer.compute(good, np.zeros(5), good, out)
    with pytest.raises(ValueError, match=r'out: expected 118 values'):
        computer.compute(good, good, good, np.zeros(117))
    with pytest.raises(TypeError, match=r'q: expected float64 items'):
        computer.compute(np.zeros(6, dtype=np.float32), good, good, out)
    with pytest.raises(TypeError, match=r'qdd: expected a C-contiguous float64 array'):
        computer.compute(good, good, np.zeros(12)[::2], out)
    with pytest.raises(TypeError, match=r'qd: expected a C-contiguous float64 array, got list'):
        computer.compute(good, [0.0] * 6, good, out)
    read_only = computer.layout.new_buffer()
    read_only.flags.writeable = False
    with pytest.raises(TypeError, match=r'out: expected a C-contiguous writable'):
        computer.compute(good, good, good, read_only)
    with pytest.raises(TypeError, match=r'takes 4 arguments'):
        computer.compute(good, good, good)  # type: ignore[call-arg]
    three, two = np.zeros((3, 6)), np.zeros((2, 6))
    mismatch = r'qdd: expected 6 values per sample for the samples of q'
    with pytest.raises(ValueError, match=mismatch):
        computer.compute_many(three, three, two, computer.layout.new_buffer(3))
    assert not np.any(out)  # nothing was written by a refused call


def test_make_computer_numpy_and_compiled_paths_agree() -> None:
    robot = seven_joint_chain()
    payload = _payload(77)
    states = random_states(robot, seed=21, samples=3)
    compiled = make_computer(robot, payload, WrenchFrame.BASE, prefer='compiled')
    numpy_path = make_computer(robot, payload, WrenchFrame.BASE, prefer='numpy')
    auto = make_computer(robot, payload, WrenchFrame.BASE)
    assert (compiled.path, numpy_path.path, auto.path) == ('compiled', 'numpy', 'compiled')
    assert numpy_path.reason == 'numpy core requested' and auto.reason == 'compiled kernel built'
    assert compiled.layout == numpy_path.layout and compiled.wrench_frame is WrenchFrame.BASE
    for k in range(3):
        args = states.q[k], states.qd[k], states.qdd[k]
        expected = compute_outputs(robot, *args, payload)
        a, b = compiled.layout.new_buffer(), numpy_path.layout.new_buffer()
        compiled(*args, a)
        numpy_path(*args, b)
        _assert_close(compiled.layout.unpack(a), expected, CORE_TOLERANCE, ('compiled', k))
        _assert_close(numpy_path.layout.unpack(b), expected, 1e-300, ('numpy', k))
        _assert_close(auto.outputs(*args), expected, CORE_TOLERANCE, ('auto', k))


def _long_chain(dof: int) -> Robot:
    """Return a chain of ``dof`` revolute joints (alternating axes, 1 cm links, 0.1 kg each)."""
    data = random_chain_dict(1, 1)
    data['joints'] = [
        {'name': f'j{k}', 'type': 'revolute', 'axis': [0.0, k % 2, 1 - k % 2],
         'origin': {'xyz': [0.0, 0.0, 0.01], 'rpy': [0.0, 0.0, 0.0]},
         'link': {'name': f'link{k}', 'mass': 0.1, 'com': [0.0, 0.0, 0.005],
                  'inertia': {'ixx': 1e-5, 'iyy': 1e-5, 'izz': 1e-5}}}
        for k in range(dof)]
    return robot_from_dict(data, f'long_chain({dof})')


@pytest.mark.slow  # a 4097-joint description takes several seconds to load and plan
def test_a_chain_over_the_kernel_s_joint_limit_falls_back_to_numpy_or_is_refused() -> None:
    """
    A chain of more joints than the kernel takes (4096): ``auto`` takes the numpy core, says why.

    ``compiled`` is refused with the reason, and ``Kernel`` itself too (not a bare ValueError of
    the C argument check).
    """
    limit = kernel.max_joints()
    assert limit == 4096
    robot = _long_chain(limit + 1)
    auto = make_computer(robot)
    reason = f'the compiled kernel takes at most {limit} joints, {robot.name} has {limit + 1}'
    assert auto.path == 'numpy' and auto.reason == reason
    with pytest.raises(kernel.KernelUnavailable, match=f'compiled kernel requested, but {reason}'):
        make_computer(robot, prefer='compiled')
    with pytest.raises(kernel.KernelUnavailable, match='at most 4096 joints'):
        Kernel(robot)
    q = np.full(robot.dof, 0.01)
    assert np.isfinite(auto.outputs(q, q, q).reactions.effort).all()  # the numpy core takes it


def test_make_computer_without_a_build_falls_back_or_refuses(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    robot = load_description('ur5e')
    monkeypatch.setattr(kernel, '_extension', None)
    monkeypatch.setattr(kernel, 'BUILD_PROBLEM', "compiled kernel not built: No module named 'x'")
    auto = make_computer(robot)
    assert auto.path == 'numpy' and auto.reason == "compiled kernel not built: No module named 'x'"
    refusal = r"compiled kernel requested, but .*No module named 'x'"
    with pytest.raises(kernel.KernelUnavailable, match=refusal):
        make_computer(robot, prefer='compiled')
    with pytest.raises(kernel.KernelUnavailable, match=r"No module named 'x'"):
        Kernel(robot)
    unknown = r"prefer: expected one of auto, numpy, compiled, got 'fast'"
    with pytest.raises(ValueError, match=unknown):
        make_computer(robot, prefer='fast')


def _run_python(code: str, cwd: Path, package_dir: Path) -> subprocess.CompletedProcess[str]:
    """
    ``python -S -c code`` in ``cwd`` importing the package from ``package_dir`` only.

    No site processing, so the editable install's finder (which would supply ``_kernel`` from the
    checkout) is not loaded; numpy and PyYAML come from the interpreter's site-packages.
    """
    paths = [str(package_dir), sysconfig.get_paths()['purelib'], sysconfig.get_paths()['platlib']]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    return subprocess.run([sys.executable, '-S', '-c', code], capture_output=True, text=True,
                          timeout=120, cwd=cwd, env=env)


def test_a_stale_build_is_refused_with_the_reason(tmp_path: Path) -> None:
    fake = tmp_path / 'manip_kinematics'
    shutil.copytree(REPO / 'manip_kinematics', fake,
                    ignore=shutil.ignore_patterns('*.so', '__pycache__'))
    # a module of the right name, of another ABI
    (fake / 'compiled' / '_kernel.py').write_text('ABI = 0\n')
    result = _run_python(
        'import manip_kinematics.compiled.kernel as k; '
        'print(k.kernel_available()); print(k.BUILD_PROBLEM)',
        tmp_path, tmp_path,
    )
    assert result.returncode == 0, result.stderr
    available, problem = result.stdout.strip().split('\n')
    assert available == 'False'
    assert f'stale (ABI 0, expected {kernel.KERNEL_ABI})' in problem and 'rebuild' in problem


def test_the_build_succeeds_without_a_compiler_and_the_package_runs_numpy(tmp_path: Path) -> None:
    source = tmp_path / 'src'
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(
        '.git', '.venv', 'build', 'install', 'log', '__pycache__', '*.egg-info', '*.so', 'test',
        'bench'))
    result = subprocess.run(
        [sys.executable, 'setup.py', 'build', '--build-base', str(tmp_path / 'build')],
        cwd=source, capture_output=True, text=True, timeout=300,
        env=dict(os.environ, CC='/bin/false', LDSHARED='/bin/false'),
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert 'building extension "manip_kinematics.compiled._kernel" failed' in output  # the warning
    lib = next((tmp_path / 'build').glob('lib*'))
    assert (lib / 'manip_kinematics' / 'compiled' / 'kernel.py').is_file()
    assert not list(lib.rglob('_kernel*.so'))
    code = (
        'from manip_kinematics.compiled.kernel import make_computer, kernel_available; '
        'from manip_kinematics.model.description import load_description; '
        f"c = make_computer(load_description({str(REPO / 'config' / 'robots' / 'ur5e.yaml')!r})); "
        'print(kernel_available(), c.path, c.reason)'
    )
    run = _run_python(code, tmp_path, lib)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith('False numpy compiled kernel not built:'), run.stdout


def _native_arguments(robot: Robot) -> list[Any]:
    """Return the compiled ``Kernel``'s constructor arguments for ``robot`` (no payload)."""
    kinds = bytes(1 if j.type.value == 'prismatic' else 0 for j in robot.joints)
    bodies = [j.link.body for j in robot.joints]
    return [kinds, *(np.ascontiguousarray(x, dtype=np.float64) for x in (
        [j.origin for j in robot.joints], [j.axis for j in robot.joints],
        [b.mass for b in bodies], [b.com for b in bodies], [b.inertia for b in bodies],
        robot.gripper.origin, robot.gravity))]


def test_a_kernel_is_initialised_once() -> None:
    """
    ``__init__`` again on a kernel is refused: a fast path holds buffers sized by the first call.

    Before, re-initialising a 2-joint kernel as a 7-joint one made the next fast-path push write
    past the fast path's work buffer. The refused call changes nothing.
    """
    small, large = load_description('cartesian_3dof'), seven_joint_chain()
    native = kernel.extension().Kernel(*_native_arguments(small))
    with pytest.raises(TypeError, match='Kernel is initialised once: make a new one'):
        native.__init__(*_native_arguments(large))
    assert native.dof == small.dof and native.size == OutputLayout(small.dof).size
    wrapped = Kernel(small)
    with pytest.raises(TypeError, match='Kernel is initialised once: make a new one'):
        wrapped.__init__(large)  # type: ignore[misc]
    assert wrapped.robot is small and wrapped.native.dof == small.dof
    q = np.array([0.1, 0.2, 0.3])
    _assert_close(wrapped.outputs(q, q, q), compute_outputs(small, q, q, q), CORE_TOLERANCE,
                  'after the refused __init__')


def test_a_compiled_fit_is_initialised_once() -> None:
    native = kernel.extension().CausalFit(2, 5, 2)
    with pytest.raises(TypeError, match='CausalFit is initialised once: make a new one'):
        native.__init__(7, 21, 3)
    fit = CompiledCausalSavitzkyGolay(2, 5, 2)
    with pytest.raises(TypeError, match='CompiledCausalSavitzkyGolay is initialised once'):
        fit.__init__(7, 21, 3)  # type: ignore[misc]
    assert fit.native.count == 0 and (fit.dof, fit.window) == (2, 5)


def test_uninitialised_compiled_objects_refuse_every_call() -> None:
    """``Type.__new__(Type)`` without ``__init__``: every call is refused, nothing touched."""
    extension = kernel.extension()
    bare_kernel = extension.Kernel.__new__(extension.Kernel)
    with pytest.raises(TypeError, match='Kernel is not initialised'):
        bare_kernel.compute(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    with pytest.raises(TypeError, match='Kernel is not initialised'):
        bare_kernel.compute_many(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    bare_fit = extension.CausalFit.__new__(extension.CausalFit)
    with pytest.raises(TypeError, match='CausalFit is not initialised'):
        bare_fit.update(0.0, np.zeros(0), np.zeros(0))
    bare_path = extension.StreamFastPath.__new__(extension.StreamFastPath)
    with pytest.raises(TypeError, match='StreamFastPath is not initialised'):
        bare_path.push(b'', 0)


def test_the_compiled_fit_returns_its_statuses() -> None:
    fit = CompiledCausalSavitzkyGolay(1, 3, 1)
    out = np.empty(2)
    statuses = [fit.native.update(0.1 * k, np.array([float(k)]), out) for k in range(3)]
    assert statuses == [FitStatus.WARMING, FitStatus.WARMING, FitStatus.ESTIMATED]
    assert all(type(status) is FitStatus for status in statuses)


def _model_arrays(robot: Robot) -> list[Any]:
    fixed = [robot.gravity.copy(), robot.gripper.origin.copy()]
    return [np.array(j.origin) for j in robot.joints] + fixed


def test_building_and_running_a_kernel_leaves_the_model_unchanged() -> None:
    robot = seven_joint_chain()
    before = _model_arrays(robot)
    computer = Kernel(robot, _payload(5))
    states = random_states(robot, seed=1, samples=4)
    computer.outputs(states.q, states.qd, states.qdd)
    for a, b in zip(before, _model_arrays(robot)):
        assert np.array_equal(a, b)


# --- the causal Savitzky-Golay update ------------------------------------------------------------

SG_TOLERANCE = 1e-12
"""Relative to the rounding scale of the fit, ``sum_k |w_k| |x_k|`` (the weights of the numpy
estimator): the two evaluate the same normal equations, the numpy one through BLAS."""


def _assert_same_estimate(
    compiled: CompiledCausalSavitzkyGolay, numpy_fit: CausalSavitzkyGolay, ours: Any, theirs: Any,
    window_values: np.ndarray, context: object,
) -> None:
    assert (ours is None) == (theirs is None), context
    assert compiled.count == numpy_fit.count and compiled.warm == numpy_fit.warm, context
    if theirs is None:
        return
    weights = numpy_fit._cached_weights
    assert weights is not None
    scale = np.abs(weights) @ np.abs(window_values)  # (2, dof)
    for k in range(2):
        error = np.abs(ours[k] - theirs[k])
        assert np.all(error <= SG_TOLERANCE * (scale[k] + 1e-300)), (context, k, error / scale[k])


@pytest.mark.parametrize('order', [1, 2, 3, 4])
@pytest.mark.parametrize('window', [5, 15, 21])
def test_compiled_savgol_equals_the_numpy_estimator_step_by_step(order: int, window: int) -> None:
    """
    Check the compiled fit against the numpy one, update by update.

    Jittered epoch stamps, uniform stretches (cached weights), repeated stamps (merge), a stamp
    going backwards (reset), several joints.
    """
    rng = np.random.default_rng(1000 * order + window)
    dof = 1 + (order + window) % 6
    compiled = CompiledCausalSavitzkyGolay(dof, window, order)
    numpy_fit = CausalSavitzkyGolay(dof, window, order)
    t = 1.7e9
    steps = 0
    for k in range(6 * window):
        if k == 3 * window:
            t -= 1.0  # backwards: both reset
        elif k % 11 == 5:
            pass  # the same stamp: both merge
        elif k < 2 * window:
            t += 0.002  # uniform: cached weights
        else:
            t += float(rng.uniform(0.0005, 0.004))
        x = rng.normal(size=dof) * 3.0
        ours, theirs = compiled.update(t, x), numpy_fit.update(t, x)
        _assert_same_estimate(compiled, numpy_fit, ours, theirs, numpy_fit._x, (order, window, k))
        steps += theirs is not None
    assert steps > 2 * window  # the comparison ran on many full windows


def test_compiled_savgol_reproduces_a_polynomial_exactly() -> None:
    """An independent check: x = 3 t^2 - t gives dx/dt = 6 t_0 - 1, d2x/dt2 = 6 at any stamps."""
    fit = CompiledCausalSavitzkyGolay(1, 7, 2)
    rng = np.random.default_rng(3)
    t = 0.0
    result = None
    for _ in range(12):
        t += float(rng.uniform(0.01, 0.02))
        result = fit.update(t, np.array([3.0 * t * t - t]))
    assert result is not None
    assert abs(result[0][0] - (6.0 * t - 1.0)) < 1e-9 and abs(result[1][0] - 6.0) < 1e-7


def test_compiled_savgol_on_a_window_singular_to_rounding_takes_the_svd_route() -> None:
    """
    Three of four stamps within 1e-12 s: the normal equations lose their pivot.

    Both estimators then use the SVD route and agree.
    """
    compiled, numpy_fit = CompiledCausalSavitzkyGolay(2, 4, 2), CausalSavitzkyGolay(2, 4, 2)
    results = []
    for t, x in ((0.0, [1.0, 2.0]), (1e-13, [1.5, 2.5]), (2e-13, [2.0, 2.0]), (1.0, [0.5, -1.0])):
        results.append((compiled.update(t, np.array(x)), numpy_fit.update(t, np.array(x))))
    ours, theirs = results[-1]
    assert ours is not None and theirs is not None
    for k in range(2):
        assert np.allclose(ours[k], theirs[k], rtol=1e-12, atol=0.0), (ours, theirs)


def test_compiled_savgol_refuses_what_the_numpy_estimator_refuses() -> None:
    fit = CompiledCausalSavitzkyGolay(2, 5, 2)
    with pytest.raises(ValueError, match='t and x must be finite'):
        fit.update(float('nan'), np.zeros(2))
    with pytest.raises(ValueError, match='t and x must be finite'):
        fit.update(0.0, np.array([0.0, float('inf')]))
    with pytest.raises(ValueError, match=r'x must have shape \(2,\), got \(3,\)'):
        fit.update(0.0, np.zeros(3))
    assert fit.count == 0  # refused samples are not taken
    for args in ((0, 5, 2), (2, 2, 2), (2, 5, 0)):
        with pytest.raises(ValueError) as compiled_error:
            CompiledCausalSavitzkyGolay(*args)
        with pytest.raises(ValueError) as numpy_error:
            CausalSavitzkyGolay(*args)
        assert str(compiled_error.value) == str(numpy_error.value)
    fit.update(0.0, np.zeros(2))
    fit.reset()
    assert fit.count == 0 and not fit.warm


def _head(outputs: Outputs, count: int) -> Outputs:
    """Return the first ``count`` samples of ``outputs``."""
    parts = (outputs.gripper, outputs.reactions)
    return Outputs(*(type(p)(*(getattr(p, name)[:count] for name in p.__dataclass_fields__))
                     for p in parts))


def test_live_outputs_equal_the_numpy_core_for_one_and_many_samples() -> None:
    """
    Check ``Computer.live``: views of one reused buffer (compiled), fresh arrays (numpy).

    The first N rows are the call's samples; growing past the capacity works.
    """
    robot = seven_joint_chain()
    payload = _payload(31)
    compiled = make_computer(robot, payload, prefer='compiled')
    numpy_path = make_computer(robot, payload, prefer='numpy')
    states = random_states(robot, seed=41, samples=20)
    for count in (1, 3, 8, 20, 2):
        q, qd, qdd = states.q[:count], states.qd[:count], states.qdd[:count]
        expected = compute_outputs(robot, q, qd, qdd, payload)
        for computer in (compiled, numpy_path):
            result = computer.live(q, qd, qdd)
            _assert_close(_head(result, count), expected, CORE_TOLERANCE, (computer.path, count))
    sample = [(states.q[k], states.qd[k], states.qdd[k]) for k in range(2)]
    one = compiled.live(*sample[0])
    first = compute_outputs(robot, *sample[0], payload)
    _assert_close(_head(one, 1), first, CORE_TOLERANCE, '(n,)')
    again = compiled.live(*sample[1])
    assert again is one  # the same views, now holding the second sample
    second = compute_outputs(robot, *sample[1], payload)
    _assert_close(_head(one, 1), second, CORE_TOLERANCE, 'second call')


# --- the external wrench fit (wrench.c) -------------------------------------------------------

WRENCH_TOLERANCE = 1e-10
"""Agreement of the compiled wrench fit with numpy's (N, N m): two SVDs, the same formula."""
UR5E_WRIST_SINGULAR = np.array([0.3, -1.2, 1.4, -0.7, 0.0, 0.5])
"""A UR5e pose with wrist 2 at 0: the wrist axes 1 and 3 align, one singular value is 0."""


def _numpy_fit(robot: Robot, q: np.ndarray, residual: np.ndarray) -> Any:
    jacobian = gripper_jacobian(robot, chain_frames(robot, q), in_gripper_axes=True)
    return estimate_external_wrench(jacobian, residual[None])


def _null_projector(directions: np.ndarray, rank: int) -> np.ndarray:
    """Return the projector onto the wrench directions past the first ``rank`` (null of J^T)."""
    null = directions[rank:]
    return null.T @ null


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_the_wrench_fit_equals_the_numpy_fit(name: str, robot: Robot) -> None:
    compiled = Kernel(robot)
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 7, samples=6)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    rank = min(robot.dof, 6)
    for k, q in enumerate(states.q):
        residual = rng.normal(scale=5.0, size=robot.dof)
        ours, expected = compiled.external_wrench(q, residual), _numpy_fit(robot, q, residual)
        for field in ('wrench', 'unexplained', 'singular_values', 'damping'):
            np.testing.assert_allclose(getattr(ours, field), getattr(expected, field), rtol=0,
                                       atol=WRENCH_TOLERANCE, err_msg=f'{name} {k} {field}')
        np.testing.assert_allclose(ours.condition, expected.condition, rtol=1e-9)
        np.testing.assert_allclose(
            _null_projector(ours.directions[0], rank),
            _null_projector(expected.directions[0], rank),
            rtol=0, atol=WRENCH_TOLERANCE, err_msg=f'{name} {k} null space')


def test_near_a_wrist_singularity_the_fit_damps_as_numpy_does() -> None:
    robot = load_description('ur5e')
    rng = np.random.default_rng(5)
    for offset in (0.0, 1e-4, 3e-3):
        q = UR5E_WRIST_SINGULAR + np.array([0, 0, 0, 0, offset, 0])
        residual = rng.normal(scale=3.0, size=6)
        ours, expected = Kernel(robot).external_wrench(q, residual), _numpy_fit(robot, q, residual)
        assert expected.damping[0] > 0.0
        np.testing.assert_allclose(ours.damping, expected.damping, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(ours.wrench, expected.wrench, rtol=0, atol=1e-8)


def test_the_wrench_fit_reads_back_a_wrench_pinocchio_applied() -> None:
    robot = load_description('ur5e')
    q, rest = np.array([0.4, -1.1, 1.3, -0.9, 0.7, 0.2]), np.zeros(6)
    applied = np.array([12.0, -7.0, 25.0, 1.5, -2.0, 0.8])  # gripper axes, about M
    residual = pin_efforts(robot, q, rest, rest, applied) - pin_efforts(robot, q, rest, rest,
                                                                        np.zeros(6))
    estimate = Kernel(robot).external_wrench(q, residual)
    assert estimate.damping[0] == 0.0
    np.testing.assert_allclose(estimate.wrench[0], applied, rtol=0, atol=PINOCCHIO_TOLERANCE)
    np.testing.assert_allclose(estimate.unexplained[0], 0.0, rtol=0, atol=PINOCCHIO_TOLERANCE)


def test_the_wrench_fit_refuses_bad_options_and_lengths_by_name() -> None:
    native = Kernel(load_description('ur5e')).native
    out = np.zeros(6 + 6 + 6 + 36 + 2)
    with pytest.raises(ValueError, match='singular_threshold > 0'):
        native.external_wrench(np.zeros(6), np.zeros(6), out, 0.0, 0.1)
    with pytest.raises(ValueError, match='residual: expected 6 values'):
        native.external_wrench(np.zeros(6), np.zeros(5), out, 1e-2, 0.1)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_the_batch_wrench_fit_equals_the_numpy_fit_and_each_single_fit(
    name: str, robot: Robot
) -> None:
    compiled = Kernel(robot)
    assert compiled.has_batch_wrench_fit, 'the build has external_wrench_many'
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 11, samples=12)
    residual = np.random.default_rng(zlib.crc32(name.encode()) + 1).normal(
        scale=5.0, size=states.q.shape)
    ours = compiled.external_wrenches(states.q, residual)
    jacobian = gripper_jacobian(robot, chain_frames(robot, states.q), in_gripper_axes=True)
    expected = estimate_external_wrench(jacobian, residual)
    for field in ('wrench', 'effort_residual', 'unexplained', 'singular_values', 'damping',
                  'noise_gain'):
        np.testing.assert_allclose(getattr(ours, field), getattr(expected, field), rtol=0,
                                   atol=WRENCH_TOLERANCE, err_msg=f'{name} {field}')
    np.testing.assert_allclose(ours.condition, expected.condition, rtol=1e-9)
    for k in range(len(states.q)):  # the same C fit as one call a sample, to the bit
        one = compiled.external_wrench(states.q[k], residual[k])
        for field in ('wrench', 'unexplained', 'singular_values', 'directions', 'condition',
                      'damping', 'noise_gain'):
            np.testing.assert_array_equal(getattr(ours, field)[k], getattr(one, field)[0],
                                          err_msg=f'{name} {k} {field}')


def test_the_batch_wrench_fit_damps_near_a_wrist_singularity_as_numpy_does() -> None:
    robot = load_description('ur5e')
    q = UR5E_WRIST_SINGULAR + np.array([0, 0, 0, 0, 1.0, 0]) * np.array([[0.0], [1e-4], [3e-3]])
    residual = np.random.default_rng(6).normal(scale=3.0, size=q.shape)
    ours = Kernel(robot).external_wrenches(q, residual)
    expected = _numpy_fit_many(robot, q, residual)
    assert (expected.damping > 0.0).all()
    np.testing.assert_allclose(ours.damping, expected.damping, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ours.wrench, expected.wrench, rtol=0, atol=1e-8)


def _numpy_fit_many(robot: Robot, q: np.ndarray, residual: np.ndarray) -> Any:
    jacobian = gripper_jacobian(robot, chain_frames(robot, q), in_gripper_axes=True)
    return estimate_external_wrench(jacobian, residual)


def test_the_batch_wrench_fit_refuses_mismatched_samples_by_name() -> None:
    compiled = Kernel(load_description('ur5e'))
    out = np.zeros((3, 6 + 6 + 6 + 36 + 2))
    with pytest.raises(ValueError, match='residual: expected 6 values per sample for the '
                                         'samples of q'):
        compiled.native.external_wrench_many(np.zeros((3, 6)), np.zeros((2, 6)), out, 1e-2, 0.1)
    with pytest.raises(ValueError, match='out: expected 56 values per sample'):
        compiled.native.external_wrench_many(np.zeros((3, 6)), np.zeros((3, 6)),
                                             np.zeros((3, 50)), 1e-2, 0.1)
    with pytest.raises(ValueError, match='singular_threshold > 0'):
        compiled.native.external_wrench_many(np.zeros((3, 6)), np.zeros((3, 6)), out, 0.0, 0.1)
    with pytest.raises(ValueError, match=r'expected q and effort_residual \(N, 6\)'):
        compiled.external_wrenches(np.zeros((3, 6)), np.zeros((3, 5)))
