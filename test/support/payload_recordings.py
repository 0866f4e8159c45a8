"""
Synthetic payload recordings for tests and the identification bench.

Joint motion, efforts by Pinocchio with the payload as a body of its own (plus Gaussian effort
noise), and real rosbag2 files written through rosbags.

Tests import it as ``from payload_recordings import ...``; the bench adds ``test/`` to
``sys.path`` first.
"""

from __future__ import annotations

from pathlib import Path

from manip_kinematics.model.description import inertia_matrix, RigidBody, Robot
from manip_kinematics.tools.trajectory_loads import interpolate, load_trajectory
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin
from support.reference_pinocchio import build

NS = 1_000_000_000
START_NS = 1_700_000_000 * NS
"""An epoch stamp, as a real driver writes."""
BAG_DELAY_NS = 250_000
"""Bag (receive) time after the header stamp."""

TOOL = RigidBody(
    1.7,
    np.array([0.015, -0.025, 0.07]),
    inertia_matrix(0.0041, 0.0052, 0.0033, 0.0004, -0.0003, 0.0002),
)
"""A gripper-sized payload with a COM off every axis and a full inertia tensor (about its COM)."""


def trajectory_motion(
    robot: Robot, trajectory_file: Path | str, rate_hz: float
) -> tuple[np.ndarray, ...]:
    """Stamps (int ns) and ``q, qd, qdd`` of a trajectory_loads YAML sampled at ``rate_hz``."""
    trajectory = load_trajectory(trajectory_file, robot)
    count = int(trajectory.time[-1] * rate_hz) + 1
    t = np.arange(count) / rate_hz
    q, qd, qdd = interpolate(trajectory, t)
    return START_NS + np.round(t * NS).astype(np.int64), q, qd, qdd


def sine_motion(
    robot: Robot,
    seconds: float,
    rate_hz: float,
    seed: int,
    amplitude: float = 0.8,
    frequency: float = 0.4,
) -> tuple[np.ndarray, ...]:
    """Stamps and ``q, qd, qdd`` of a sum of two sines per joint about a random pose (exciting)."""
    rng = np.random.default_rng(seed)
    t = (np.arange(int(seconds * rate_hz) + 1) / rate_hz)[:, None]
    centre = rng.uniform(-1.0, 1.0, robot.dof)
    a, w, phase = (
        x[:, None]
        for x in (  # (2, 1, n): two sines per joint
            rng.uniform(0.3, 1.0, (2, robot.dof)) * amplitude / 2,
            2 * np.pi * frequency * rng.uniform(0.5, 1.5, (2, robot.dof)),
            rng.uniform(0.0, 2 * np.pi, (2, robot.dof)),
        )
    )
    angle = w * t + phase  # (2, N, n)
    q = centre + (a * np.sin(angle)).sum(axis=0)
    qd = (a * w * np.cos(angle)).sum(axis=0)
    qdd = (-a * w**2 * np.sin(angle)).sum(axis=0)
    return START_NS + np.round(t[:, 0] * NS).astype(np.int64), q, qd, qdd


def pinocchio_efforts(
    robot: Robot,
    payload: RigidBody,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    noise: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """``rnea`` of the arm with ``payload`` on the gripper, plus N(0, noise^2) per joint effort."""
    arm = build(robot, payload)
    tau = np.array([pin.rnea(arm.model, arm.data, q[k], qd[k], qdd[k]) for k in range(q.shape[0])])
    return tau + np.random.default_rng(seed).normal(0.0, noise, tau.shape) if noise > 0.0 else tau


def write_effort_bag(
    path: Path,
    robot: Robot,
    stamps_ns: np.ndarray,
    q: np.ndarray,
    effort: np.ndarray,
    velocity: np.ndarray | None = None,
    storage: str = 'mcap',
    topic: str = '/joint_states',
    extra_joint: bool = True,
) -> Path:
    """
    Write a rosbag2 of JointState with efforts, as ``ros2 bag record`` writes one.

    The recording comes from joint_state_broadcaster: header stamps, bag times later, and
    (``extra_joint``) a gripper finger joint riding along first, whose effort interface is absent
    (NaN).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    names = (['finger_joint'] if extra_joint else []) + list(robot.joint_names)
    writer = Writer(path, version=9, storage_plugin=StoragePlugin[storage.upper()])
    writer.open()
    connection = writer.add_connection(topic, contract.JOINT_STATE_TYPE, typestore=store)
    empty = np.array([], dtype=np.float64)

    def row(values: np.ndarray, extra: float) -> np.ndarray:
        return (
            np.concatenate([[extra], values])
            if extra_joint
            else np.asarray(values, dtype=np.float64)
        )

    for k, stamp in enumerate(stamps_ns.tolist()):
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='',
        )
        message = types[contract.JOINT_STATE_TYPE](
            header=header,
            name=names,
            position=row(q[k], 0.01),
            velocity=empty if velocity is None else row(velocity[k], 0.0),
            effort=row(effort[k], np.nan),
        )
        writer.write(
            connection,
            stamp + BAG_DELAY_NS,
            bytes(store.serialize_cdr(message, contract.JOINT_STATE_TYPE)),
        )
    writer.close()
    return path
