<?xml version="1.0"?>
<package format="3">
  <name>minicity_experiments</name>
  <version>0.1.0</version>
  <description>MiniCity experiments: batch SIL city, data generation, deployment/safety/driving evaluations, the minicity CLI, the ROS session harness.</description>
  <maintainer email="minicity-dev@mit.edu">MiniCity FailureNet team</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>
  <exec_depend>minicity_common</exec_depend>
  <exec_depend>minicity_sim</exec_depend>
  <exec_depend>failure_injection</exec_depend>
  <exec_depend>minicity_autonomy</exec_depend>
  <exec_depend>minicity_hardware</exec_depend>
  <exec_depend>intersection_manager</exec_depend>
  <exec_depend>minicity_learning</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosbag</exec_depend>
</package>
