"""
Where the node's robot comes from: the URDF's warnings in the node's log, hints for misspelt names.

The warnings of a URDF (links without ``<inertial>``) reach the ROS log and so /rosout, as
robot_state_publisher's do, and not Python's ``warnings`` on stderr.
"""

from __future__ import annotations

from pathlib import Path
import warnings

from manip_kinematics.model.urdf import UrdfWarning
from manip_kinematics.ros.params import ParameterError
import pytest
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
UR5E_URDF = ROOT / 'urdf' / 'ur5e.urdf'  # tool0 has no <inertial>
#: /rosout's QoS in rcl (rcl/logging_rosout.c): reliable, transient local, depth 1000.
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_urdf_warnings_go_to_the_node_log_and_rosout_not_to_python_warnings(ros):
    logs: list[Log] = []
    ros.node('rosout_listener').create_subscription(Log, '/rosout', logs.append, ROSOUT_QOS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        node = ros.kinematics_node(urdf_path=str(UR5E_URDF), base_link='base', tip_link='tool0')
    assert not [w for w in caught if issubclass(w.category, UrdfWarning)]
    logger = node.get_logger().name

    def warned() -> bool:
        return any(log.name == logger and log.level == Log.WARN
                   and 'links without <inertial>, taken as massless: tool0' in log.msg
                   for log in logs)

    assert ros.wait_for(warned), [(log.name, log.msg) for log in logs]


def test_a_misspelt_tip_link_is_refused_with_a_suggestion(ros):
    with pytest.raises(ParameterError,
                       match=r"urdf_path.*tip_link 'tool_0' is not a link of the URDF "
                             r"\(did you mean 'tool0'\?\)"):
        ros.kinematics_node(urdf_path=str(UR5E_URDF), base_link='base', tip_link='tool_0')
