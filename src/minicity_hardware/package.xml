<?xml version="1.0"?>
<package format="3">
  <name>minicity_hardware</name>
  <version>0.1.0</version>
  <description>Drivers of a real MiniCity car: camera (OpenCV), VESC motor controller (serial), OptiTrack NatNet motion capture client, calibration.</description>
  <maintainer email="minicity-dev@mit.edu">MiniCity FailureNet team</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <exec_depend>message_runtime</exec_depend>
  <exec_depend>rospy</exec_depend>
  <depend>std_msgs</depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>ackermann_msgs</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-serial</exec_depend>
  <exec_depend>minicity_common</exec_depend>
</package>
