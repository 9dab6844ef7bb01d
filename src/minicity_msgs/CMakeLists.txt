cmake_minimum_required(VERSION 3.0.2)
project(minicity_msgs)

find_package(catkin REQUIRED COMPONENTS geometry_msgs message_generation std_msgs)
add_message_files(FILES
  CollisionEvent.msg
  DetectorHandover.msg
  FailureEstimate.msg
  FailureStatus.msg
  IntersectionWarning.msg
  LaneLine.msg
  LaneLines.msg
  ReservationRelease.msg
  SignalState.msg
)
add_service_files(FILES
  RequestReservation.srv
  SetFailureMode.srv
)
generate_messages(DEPENDENCIES geometry_msgs std_msgs)
catkin_package(CATKIN_DEPENDS geometry_msgs message_runtime std_msgs)
