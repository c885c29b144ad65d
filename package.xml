<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>zmp_mm_control</name>
  <version>0.1.0</version>
  <description>
    Whole-body operational-space torque control of a 7-dof arm on a differential-drive base with
    on-line tip-over avoidance based on a ZMP disturbance observer (Mohy El Dine et al., ROBIO 2018):
    PyBullet plant, controller, ZMP observer, trajectory generator, MCAP recorder, player, analysis.
  </description>
  <maintainer email="zmp-mm-control@example.org">zmp_mm_control developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys: ROS packages by name, the rest rosdep keys of ros/rosdistro rosdep/python.yaml.
       test/system/test_package.py holds them together with requirements.txt and the imports. -->
  <buildtool_depend>python3-setuptools</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <!-- mcap itself has no rosdep key; mcap-ros2-support (pip) requires it -->
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
