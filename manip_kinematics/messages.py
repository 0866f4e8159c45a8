"""Core outputs to rclpy messages, on the 1 kHz path: one message object per topic, built once and
refilled in place for every sample (rclpy serialises on ``publish``, so reuse is safe).

Topic names, types and frame ids come from :func:`manip_kinematics.outputs.output_topics`, the
contract shared with the offline tools.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Accel, AccelStamped, Twist, TwistStamped, Vector3, WrenchStamped
from sensor_msgs.msg import JointState

from manip_kinematics import outputs as contract
from manip_kinematics.outputs import Outputs, Topic, WrenchFrame, wrench_arrays

FloatArray = npt.NDArray[np.float64]

MESSAGE_TYPES: dict[str, type] = {
    contract.TWIST_TYPE: Twist,
    contract.ACCEL_TYPE: Accel,
    contract.TWIST_STAMPED_TYPE: TwistStamped,
    contract.ACCEL_STAMPED_TYPE: AccelStamped,
    contract.WRENCH_STAMPED_TYPE: WrenchStamped,
    contract.JOINT_STATE_TYPE: JointState,
}

# (linear source, angular source) of each gripper topic, as GripperMotion attribute names.
_GRIPPER_FIELDS = contract.GRIPPER_FIELDS


def set_vector(target: Vector3, values: FloatArray) -> None:
    """Copy a ``(3,)`` array into a Vector3."""
    x, y, z = values.tolist()
    target.x, target.y, target.z = x, y, z


def stamp_message(total_nanoseconds: int) -> Time:
    """A builtin_interfaces/Time from integer nanoseconds."""
    sec, nanosec = divmod(int(total_nanoseconds), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


@dataclass(frozen=True)
class _Slot:
    """A topic's reusable message and where its vectors live in it."""

    topic: Topic
    message: object
    linear: Vector3 | None = None
    angular: Vector3 | None = None
    header: object | None = None
    joint: int = -1  # reactions: index of the joint


def outputs_finite(outputs: Outputs, wrench_frame: WrenchFrame) -> bool:
    """True when every published number of ``outputs`` is finite (one ``isfinite`` over all)."""
    g = outputs.gripper
    force, moment = wrench_arrays(outputs, wrench_frame)
    arrays = (g.velocity, g.acceleration, g.omega, g.epsilon, g.velocity_local, g.acceleration_local,
              g.omega_local, g.epsilon_local, force, moment, outputs.reactions.effort)
    return bool(np.isfinite(np.concatenate([a.ravel() for a in arrays])).all())


class OutputMessages:
    """The messages of ``topics`` (a subset of ``output_topics``), refilled by :meth:`fill`.

    ``joint_efforts`` carries the joint names, the ``position`` and ``velocity`` the outputs were
    computed from (merged, in the robot's joint order) and the computed ``effort``.
    """

    def __init__(self, joint_names: Sequence[str], topics: Iterable[Topic], wrench_frame: WrenchFrame) -> None:
        self.wrench_frame = wrench_frame
        self._slots: list[_Slot] = []
        reaction_index = {contract.REACTIONS_PREFIX + name: i for i, name in enumerate(joint_names)}
        for topic in topics:
            message = MESSAGE_TYPES[topic.type]()
            header = getattr(message, "header", None)
            if header is not None:
                header.frame_id = topic.frame_id or ""
            if topic.name in _GRIPPER_FIELDS:
                body = getattr(message, "twist", None) or getattr(message, "accel", None) or message
                self._slots.append(_Slot(topic, message, body.linear, body.angular, header))
            elif topic.name in reaction_index:
                wrench = message.wrench
                self._slots.append(_Slot(topic, message, wrench.force, wrench.torque, header, reaction_index[topic.name]))
            elif topic.type == contract.JOINT_STATE_TYPE:
                message.name = list(joint_names)
                self._slots.append(_Slot(topic, message, header=header))
            else:
                raise ValueError(f"no message mapping for topic {topic.name!r} ({topic.type})")

    @property
    def topics(self) -> list[Topic]:
        return [s.topic for s in self._slots]

    def messages(self) -> list[tuple[str, object]]:
        """``(topic name, message)`` in publication order."""
        return [(s.topic.name, s.message) for s in self._slots]

    def fill(self, outputs: Outputs, stamp: Time, q: FloatArray, qd: FloatArray, sample: int = 0) -> None:
        """Write sample ``sample`` of ``outputs`` and the header ``stamp`` into every message."""
        g = outputs.gripper
        force, moment = wrench_arrays(outputs, self.wrench_frame)
        force, moment = force[sample], moment[sample]
        for slot in self._slots:
            if slot.header is not None:
                slot.header.stamp = stamp  # type: ignore[attr-defined]
            if slot.joint >= 0:
                set_vector(slot.linear, force[slot.joint])  # type: ignore[arg-type]
                set_vector(slot.angular, moment[slot.joint])  # type: ignore[arg-type]
            elif slot.linear is not None:
                linear, angular = _GRIPPER_FIELDS[slot.topic.name]
                set_vector(slot.linear, getattr(g, linear)[sample])
                set_vector(slot.angular, getattr(g, angular)[sample])  # type: ignore[arg-type]
            else:
                message: JointState = slot.message  # type: ignore[assignment]
                message.position = q.tolist()
                message.velocity = qd.tolist()
                message.effort = outputs.reactions.effort[sample].tolist()


def diagnostic_status(
    name: str, hardware_id: str, level: bytes, message: str, values: Sequence[tuple[str, object]]
) -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` as string key-value pairs."""
    return DiagnosticStatus(
        level=level, name=name, hardware_id=hardware_id, message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values],
    )
