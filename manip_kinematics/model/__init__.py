"""
The robot model: what an arm is, read and checked from a YAML description or a URDF.

``description`` (the immutable :class:`Robot`, its joints, links and gripper; the YAML loader),
``schema`` (the key-by-key checks and magnitude limits), ``transforms`` (rpy, DH, 4x4),
``names`` (joint names as topic tokens), ``bounded_input`` (bounded reads and the safe YAML
loader), ``urdf_tree`` and ``urdf`` (a URDF's serial chain as a :class:`Robot`), ``payload``
(the payload parameters). No ROS; nothing here computes motion.
"""

from manip_kinematics.model.description import (
    Joint,
    JointType,
    load_description,
    RigidBody,
    Robot,
    robot_from_dict,
)
from manip_kinematics.model.urdf import robot_from_urdf, robot_from_urdf_file

__all__ = [
    'Joint', 'JointType', 'RigidBody', 'Robot', 'load_description', 'robot_from_dict',
    'robot_from_urdf', 'robot_from_urdf_file',
]
