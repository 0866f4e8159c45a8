# Parameters of kinematics_node, each with its default. Use with
#   ros2 run manip_kinematics kinematics_node --ros-args --params-file kinematics_node.params.yaml
# Read-only after start-up unless marked "runtime". Units: SI (m, kg, s, rad), REP 103.
# Keyed "/**" (any node name, any namespace), so it applies as well to a renamed or namespaced
# node (-r __node:=arm_kinematics -r __ns:=/arm, or a launch file's name= and namespace=).
/**:
  ros__parameters:
    # --- robot model: a YAML description, or a URDF (file, string or transient-local topic) ---
    description: angular_3dof        # YAML path or bundled name; ignored when a URDF source is set
    urdf_path: ""                    # URDF file ("" = unused)
    robot_description: ""            # URDF XML text ("" = unused)
    robot_description_topic: ""      # e.g. /robot_description (std_msgs/String, transient local); "" = off
    base_link: ""                    # URDF: first link of the chain (required with a URDF source)
    tip_link: ""                     # URDF: last link; its origin (+ tip_offset) is the gripper centre M
    tip_offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # URDF: [x, y, z, roll, pitch, yaw] in the tip link
    gripper_frame: ""                # URDF: gripper frame if tip_offset is not 0 ("": <tip>_gripper)
    off_chain_links: error           # URDF: links off the chain on moving joints: error | ignore | lump

    # --- outputs ---
    frame_prefix: ""                 # before every frame_id, as robot_state_publisher does
    wrench_frame: link               # reactions/<joint> axes: link | base (moment about the joint origin)
    input_qos: reliable              # joint_states QoS: reliable | sensor_data (best effort)
    publish_unstamped: true          # gripper/twist, gripper/accel (+ _local)
    publish_local: true              # the gripper-axes forms (*_local, *_local_stamped)
    publish_stamped: true            # gripper/*_stamped twins
    publish_reactions: true          # reactions/<joint>
    publish_efforts: true            # joint_efforts
    publish_serialized: true         # publish CDR bytes laid out once by rclpy; false: message objects
    executor: events                 # events (EventsExecutor: 1 kHz with p99 <= 2 ms) | single (SingleThreadedExecutor)
    compute_path: auto               # auto (compiled kernel if built, else numpy + warning) | numpy | compiled
    publish_external_wrench: true    # gripper/external_wrench, for inputs with efforts of every joint
    publish_effort_residual: true    # joint_efforts_residual (measured minus drive efforts), same inputs
    publish_drive_efforts: true      # joint_efforts_drive (rigid body + friction + armature qdd + offset), same inputs
    effort_meaning: description      # description | torque | current | gravity_compensated | none (docs/drives.md)
    diagnostics_period: 1.0          # s, /diagnostics period; 0 = off
    echo_period: 0.0                 # runtime; s, log a one-line summary at most this often; 0 = off

    # --- wrist force/torque sensor (docs/external_loads.md) ---
    tool_wrench:
      enabled: false                 # subscribe to tool_wrench (WrenchStamped, best effort)
      convention: on_gripper         # on_gripper (environment on gripper) | by_gripper (its negative)

    # --- external torques and contact (docs/contact.md) ---
    external_estimator: residual     # residual (model with estimated accelerations) | momentum_observer
    observer:
      gain: [50.0]                   # K_O (1/s): one for every joint, or one per joint
    contact:
      threshold: [0.0]               # N m or N, one or one per joint; [0.0]: from the calibration
      calibration: 2.0               # s of free motion after start-up that set the thresholds
      factor: 8.0                    # threshold = factor x rms of tau_ext over the calibration
      floor: 0.0                     # N m or N: no calibrated threshold below it (friction peaks)
    publish_external_torques: true   # joint_external_torques (JointState, effort tau_ext), with the observer
    publish_contact: true            # gripper/contact (Bool, one per sample), with the observer
    publish_contact_joints: true     # contact/<joint> (Bool: that joint above its threshold), with the observer

    # --- JointState stream: estimator, merging, time, limits ---
    estimator:
      method: savgol                 # savgol (Savitzky-Golay fit; compiled fast path) | kalman (Python path); docs/estimation.md
      window: 15                     # samples in the causal Savitzky-Golay fit (kalman: before the first estimate, >= 50)
      order: 2                       # polynomial order of the fit to velocities (positions: order + 1)
      kalman:
        process_noise: 10.0          # runtime; rad^2/s^7, > 0: density of the jerk's random walk
        position_noise: 2.0e-06      # rad or m (1 sigma) of the positions
        velocity_noise: 0.001        # rad/s or m/s (1 sigma) of measured velocities
    max_age: 0.1                     # s, every joint's newest value must be this fresh
    reset_gap: 0.25                  # s, a longer stamp gap resets the estimator
    limits:
      max_abs_position: 10000.0      # rad or m; larger values are rejected
      max_abs_velocity: 10000.0      # rad/s or m/s
      max_abs_effort: 10000000.0     # N m or N

    # --- payload (runtime; validated, a refused change keeps the old payload) ---
    # The defaults come from the description's payload, so they are not set here (setting them
    # here would give every robot this file's payload). To set one, uncomment it:
    # payload:
    #   mass: 1.0                    # kg
    #   com: [0.0, 0.0, 0.03]        # m, gripper frame
    #   inertia: {ixx: 0.0006, iyy: 0.0006, izz: 0.0006, ixy: 0.0, ixz: 0.0, iyz: 0.0}   # kg m^2 about the COM
