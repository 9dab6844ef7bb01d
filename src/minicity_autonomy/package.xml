<?xml version="1.0"?>
<package format="3">
  <name>minicity_autonomy</name>
  <version>0.1.0</version>
  <description>Onboard autonomy of a MiniCity car: lane detection, planning, control, command arbitration.</description>
  <maintainer email="minicity-dev@mit.edu">MiniCity FailureNet team</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>ackermann_msgs</exec_depend>
  <exec_depend>minicity_msgs</exec_depend>
  <exec_depend>minicity_common</exec_depend>
  <exec_depend>failure_injection</exec_depend>
</package>
