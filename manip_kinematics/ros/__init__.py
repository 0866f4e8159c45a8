"""
The ROS 2 adapter: the node, its parameters, inputs, outputs and diagnostics.

``node`` (:class:`~manip_kinematics.ros.node.KinematicsNode`, the ``kinematics_node``
executable), ``runner`` (init, executor, signals, exit status), ``params``, ``robot_source``,
``joint_state_input``, ``live_path`` (one input from bytes to published outputs),
``messages``, ``qos_events``, ``diagnostics``, ``external_node`` and ``demo`` (the
``joint_state_demo`` publisher). Every module here but ``diagnostics`` imports rclpy; nothing is
imported on ``import manip_kinematics.ros``, so that ``python -m manip_kinematics.ros.node``
runs its module once.
"""

__all__: list[str] = []
