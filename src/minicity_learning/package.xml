<?xml version="1.0"?>
<package format="3">
  <name>minicity_learning</name>
  <version>0.1.0</version>
  <description>Offline learning and data for FailureNet: bag I/O, datasets, training, evaluation.</description>
  <maintainer email="minicity-dev@mit.edu">MiniCity FailureNet team</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>
  <exec_depend>minicity_common</exec_depend>
  <exec_depend>failure_injection</exec_depend>
  <exec_depend>intersection_manager</exec_depend>
</package>
