"""
The kinematics node on JointStates shaped exactly as the joint_state_broadcaster sends them.

That is ros2_control's broadcaster; in-process over real DDS, checked against Pinocchio.

What the broadcaster publishes (read in ros2_controllers, branch jazzy,
joint_state_broadcaster/src/joint_state_broadcaster.cpp, ``init_joint_data``,
``init_joint_state_msg`` and ``update``; not run here, as no ros2_control installs):

- ``header.stamp`` is the controller manager's update time, ``header.frame_id`` the ``frame_id``
  parameter (default ``base_link``);
- ``name``: every joint that has a position, velocity or effort state interface, of *all*
  hardware (an arm and its gripper in one message); with a robot description and the defaults
  (``use_urdf_to_filter: true``, no ``joints`` parameter) only the URDF's non-fixed joints, in
  the order of ``urdf::Model::joints_``, a ``std::map``: sorted by name;
- ``position``, ``velocity``, ``effort``: always one value per name, and ``NaN``
  (``kUninitializedValue``) for every interface that a joint's hardware does not export: effort
  on mock_components and on many drives, velocity on position-only hardware.

The node must take the arm's joints from such messages: a NaN velocity estimated from positions
for that joint, a NaN effort ignored, the gripper's joints (unknown to the description) ignored
whatever they carry; and say on /diagnostics which velocities are estimated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

from conftest import joint_state, output_collector, wall_clock_ns
from manip_kinematics.stream.rules import REJECTION_REASONS
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from support.stream_drivers import (
    assert_exact,
    connect,
    Diagnostics,
    driver,
    jittered_stamps,
    motion_from,
    NS_PER_S,
    output_stamps,
    send,
    Truth,
    WINDOW,
)

pytestmark = pytest.mark.ros

NAN = math.nan
ROBOT = 'ur5e'
#: The broadcaster's default frame_id parameter.
BROADCASTER_FRAME_ID = 'base_link'
#: Joints of a gripper on other hardware, in the same message (a Robotiq 2F-85's driven joint
#: with a position interface only, and a passive knuckle whose interfaces are never read).
GRIPPER_POSITION = {'finger_joint': 0.42, 'right_outer_knuckle_joint': NAN}
#: Jitter of the controller manager's update time, as a fraction of the period (a real-time loop).
JITTER = 0.05
#: Constant-acceleration motion of ur5e (rad, rad/s, rad/s^2): the estimator is exact on it.
MOTION = ([0.1, -1.2, 1.4, -0.5, 1.2, 0.3], [0.3, -0.2, 0.4, 0.5, -0.6, 0.7],
          [1.0, -0.5, 0.8, -1.2, 0.6, 2.0])
#: Messages per run: a full window, then enough published samples to compare.
COUNT = WINDOW + 25


@dataclass(frozen=True)
class Hardware:
    """
    Which of the arm's joints export a velocity and an effort state interface.

    All export position; the broadcaster fills the others with NaN.
    """

    name: str
    velocity: tuple[str, ...]
    effort: tuple[str, ...]


ARM = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint',
       'wrist_1_joint', 'wrist_2_joint', 'wrist_3_joint')
#: ur_robot_driver on an e-series arm (500 Hz): position, velocity and effort of every joint.
UR_E_SERIES = Hardware('ur_e_series', ARM, ARM)
#: mock_components/GenericSystem with position and velocity state interfaces: no effort.
MOCK_COMPONENTS = Hardware('mock_components', ARM, ())
#: Position-only hardware (many servo buses, a position-only mock): no velocity, no effort.
POSITION_ONLY = Hardware('position_only', (), ())
#: A wrist on other, position-only hardware: velocity for the first three joints only.
MIXED = Hardware('mixed', ARM[:3], ARM[:3])


def broadcaster_message(stamp_ns: int, q: np.ndarray, qd: np.ndarray,
                        hardware: Hardware) -> JointState:
    """Return the broadcaster's JointState for the arm at ``(q, qd)`` and the gripper beside it."""
    values = {name: (q[k], qd[k]) for k, name in enumerate(ARM)}
    names = sorted([*ARM, *GRIPPER_POSITION])
    position, velocity, effort = [], [], []
    for name in names:
        if name in values:
            position.append(values[name][0])
            velocity.append(values[name][1] if name in hardware.velocity else NAN)
            measured = 10.0 + ARM.index(name)  # any number: the node does not use it
            effort.append(measured if name in hardware.effort else NAN)
        else:
            position.append(GRIPPER_POSITION[name])
            velocity.append(NAN)
            effort.append(NAN)
    message = joint_state(names, stamp_ns, position, velocity, effort)
    message.header.frame_id = BROADCASTER_FRAME_ID
    return message


def broadcaster_run(stamps: Sequence[int], hardware: Hardware, truth: Truth) -> list[JointState]:
    motion = motion_from(stamps[0], *MOTION)
    messages = []
    for s in stamps:
        q, qd, qdd = motion.at(s)
        truth.add(s, q, qd, qdd)
        messages.append(broadcaster_message(s, q, qd, hardware))
    return messages


def test_messages_are_shaped_as_the_broadcaster_publishes_them():
    """
    Check the test's own premise: the messages are shaped as the broadcaster's.

    Sorted names with the gripper among them, three full-length arrays, NaN exactly where an
    interface is absent.
    """
    message = broadcaster_message(1, np.arange(6.0), np.ones(6), MIXED)
    assert list(message.name) == ['elbow_joint', 'finger_joint', 'right_outer_knuckle_joint',
                                  'shoulder_lift_joint', 'shoulder_pan_joint', 'wrist_1_joint',
                                  'wrist_2_joint', 'wrist_3_joint']
    count = len(message.name)
    assert len(message.position) == len(message.velocity) == len(message.effort) == count
    nan_velocity = [n for n, v in zip(message.name, message.velocity) if math.isnan(v)]
    assert nan_velocity == ['finger_joint', 'right_outer_knuckle_joint', 'wrist_1_joint',
                            'wrist_2_joint', 'wrist_3_joint']
    nan_position = [n for n, p in zip(message.name, message.position) if math.isnan(p)]
    assert nan_position == ['right_outer_knuckle_joint']


@pytest.mark.parametrize('hardware', [UR_E_SERIES, MOCK_COMPONENTS, POSITION_ONLY, MIXED],
                         ids=lambda h: h.name)
@pytest.mark.parametrize(('rate_hz', 'compute_path'),
                         [(500.0, 'compiled'), (1000.0, 'compiled'), (1000.0, 'numpy')],
                         ids=['500Hz', '1kHz', '1kHz-numpy'])
def test_broadcaster_stream_matches_pinocchio_and_names_the_estimated_velocities(
        ros, rate_hz, compute_path, hardware):
    node = ros.kinematics_node(description=ROBOT, diagnostics_period=0.1,
                               compute_path=compute_path)
    assert node.compute_path == compute_path
    robot = node.robot
    assert robot.joint_names == ARM
    collector = output_collector(ros, robot)
    diagnostics = Diagnostics(ros, node)
    pub = driver(ros)
    connect(ros, [pub], collector)
    rng = np.random.default_rng(int(rate_hz) + len(hardware.velocity))
    period_ns = int(NS_PER_S / rate_hz)
    start = wall_clock_ns() - COUNT * period_ns
    stamps = jittered_stamps(rng, start, rate_hz, COUNT, jitter=JITTER)
    truth = Truth(robot)
    send(ros, node, pub, broadcaster_run(stamps, hardware, truth), collector)

    stats = node.stream_stats()
    assert stats.rejected == dict.fromkeys(REJECTION_REASONS, 0)
    assert node.faults == {'internal_error': 0, 'non_finite_output': 0}
    assert stats.processed == COUNT - (WINDOW - 1)  # every message once the window is full
    assert output_stamps(collector) == stamps[WINDOW - 1:]
    assert_exact(collector, truth)
    estimated = tuple(name for name in ARM if name not in hardware.velocity)
    assert stats.estimated_joints == estimated

    # the report of the period in which the last message arrived: it published in that period
    status = diagnostics.first(ros, lambda s: s.get('messages received') == str(COUNT))
    said = status['velocities estimated from positions']
    assert said == (', '.join(estimated) or 'none (all measured)')
    assert (status['level'], status['message']) == (b'\x00', 'publishing')


@pytest.mark.parametrize(('rate_hz', 'compute_path'),
                         [(500.0, 'compiled'), (1000.0, 'compiled'), (1000.0, 'numpy')],
                         ids=['500Hz', '1kHz', '1kHz-numpy'])
def test_broken_arm_values_reject_the_message_and_the_stream_goes_on(ros, rate_hz, compute_path):
    """
    Check that a broken arm value rejects that message only.

    A NaN or inf position of an arm joint, and an infinite velocity or effort (inf is no
    'absent' marker), reject that message only; the gripper's NaN never does.
    """
    node = ros.kinematics_node(description=ROBOT, compute_path=compute_path)
    assert node.compute_path == compute_path
    robot = node.robot
    collector = output_collector(ros, robot)
    pub = driver(ros)
    connect(ros, [pub], collector)
    rng = np.random.default_rng(3)
    period_ns = int(NS_PER_S / rate_hz)
    start = wall_clock_ns() - COUNT * period_ns
    stamps = jittered_stamps(rng, start, rate_hz, COUNT, jitter=JITTER)
    truth = Truth(robot)
    messages = broadcaster_run(stamps, UR_E_SERIES, truth)
    broken = {WINDOW + 2: ('position', 'elbow_joint', NAN),
              WINDOW + 5: ('position', 'wrist_3_joint', math.inf),
              WINDOW + 8: ('velocity', 'shoulder_pan_joint', -math.inf),
              WINDOW + 11: ('effort', 'wrist_1_joint', math.inf)}
    for k, (field, joint, value) in broken.items():
        values = list(getattr(messages[k], field))
        values[list(messages[k].name).index(joint)] = value
        setattr(messages[k], field, values)
    send(ros, node, pub, messages, collector)

    stats = node.stream_stats()
    assert stats.rejected == {**dict.fromkeys(REJECTION_REASONS, 0), 'non_finite': len(broken)}
    assert stats.processed == COUNT - (WINDOW - 1) - len(broken)
    published = [s for k, s in enumerate(stamps) if k >= WINDOW - 1 and k not in broken]
    assert output_stamps(collector) == published
    assert_exact(collector, truth)
