<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>manip_kinematics</name>
  <version>0.1.0</version>
  <description>Gripper velocity and acceleration and joint reactions of serial manipulators from live
    JointState, by the matrix method and d'Alembert kinetostatics.</description>
  <maintainer email="maintainers@manip-kinematics.org">manip_kinematics maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key was checked against ros/rosdistro (rosdep/python.yaml, rosdep/base.yaml and
       jazzy/distribution.yaml); test/test_dependencies.py keeps imports and keys in step. -->
  <!-- the optional compiled kernel (manip_kinematics/compiled/*.c): Python headers; the C compiler
       comes with the ROS build tools (rosdistro's base.yaml has no generic compiler key) -->
  <build_depend>python3-dev</build_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- kinematics_lifecycle_node (rclpy.lifecycle's services); the frames the node puts on TF -->
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- what kinematics.launch.py starts with rsp:=true and rviz:=true (rviz/manip_kinematics.rviz) -->
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <!-- The offline tools (process_bag, trajectory_loads, record_outputs); the node runs without.
       rosbags has no apt key, only this pip key: on Ubuntu 24.04 rosdep's pip installs need
       PIP_BREAK_SYSTEM_PACKAGES=1 (PEP 668), or pip install rosbags in a venv instead. -->
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- Parquet output and process_fleet (pip extra "fleet"): pyarrow and dask[distributed] have
       no rosdep key (rosdep/python.yaml, base.yaml of ros/rosdistro at 8468e88 name neither),
       so they are not declared here; the tools say how to pip install them when missing. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>pinocchio</test_depend>
  <test_depend>python3-sympy</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-mypy</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>
  <!-- ROS's package checks (test/test_flake8.py, test_pep257.py, test_xmllint.py). The three
       flake8 plugins that ament_flake8's own package.xml leaves commented out (for RHEL 9) are
       declared here, so that rosdep installs every check this package's CI runs. -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>ament_xmllint</test_depend>
  <test_depend>python3-flake8-blind-except</test_depend>
  <test_depend>python3-flake8-class-newline</test_depend>
  <test_depend>python3-flake8-deprecated</test_depend>
  <test_depend>python3-lxml</test_depend>
  <!-- example-robot-data (real URDFs in test_urdf.py, test_node.py) has neither a rosdep key
       nor a Jazzy release: pip install example-robot-data; without it those cases skip. -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
