cmake_minimum_required(VERSION 3.0.2)
project(minicity_hardware)

find_package(catkin REQUIRED COMPONENTS message_generation std_msgs)
catkin_python_setup()
add_message_files(FILES VescStateStamped.msg)
generate_messages(DEPENDENCIES std_msgs)
catkin_package(CATKIN_DEPENDS message_runtime std_msgs)

catkin_install_python(PROGRAMS
  nodes/camera_driver
  nodes/vesc_driver
  nodes/natnet_client
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY config DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
