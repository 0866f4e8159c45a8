"""
manip_kinematics: gripper motion and joint reactions of serial manipulators.

Gripper velocity and acceleration by the matrix method, and joint reactions by d'Alembert
kinetostatics.
"""

__all__ = ['__version__']
__version__ = '0.1.0'
