"""
A stream of JointState messages made into samples ``(stamp, q, qd, qdd)``.

``rules`` (the rejection rules of one message), ``joint_stream`` (merging partial messages, the
integer-nanosecond timeline, resets, the estimator where derivatives are missing),
``estimation`` (Savitzky–Golay fits: causal live, non-causal offline) and ``external_loads``
(the tool-wrench input and the external wrench estimated from measured efforts, per sample).
No ROS.
"""

from manip_kinematics.stream.estimation import CausalSavitzkyGolay, smooth_derivatives
from manip_kinematics.stream.joint_stream import JointStream, Sample, StreamConfig, StreamStats

__all__ = [
    'CausalSavitzkyGolay', 'JointStream', 'Sample', 'StreamConfig', 'StreamStats',
    'smooth_derivatives',
]
