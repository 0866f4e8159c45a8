"""
The momentum observer in the compiled fast path (``live_path`` with ``fast_path.c``'s observer).

Two nodes take the same recording through real DDS: one with the compiled fast path, which now
steps the observer, applies the misfit rules and the friction hint, fits the wrench and writes the
estimate's and the observer's bytes in its one C call, and one with the fast path off
(``MANIP_KINEMATICS_FAST_PATH=off``: every input the Python path's, ``ExternalLoads.apply``).
Held equal: every message either publishes, in order (the numbers to :data:`PATHS_TOLERANCE`,
flags, names and stamps exactly) and the /diagnostics values of the external loads (the counters
of both paths: estimates, restarts, stops, contacts, misfits, the fit's figures). This compares two
implementations: the Python path is held to Pinocchio (test_node_contact.py,
test/method/test_observer.py) and the compiled observer to the numpy one
(test/compiled/test_compiled_observer.py). The recording (:mod:`support.contact_sim`, Pinocchio's
forward dynamics) has a 20 N contact, the thresholds' calibration, non-finite efforts, inputs
without efforts, efforts all zero (a misfit), a gap (the stream and the observer restart) and a
gain changed at run time.
"""

from __future__ import annotations

from typing import Any

from conftest import joint_state, RosHarness
from manip_kinematics.compiled.kernel import kernel_available
from manip_kinematics.ros.live_path import FAST_PATH_SWITCH
from manip_kinematics.wire import output_table as contract
import numpy as np
import pytest
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from support.contact_sim import ContactEvent, simulate, UR5E_HOME
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.skipif(not kernel_available(),
                                                  reason='the compiled kernel is not built')]

PATHS_TOLERANCE = 1e-12
"""Agreement of a published float64 between the two paths, relative to ``1 + |value|``: the same
C observer and fit on the same inputs; the drive model's ``tanh`` (numpy's against libm's) and
the order of a few sums may differ by rounding."""
START_NS = 1_800_000_000 * 10**9
CALIBRATION = 0.4
"""s of free motion that set the thresholds (contact.calibration)."""
CONTACT = ContactEvent(0.8, 1.1, (-12.0, 6.0, -14.0))
"""About 20 N at the gripper, base axes."""
SIMULATED = 1.4
"""s at 500 Hz: 700 samples."""
NAN_EFFORT_AT = 500
"""This sample's efforts are NaN on one joint (the stream hands over none: every joint stops)."""
WITHOUT_EFFORTS_AT = 520
"""This sample has no effort array."""
ZERO_EFFORTS_AT = 540
"""Every effort of this sample is exactly 0.0 (a misfit: no estimate, a WARN)."""
GAP_AT = 600
"""From this sample on the stamps are 0.3 s later: a gap (the stream and the observer restart)."""
GAP_NS = 300_000_000
GAIN_CHANGED_AT = 450
"""After this sample, K_O changes on the observer (both paths read it)."""
NEW_GAIN = [80.0] * 6
FRICTION_SMOOTHING = 0.02
"""rad/s, the Coulomb friction's tanh smoothing, added to the efforts and in the drives."""
SETTINGS = {'external_estimator': 'momentum_observer', 'contact.calibration': CALIBRATION,
            'diagnostics_period': 100.0}
EXPECTED_FAST_SHARE = 0.5
"""At least this share of the recording's samples is the fast path's with the observer on."""
FAST_KEY = 'observer samples by the compiled fast path'


def _messages(names: list[str], friction: float) -> list[Any]:
    """Return the recording as JointStates, ``friction`` (N m, Coulomb) added to its efforts."""
    robot_dof = len(names)
    recording = simulate_recording()
    messages = []
    for k, stamp in enumerate(recording.stamps.tolist()):
        stamp = START_NS + stamp + (GAP_NS if k >= GAP_AT else 0)
        effort: list[float] | None = (
            recording.effort[k] + friction * np.tanh(recording.qd[k] / FRICTION_SMOOTHING)
        ).tolist()
        if k == NAN_EFFORT_AT:
            effort = [*effort[:-1], float('nan')]
        elif k == WITHOUT_EFFORTS_AT:
            effort = None
        elif k == ZERO_EFFORTS_AT:
            effort = [0.0] * robot_dof
        messages.append(joint_state(names, stamp, recording.q[k].tolist(),
                                    recording.qd[k].tolist(), effort))
    return messages


_RECORDING: list[Any] = []


def simulate_recording() -> Any:
    """Return the seeded simulation (made once per session: it takes a few seconds)."""
    if not _RECORDING:
        from manip_kinematics.model.description import load_description
        _RECORDING.append(simulate(load_description('ur5e'), SIMULATED, [CONTACT], seed=4,
                                   centre=UR5E_HOME, integrator='euler'))
    return _RECORDING[0]


def _run(fast: bool, monkeypatch: Any, description: str, parameters: dict[str, Any],
         friction: float) -> tuple[list[tuple[str, Any]], dict[str, str], Any]:
    """Feed the recording to a node; return what it published, its external loads' values."""
    if fast:
        monkeypatch.delenv(FAST_PATH_SWITCH, raising=False)
    else:
        monkeypatch.setenv(FAST_PATH_SWITCH, 'off')
    harness = RosHarness()
    published: list[tuple[str, Any]] = []
    original = Publisher.publish

    def record(self: Publisher, message: Any) -> None:
        if self.topic_name.startswith(harness.namespace + '/') and isinstance(message, bytes):
            published.append((self.topic_name[len(harness.namespace) + 1:],
                              deserialize_message(message, self.msg_type)))
        original(self, message)

    try:
        node = harness.kinematics_node(description=description, **SETTINGS, **parameters)
        names = list(node.robot.joint_names)
        driver = harness.node('driver').create_publisher(JointState, 'joint_states', 10)
        assert harness.wait_for(lambda: driver.get_subscription_count() > 0)
        monkeypatch.setattr(Publisher, 'publish', record)
        messages = _messages(names, friction)
        harness.feed(node, driver, messages[:GAIN_CHANGED_AT + 1])
        node.external.loads.observer.set_gain(NEW_GAIN)
        harness.feed(node, driver, messages[GAIN_CHANGED_AT + 1:])
        monkeypatch.setattr(Publisher, 'publish', original)
        status = node.external.diagnostic_status('external loads', 'ur5e')
        values = {kv.key: kv.value for kv in status.values}
        values['level'] = str(status.level[0])
        values['message'] = status.message
        return published, values, node.stream_stats()
    finally:
        monkeypatch.setattr(Publisher, 'publish', original)
        harness.close()


def _numbers(message: Any, prefix: str = '') -> dict[str, Any]:
    """Return every field of ``message`` by its path: floats as arrays, the rest as is."""
    out: dict[str, Any] = {}
    for name in message.get_fields_and_field_types():
        value = getattr(message, name)
        path = f'{prefix}{name}'
        if hasattr(value, 'get_fields_and_field_types'):
            out.update(_numbers(value, path + '.'))
        elif isinstance(value, float) or (hasattr(value, 'typecode') and value.typecode == 'd'):
            out[path] = np.atleast_1d(np.asarray(value, dtype=np.float64))
        else:
            out[path] = list(value) if isinstance(value, (list, tuple)) else value
    return out


def _with_drives(tmp_path: Any) -> str:
    """Return the UR5e description with friction, armature and an offset in its drives."""
    data = yaml.safe_load(open('config/robots/ur5e.yaml'))
    data['drive'] = {'coulomb': 2.0, 'viscous': 1.0, 'armature': 0.05, 'offset': 0.3,
                     'coulomb_smoothing': FRICTION_SMOOTHING}
    path = tmp_path / 'drives.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize('drives, parameters, friction', [
    (False, {}, 1.0),  # friction the model lacks: the friction hint's WARN
    (True, {}, 2.0),  # the drive model subtracts it
    (True, {'effort_meaning': 'gravity_compensated'}, 0.0),  # g(q) added to the efforts
    (False, {'publish_external_wrench': False, 'publish_effort_residual': False,
             'publish_drive_efforts': False, 'publish_contact_joints': False,
             'publish_reactions': False, 'publish_local': False}, 0.0),  # fewer topics
])
def test_the_fast_path_with_the_observer_publishes_what_the_python_path_does(
    monkeypatch: Any, tmp_path: Any, drives: bool, parameters: dict[str, Any], friction: float,
) -> None:
    description = _with_drives(tmp_path) if drives else 'ur5e'
    fast, fast_values, fast_stats = _run(True, monkeypatch, description, parameters, friction)
    python, python_values, python_stats = _run(False, monkeypatch, description, parameters,
                                               friction)
    assert [topic for topic, _ in fast] == [topic for topic, _ in python]
    for k, ((topic, ours), (_, theirs)) in enumerate(zip(fast, python)):
        a, b = _numbers(ours), _numbers(theirs)
        assert a.keys() == b.keys()
        for key in a:
            if isinstance(a[key], np.ndarray):
                assert a[key].shape == b[key].shape, (k, topic, key)
                error = np.abs(a[key] - b[key]) / (1.0 + np.abs(b[key]))
                assert (error <= PATHS_TOLERANCE).all(), (k, topic, key, a[key], b[key])
            else:
                assert a[key] == b[key], (k, topic, key)
    # the recording's every case happened: contact, the observer's topics, a misfit, restarts
    contact = [m.data for topic, m in python if topic == contract.CONTACT_TOPIC]
    assert not all(contact)
    if 'effort_meaning' not in parameters:  # (gravity-compensated: r biased past any contact)
        assert any(contact) and python_values['contacts'] != '0'
    assert isinstance(python[-1][1], Bool)
    share = int(fast_values.pop(FAST_KEY)) / fast_stats.processed
    assert share >= EXPECTED_FAST_SHARE
    assert python_values.pop(FAST_KEY) == '0'
    assert fast_values == python_values
    assert python_values['estimates withheld: efforts all zero'] == '1'
    estimates = python_values['external wrench estimates']
    assert python_values['external outputs published'] == (
        '0' if 'publish_external_wrench' in parameters else estimates)
    assert ('friction missing from the drive model' in python_values['message']) == (
        not drives and friction > 0.0)
    assert 'gap 1' in python_values['observer restarts']
    for field in ('received', 'processed', 'rejected', 'resets', 'last_stamp'):
        assert getattr(fast_stats, field) == getattr(python_stats, field), field


# --- a WARN near a singularity, on both paths ------------------------------------------------

UR5E_WRIST_SINGULAR = np.array([0.3, -1.2, 1.4, -0.7, 0.0, 0.5])
"""A UR5e pose with wrist 2 at 0: the wrist axes 1 and 3 align, one singular value is 0."""
NEAR_SINGULAR_VALUE = 0.03
"""Pinocchio's smallest singular value of the gripper Jacobian at the near pose (SI): its
direction's gain ``1 / s`` is 33 N per N m, above ``NOISE_GAIN_WARN`` (20) and below where the
damping starts (``SINGULAR_THRESHOLD``, 0.025)."""
FAR_WRIST = 1.1
"""wrist 2 (rad) of the pose far from the singularity."""
HELD_SAMPLES = 40
NEAR_SINGULARITY = 'external wrench fit near a singularity'


def _smallest_singular_value(arm: Any, q: np.ndarray) -> float:
    """Return Pinocchio's smallest singular value of the gripper frame's Jacobian at ``q``."""
    import pinocchio as pin

    jacobian = pin.computeFrameJacobian(arm.model, arm.data, q, arm.gripper_frame, pin.LOCAL)
    return float(np.linalg.svd(jacobian, compute_uv=False).min())


def _near_wrist_pose(arm: Any) -> np.ndarray:
    """Return the pose of smallest singular value NEAR_SINGULAR_VALUE (bisection on wrist 2)."""
    low, high = 0.0, 0.5
    for _ in range(60):
        middle = 0.5 * (low + high)
        q = UR5E_WRIST_SINGULAR + np.array([0, 0, 0, 0, middle, 0])
        low, high = (middle, high) if _smallest_singular_value(arm, q) < NEAR_SINGULAR_VALUE \
            else (low, middle)
    return UR5E_WRIST_SINGULAR + np.array([0, 0, 0, 0, low, 0])


def _held_status(fast: bool, monkeypatch: Any, q: np.ndarray, effort: np.ndarray) -> str:
    """Hold the arm at ``q`` with ``effort`` (HELD_SAMPLES inputs); return the loads' message."""
    if fast:
        monkeypatch.delenv(FAST_PATH_SWITCH, raising=False)
    else:
        monkeypatch.setenv(FAST_PATH_SWITCH, 'off')
    harness = RosHarness()
    try:
        node = harness.kinematics_node(description='ur5e', external_estimator='momentum_observer',
                                       diagnostics_period=100.0,
                                       **{'contact.threshold': [1.0]})
        driver = harness.node('driver').create_publisher(JointState, 'joint_states', 10)
        assert harness.wait_for(lambda: driver.get_subscription_count() > 0)
        names = list(node.robot.joint_names)
        harness.feed(node, driver, [
            joint_state(names, START_NS + k * 2_000_000, q.tolist(), [0.0] * len(names),
                        effort.tolist()) for k in range(HELD_SAMPLES)])
        status = node.external.diagnostic_status('external loads', 'ur5e')
        values = {kv.key: kv.value for kv in status.values}
        taken = int(values[FAST_KEY])
        assert (taken > HELD_SAMPLES // 2) if fast else taken == 0
        return str(status.message)
    finally:
        harness.close()


@pytest.mark.parametrize('fast', [True, False])
def test_a_fit_near_a_wrist_singularity_warns_on_diagnostics_on_both_paths(
    monkeypatch: Any, fast: bool,
) -> None:
    import pinocchio as pin
    from manip_kinematics.model.description import load_description
    from support.reference_pinocchio import build

    arm = build(load_description('ur5e'))
    near = _near_wrist_pose(arm)
    far = UR5E_WRIST_SINGULAR + np.array([0, 0, 0, 0, FAR_WRIST, 0])
    assert _smallest_singular_value(arm, far) > 4 * NEAR_SINGULAR_VALUE
    zeros = np.zeros(6)
    for q, warned in ((near, True), (far, False)):
        gravity = pin.rnea(arm.model, arm.data, q, zeros, zeros).copy()  # held still
        message = _held_status(fast, monkeypatch, q, gravity)
        assert (NEAR_SINGULARITY in message) == warned, message


# --- through real DDS: the fast path takes the observer's inputs, and detects the contact ------

DETECTION_DELAY = 0.020
"""Issue 22's target for a 20 N contact, s: 10 samples at 500 Hz."""


def test_the_fast_path_takes_the_observer_inputs_and_the_contact_is_detected(
    monkeypatch: Any,
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    monkeypatch.delenv(FAST_PATH_SWITCH, raising=False)
    harness = RosHarness()
    try:
        node = harness.kinematics_node(description='ur5e', external_estimator='momentum_observer',
                                       diagnostics_period=0.2,
                                       **{'contact.calibration': CALIBRATION})
        names = list(node.robot.joint_names)
        recording = simulate_recording()
        collector = harness.collector([(contract.CONTACT_TOPIC, Bool)], depth=1000)
        statuses: list[Any] = []
        harness.node('diag_listener').create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: statuses.extend(s for s in m.status if s.name.endswith(': external loads')
                                      and s.name.startswith(harness.namespace)), 10)
        driver = harness.node('driver').create_publisher(JointState, 'joint_states', 10)
        assert harness.wait_for(lambda: driver.get_subscription_count() > 0)
        assert harness.wait_for(collector.connected)
        harness.feed(node, driver, [
            joint_state(names, START_NS + stamp, recording.q[k].tolist(),
                        recording.qd[k].tolist(), recording.effort[k].tolist())
            for k, stamp in enumerate(recording.stamps.tolist())])
        count = node.stream_stats().processed
        skipped = len(recording.stamps) - count
        flags = collector.messages[contract.CONTACT_TOPIC]
        assert harness.wait_for(lambda: len(flags) == count)
        before = len(statuses)
        assert harness.wait_for(lambda: len(statuses) > before, timeout=5.0)
        values = {kv.key: kv.value for kv in statuses[-1].values}
    finally:
        harness.close()
    # the observer's inputs after the calibration are the fast path's
    assert int(values[FAST_KEY]) >= EXPECTED_FAST_SHARE * count
    assert values['contacts'] != '0'
    # one Bool per sample: true within 20 ms of the onset, never before it
    contact = np.concatenate([np.zeros(skipped, dtype=bool), [m.data for m in flags]])
    t = recording.times
    onset = int(np.argmax(t >= CONTACT.start))
    assert not contact[:onset].any()
    first = int(np.argmax(contact))
    assert first >= onset and t[first] - t[onset] <= DETECTION_DELAY
