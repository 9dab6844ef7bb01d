<?xml version="1.0"?>
<package format="3">
  <name>minicity_msgs</name>
  <version>0.1.0</version>
  <description>Messages and services of the MiniCity FailureNet stack: failure estimates, warnings, reservations, lane lines, ground-truth failure status, collisions.</description>
  <maintainer email="minicity-dev@mit.edu">MiniCity FailureNet team</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
</package>
