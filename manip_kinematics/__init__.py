"""manip_kinematics: gripper velocity and acceleration and joint reactions of serial manipulators,
by the matrix method and d'Alembert kinetostatics."""

__all__ = ["__version__"]
__version__ = "0.1.0"
