"""
Offline tools: one module per executable, plus ``bag/`` (rosbag2 I/O) and ``report/``.

========================  =====================================================================
executable                module
========================  =====================================================================
``process_bag``           :mod:`~manip_kinematics.tools.process_bag`: a bag of JointState to an
                          outputs bag, the loads CSV, the peak report and plots
``trajectory_loads``      :mod:`~manip_kinematics.tools.trajectory_loads`: the loads of a
                          planned JointTrajectory
``record_outputs``        :mod:`~manip_kinematics.tools.record`: the node's outputs into a bag
``identify_payload``      :mod:`~manip_kinematics.tools.identify_payload`
``propose_payload_poses`` :mod:`~manip_kinematics.tools.propose_payload_poses`
``urdf_to_yaml``          :mod:`~manip_kinematics.tools.urdf_to_yaml`
========================  =====================================================================

What every tool shares (the error a tool stops with, the staged output folder, progress, the
``main`` wrapper) is :mod:`~manip_kinematics.tools.common`. They reuse the batch core
(:func:`manip_kinematics.method.outputs.compute_outputs`) and the output table
(:mod:`manip_kinematics.wire.output_table`); none has its own copy of the math. ``rosbags`` and
``matplotlib`` are imported only when a tool needs them (the ``offline`` extra).
"""

from manip_kinematics.tools.common import EXIT_BAD_INPUT, run_tool, ToolError

__all__ = ['EXIT_BAD_INPUT', 'ToolError', 'run_tool']
