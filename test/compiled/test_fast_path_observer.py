"""
The fast path with the momentum observer attached (``StreamFastPath.attach_observer``).

What it declines, it declines with nothing changed: the stream's merged arrays, fits and counters
and the observer's integral are bit for bit as before, even when the decline comes after the
stream's fits were moved on (efforts that misfit the model, found after the kernel's outputs),
so that the Python path then takes the input as if the fast path had never seen it. And what it
takes, it takes as ``ExternalLoads.apply`` would: a second, Python-only pipeline fed the same
inputs holds the same observer state and estimate counts. (The published numbers of the two paths
are compared through real DDS in test/ros/test_live_path_observer.py.)
"""

from __future__ import annotations

from typing import Any

from manip_kinematics.compiled.fast_path import FastPathStatus, StreamFastPath
from manip_kinematics.compiled.kernel import (
    CompiledCausalSavitzkyGolay,
    kernel_available,
    make_computer,
)
from manip_kinematics.compiled.observer import CompiledMomentumObserver
from manip_kinematics.method.observer import CalibratingDetector, ContactThresholds, ObserverConfig
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.ros.joint_state_input import JointStateReader
from manip_kinematics.ros.messages import (
    ContactOutputMessages,
    ExternalOutputMessages,
    SerializedOutputMessages,
)
from manip_kinematics.stream.external_loads import ExternalLoads
from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
from manip_kinematics.wire.output_table import contact_topics, external_topics, output_topics
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.skipif(not kernel_available(), reason='the compiled kernel is not built')

START_NS = 1_700_000_000 * 10**9
HOME = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.2])


def _raw(names: list[str], k: int, effort: np.ndarray | None = None, velocity: float = 0.3,
         ) -> bytes:
    """Return the k-th message of a 1 kHz motion at ``velocity`` rad/s (efforts: 10 N m)."""
    t = k * 1e-3
    message = JointState(name=names, position=(HOME + velocity * t).tolist(),
                         velocity=[velocity] * len(names),
                         effort=(np.full(len(names), 10.0) if effort is None else effort).tolist())
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(START_NS + k * 10**6, 10**9)
    return bytes(serialize_message(message))


class Pipeline:
    """The node's stream, kernel and external loads (the compiled observer, thresholds given)."""

    def __init__(self, robot: Robot) -> None:
        self.robot, self.reader = robot, JointStateReader()
        self.stream = JointStream(robot.joint_names, StreamConfig(),
                                  fit=CompiledCausalSavitzkyGolay)
        self.computer = make_computer(robot)
        self.observer = CompiledMomentumObserver(robot, ObserverConfig((50.0,) * robot.dof))
        thresholds = ContactThresholds((500.0,) * robot.dof, (250.0,) * robot.dof)
        self.loads = ExternalLoads(robot, None, observer=self.observer,
                                   detector=CalibratingDetector(robot.dof, thresholds),
                                   wrench_fit=self.observer.kernel.external_wrench)
        names = list(robot.joint_names)
        self.messages = SerializedOutputMessages(names, output_topics(robot),
                                                 self.computer.wrench_frame)
        self.given = [ExternalOutputMessages(names, external_topics(robot)),
                      ContactOutputMessages(names, contact_topics(robot))]

    def python(self, raw: bytes) -> Any:
        """Take ``raw`` the Python way (stream, kernel, ExternalLoads.apply); the sample."""
        fields = self.reader.read(raw)
        sample = self.stream.push(fields.sec * 10**9 + fields.nanosec, 0, fields.name,
                                  fields.position, fields.velocity, fields.effort)
        if sample is not None:
            outputs = self.computer.live(sample.q, sample.qd, sample.qdd)
            self.loads.apply(outputs, sample.q[None], [sample.stamp], [sample.effort],
                             sample.qd[None], sample.qdd[None])
        return fields, sample

    def state(self) -> tuple[Any, ...]:
        """Return the stream's and the observer's state through their public interfaces."""
        steady = self.stream.steady_state()
        arrays = () if steady is None else (steady.q.tobytes(), steady.qd.tobytes(),
                                            steady.time.tobytes(), steady.last_time)
        fits = tuple(fit.count for fit in self.stream.estimators)
        residual = np.zeros(self.robot.dof)
        running = np.zeros(self.robot.dof, dtype=bool)
        self.observer.native.answer(residual, running)  # type: ignore[attr-defined]
        fit = self.loads.fit
        return (self.stream.stats(), arrays, fits, residual.tobytes(), running.tobytes(),
                self.observer.restarts, self.observer.stopped.tolist(), self.observer.contacts,
                fit.estimates, dict(fit.misfit), fit.period_friction_sum.tobytes(),
                fit.period_friction_count.tobytes())


def test_a_misfit_found_after_the_fits_moved_on_is_declined_with_nothing_changed() -> None:
    robot = load_description('ur5e')
    names = list(robot.joint_names)
    tested, reference = Pipeline(robot), Pipeline(robot)
    fast = StreamFastPath(tested.stream, tested.computer.kernel, tested.messages)
    assert fast.attach_observer(tested.loads, tested.given) and fast.observing
    k = 0
    while not fast.armed:  # the Python path warms the stream and starts the observer
        raw = _raw(names, k)
        fields, sample = tested.python(raw)
        reference.python(raw)
        fast.rearm(fields.layout, sample is not None)
        k += 1
    taken = 0
    for _ in range(20):  # the common case: taken, and the same as the Python path's
        raw = _raw(names, k)
        assert fast.push(raw, 0) == FastPathStatus.PUBLISH
        reference.python(raw)
        k, taken = k + 1, taken + 1
    assert tested.loads.observed.compiled == taken
    # every effort exactly zero: the misfit shows only after the kernel's outputs
    zero = _raw(names, k, effort=np.zeros(robot.dof))
    before = tested.state()
    assert fast.push(zero, 0) == FastPathStatus.DECLINED
    assert tested.state() == before
    # the Python path takes it (counted as a misfit) and the fast path goes on
    fields, _ = tested.python(zero)
    reference.python(zero)
    fast.rearm(fields.layout, True)
    assert tested.loads.fit.misfit['zero'] == 1
    for _ in range(5):
        k += 1
        raw = _raw(names, k)
        assert fast.push(raw, 0) == FastPathStatus.PUBLISH
        reference.python(raw)
    ours, theirs = tested.state(), reference.state()
    assert ours[1:3] == theirs[1:3]  # the stream's arrays and fits
    np.testing.assert_allclose(np.frombuffer(ours[3]), np.frombuffer(theirs[3]), rtol=1e-12,
                               atol=1e-12)  # r
    assert ours[4:] == theirs[4:]  # running, restarts, stops, contacts, counts, friction hint
