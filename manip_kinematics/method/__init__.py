"""
The paper's method: kinematics by the matrix method, reactions by d'Alembert kinetostatics.

``reference`` states it plainly, one formula a line (the specification every fast path is held
to); ``kinematics`` and ``kinetostatics`` evaluate it on N samples; ``outputs`` puts both behind
:func:`compute_outputs` with a caller-owned :class:`Workspace`; ``external`` adds the gripper
Jacobian and external wrenches; ``payload_regressor``, ``identification`` and ``payload_poses``
identify a payload from measured efforts. numpy only, no ROS.
"""

from manip_kinematics.method.outputs import (
    compute_outputs,
    make_workspace,
    Outputs,
    Workspace,
    WrenchFrame,
)

__all__ = ['Outputs', 'Workspace', 'WrenchFrame', 'compute_outputs', 'make_workspace']
