"""
A Pinocchio model built straight from a description's YAML text, without the package's loader.

The golden files (test/generate_msg_examples.py) and test/test_independent_refs.py need a model of
a description that does not pass through ``manip_kinematics.model.description``: a loader bug would
otherwise be baked into both sides of a comparison. This module reads the same YAML keys with
``yaml.safe_load`` and its own few lines of transform math, and lets Pinocchio place the bodies:

- ``origin: {xyz, rpy}``: ``Tr(xyz) Rz(yaw) Ry(pitch) Rx(roll)`` (URDF's fixed-axis rpy), composed
  here from the three elementary rotations;
- ``axis``: normalised, default x; the joint is ``JointModelRevoluteUnaligned`` or
  ``JointModelPrismaticUnaligned``;
- ``dh: {a, alpha, d, theta}`` (standard DH, ``Rz(theta + q) Tz(d + q) Tx(a) Rx(alpha)``): joint
  ``i`` sits at ``Tx(a_{i-1}) Rx(alpha_{i-1}) Rz(theta_i) Tz(d_i)`` and moves about or along its z
  (``JointModelRZ`` / ``JointModelPZ``); the link's mass data are given in DH frame ``i``, so the
  body is appended at the placement ``Tx(a_i) Rx(alpha_i)`` and Pinocchio moves it;
- the gripper frame is an operational frame at ``Tx(a_n) Rx(alpha_n)`` (DH) times its origin; the
  payload is a body appended to the last joint at the gripper placement.

Only what the bundled descriptions and test/random_chains.py use is supported; anything else is
refused (this is a reference, not a loader). Validation is the loader's job and is tested there.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

DEFAULT_GRAVITY = (0.0, 0.0, -9.80665)


@dataclass
class IndependentArm:
    """Pinocchio model and data, the gripper frame's id and the names read from the YAML."""

    model: pin.Model
    data: pin.Data
    gripper_frame: int
    name: str
    base_frame: str
    gripper_name: str
    joint_names: list[str]
    joint_types: list[str]
    link_names: list[str]


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _origin(entry: Any) -> pin.SE3:
    """``{xyz, rpy}`` (either may be missing, meaning zeros) as an SE3."""
    entry = entry or {}
    roll, pitch, yaw = (float(v) for v in entry.get('rpy', (0.0, 0.0, 0.0)))
    xyz = np.array([float(v) for v in entry.get('xyz', (0.0, 0.0, 0.0))])
    return pin.SE3(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll), xyz)


def dh_trailing(a: float, alpha: float) -> pin.SE3:
    """``Tx(a) Rx(alpha)``."""
    return pin.SE3(rot_x(alpha), np.array([a, 0.0, 0.0]))


def dh_leading(d: float, theta: float) -> pin.SE3:
    """``Rz(theta) Tz(d)``."""
    return pin.SE3(rot_z(theta), np.array([0.0, 0.0, d]))


def _inertia(body: dict[str, Any]) -> pin.Inertia:
    terms = {k: float(v) for k, v in (body.get('inertia') or {}).items()}
    ixx, iyy, izz = terms.get('ixx', 0.0), terms.get('iyy', 0.0), terms.get('izz', 0.0)
    ixy, ixz, iyz = terms.get('ixy', 0.0), terms.get('ixz', 0.0), terms.get('iyz', 0.0)
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    com = np.array([float(v) for v in body.get('com', (0.0, 0.0, 0.0))])
    return pin.Inertia(float(body.get('mass', 0.0)), com, tensor)


def build_from_dict(description: dict[str, Any]) -> IndependentArm:
    """Build the Pinocchio model of a description mapping (module doc)."""
    model = pin.Model()
    model.gravity.linear = np.array(
        [float(v) for v in description.get('gravity', DEFAULT_GRAVITY)]
    )
    parent, trailing = 0, pin.SE3.Identity()
    names, types, links = [], [], []
    for joint in description['joints']:
        kind = joint['type']
        if kind not in ('revolute', 'prismatic'):
            raise ValueError(f"joint {joint.get('name')!r}: unsupported type {kind!r}")
        link = joint['link']
        if 'dh' in joint:
            dh = {k: float(v) for k, v in joint['dh'].items()}
            placement = trailing * dh_leading(dh.get('d', 0.0), dh.get('theta', 0.0))
            joint_model = pin.JointModelRZ() if kind == 'revolute' else pin.JointModelPZ()
            trailing = dh_trailing(dh.get('a', 0.0), dh.get('alpha', 0.0))
            body_placement = trailing
        else:
            placement = trailing * _origin(joint.get('origin'))
            axis = np.array([float(v) for v in joint.get('axis', (1.0, 0.0, 0.0))])
            axis /= np.linalg.norm(axis)
            if kind == 'revolute':
                joint_model = pin.JointModelRevoluteUnaligned(axis)
            else:
                joint_model = pin.JointModelPrismaticUnaligned(axis)
            trailing = pin.SE3.Identity()
            body_placement = pin.SE3.Identity()
        parent = model.addJoint(parent, joint_model, placement, str(joint['name']))
        model.appendBodyToJoint(parent, _inertia(link), body_placement)
        names.append(str(joint['name']))
        types.append(kind)
        links.append(str(link['name']))
    gripper = description.get('gripper') or {}
    gripper_placement = trailing * _origin(gripper.get('origin'))
    payload = description.get('payload')
    if payload:
        model.appendBodyToJoint(parent, _inertia(payload), gripper_placement)
    frame = model.addFrame(
        pin.Frame('independent_M', parent, 0, gripper_placement, pin.FrameType.OP_FRAME)
    )
    return IndependentArm(
        model,
        model.createData(),
        frame,
        str(description['name']),
        str(description.get('base_frame', 'base')),
        str(gripper.get('name', 'gripper')),
        names,
        types,
        links,
    )


def build_from_text(text: str) -> IndependentArm:
    """:func:`build_from_dict` of YAML text read with ``yaml.safe_load``."""
    return build_from_dict(yaml.safe_load(text))


def link_rotations(arm: IndependentArm, q: np.ndarray) -> np.ndarray:
    """``R_i(q)`` of every link frame (the joint frame after its motion), ``(n, 3, 3)``."""
    pin.forwardKinematics(arm.model, arm.data, np.asarray(q, dtype=float))
    return np.array([arm.data.oMi[i + 1].rotation.copy() for i in range(arm.model.njoints - 1)])
