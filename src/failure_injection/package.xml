<?xml version="1.0"?>
<package format="3">
  <name>failure_injection</name>
  <version>0.1.0</version>
  <description>Failure modes of the FailureNet paper injected into a MiniCity car, teleop, ground-truth labels.</description>
  <maintainer email="minicity-dev@mit.edu">MiniCity FailureNet team</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>ackermann_msgs</exec_depend>
  <exec_depend>minicity_msgs</exec_depend>
  <exec_depend>minicity_common</exec_depend>
</package>
