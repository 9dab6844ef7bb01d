cmake_minimum_required(VERSION 3.0.2)
project(failure_injection)

find_package(catkin REQUIRED)
catkin_python_setup()
catkin_package()

catkin_install_python(PROGRAMS
  nodes/failure_manager
  nodes/joy_reader
  nodes/joy_teleop
  nodes/noisy_driver
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY config DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
