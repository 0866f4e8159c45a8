"""
What goes over the wire: CDR bytes in and out, and the table of every published topic.

``cdr`` reads JointState (and WrenchStamped) straight from CDR bytes and fills output templates
made by a library serializer; ``output_table`` is the one table of the outputs (topic, type,
frame, value, gates) that everything which publishes, records or reports derives from;
``fill_plan`` lays one sample's numbers out for those templates. No ROS import.
"""

from manip_kinematics.wire.cdr import JointStateLayout, parse_joint_state, RawJointState
from manip_kinematics.wire.fill_plan import FillPlan
from manip_kinematics.wire.output_table import output_topics, TABLE, Topic

__all__ = [
    'FillPlan', 'JointStateLayout', 'RawJointState', 'TABLE', 'Topic', 'output_topics',
    'parse_joint_state',
]
