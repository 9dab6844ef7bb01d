<?xml version="1.0"?>
<package format="3">
  <name>ackermann_msgs</name>
  <version>1.0.2</version>
  <description>
    The standard ROS ackermann_msgs definitions (AckermannDrive, AckermannDriveStamped), carried in
    this workspace because Debian does not package them. Field names, types and md5sums are identical
    to the upstream package, so RACECAR/F1TENTH-style drivers accept these messages. The setup script
    ignores this copy when the system already provides ackermann_msgs.
  </description>
  <maintainer email="minicity-dev@mit.edu">MiniCity FailureNet team</maintainer>
  <license>BSD</license>
  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
</package>
