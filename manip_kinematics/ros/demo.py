"""
``joint_state_demo``: a smooth motion of the configured robot's joints on ``joint_states``.

It publishes exact (analytic) velocities and wall-clock header stamps.

Motion law, joint ``i`` of ``n`` (``t`` in s since the demo started):

    q_i(t)   = c_i + A_i sin(w_i t + phi_i)
    qd_i(t)  = A_i w_i cos(w_i t + phi_i)
    qdd_i(t) = -A_i w_i^2 sin(w_i t + phi_i)

with ``w_i = 2 pi (BASE_FREQUENCY_HZ + i FREQUENCY_STEP_HZ)`` and ``phi_i = i pi / 3``. Revolute
joints swing by ``REVOLUTE_AMPLITUDE`` about ``REVOLUTE_CENTRE``; prismatic joints move by
``PRISMATIC_AMPLITUDE`` about ``PRISMATIC_CENTRE``, so they stay positive (the spherical arm's
extension r, the cylindrical arm's lift and reach). Run it next to ``kinematics_node`` with the
same ``description`` (and ``echo_period`` on the node to see its outputs in the log).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import sys

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import DescriptionError
from manip_kinematics.model.description import JointType, load_description, Robot
from manip_kinematics.ros.params import (
    declare,
    parameter_help,
    ParameterError,
    ParameterSpec,
    wants_help,
)
from manip_kinematics.wire.output_table import INPUT_TOPIC
import numpy as np
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from sensor_msgs.msg import JointState

NODE_NAME = 'joint_state_demo'
REVOLUTE_CENTRE = 0.4  # rad
REVOLUTE_AMPLITUDE = 0.5  # rad
PRISMATIC_CENTRE = 0.4  # m
PRISMATIC_AMPLITUDE = 0.15  # m
BASE_FREQUENCY_HZ = 0.2
FREQUENCY_STEP_HZ = 0.07
DEFAULT_RATE_HZ = 100.0
MAX_RATE_HZ = 10_000.0
#: The demo's parameters, declared as the node declares its own (an integer rate is a double).
DEMO_PARAMETERS = (
    ParameterSpec('description', 'angular_3dof',
                  'Robot description: a YAML file path or a bundled name.'),
    ParameterSpec('rate_hz', DEFAULT_RATE_HZ, 'Publication rate (Hz).', range=(0.1, MAX_RATE_HZ)),
)


@dataclass(frozen=True)
class MotionLaw:
    """``q = centre + amplitude sin(omega t + phase)`` per joint, arrays ``(n,)``."""

    centre: FloatArray
    amplitude: FloatArray
    omega: FloatArray
    phase: FloatArray

    @staticmethod
    def for_robot(robot: Robot) -> MotionLaw:
        """Return the demo's law for ``robot`` (see the module docstring)."""
        index = np.arange(robot.dof, dtype=float)
        prismatic = np.array([j.type is JointType.PRISMATIC for j in robot.joints])
        return MotionLaw(
            centre=np.where(prismatic, PRISMATIC_CENTRE, REVOLUTE_CENTRE),
            amplitude=np.where(prismatic, PRISMATIC_AMPLITUDE, REVOLUTE_AMPLITUDE),
            omega=2.0 * math.pi * (BASE_FREQUENCY_HZ + FREQUENCY_STEP_HZ * index),
            phase=index * math.pi / 3.0,
        )

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(q, qd, qdd)`` at time ``t`` (s)."""
        angle = self.omega * t + self.phase
        s, c = np.sin(angle), np.cos(angle)
        return (self.centre + self.amplitude * s, self.amplitude * self.omega * c,
                -self.amplitude * self.omega**2 * s)


class JointStateDemo(Node):
    """Publishes :class:`MotionLaw` for the ``description`` parameter's joints at ``rate_hz``."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: object) -> None:
        super().__init__(node_name, **kwargs)  # type: ignore[arg-type]
        values, problems = declare(self, DEMO_PARAMETERS)
        if problems:
            self.destroy_node()
            raise ParameterError(problems)
        description, rate_hz = values['description'], float(values['rate_hz'])
        try:
            robot = load_description(description)
        except DescriptionError:
            self.destroy_node()
            raise
        self.robot = robot
        self.law = MotionLaw.for_robot(robot)
        self._message = JointState(name=list(robot.joint_names))
        self._publisher = self.create_publisher(JointState, INPUT_TOPIC, 10)
        self._start_ns: int | None = None
        self.create_timer(1.0 / rate_hz, self._publish)

    def _publish(self) -> None:
        now = self.get_clock().now()
        if self._start_ns is None:
            self._start_ns = now.nanoseconds
        q, qd, _ = self.law.at((now.nanoseconds - self._start_ns) * 1e-9)  # evaluated at the stamp
        message = self._message
        message.header.stamp = now.to_msg()
        message.position = q.tolist()
        message.velocity = qd.tolist()
        self._publisher.publish(message)


def main(args: Sequence[str] | None = None) -> int:
    """
    Run ``ros2 run manip_kinematics joint_state_demo``; exit 0, or 2 on a bad description.

    ``-h``/``--help`` prints the parameters and exits 0 without starting anything.
    """
    from manip_kinematics.ros.runner import run_node

    if wants_help(args):
        summary = (__doc__ or '').strip().split('\n\n')[0].replace('``', '')
        print(parameter_help(NODE_NAME, summary, DEMO_PARAMETERS), end='')
        return 0
    return run_node(JointStateDemo, args, NODE_NAME,
                    (DescriptionError, ParameterError, ParameterException))


if __name__ == '__main__':
    sys.exit(main())
