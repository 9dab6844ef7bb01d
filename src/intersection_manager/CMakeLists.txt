cmake_minimum_required(VERSION 3.0.2)
project(intersection_manager)

find_package(catkin REQUIRED)
catkin_python_setup()
catkin_package()

catkin_install_python(PROGRAMS
  nodes/failure_detector
  nodes/reservation_manager
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY config models DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
