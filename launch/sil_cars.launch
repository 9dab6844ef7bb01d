<?xml version="1.0"?>
<!-- Cars car<first>..car<cars> of minicity_sil.launch, one car.launch each: includes itself for the
     next car (roslaunch has no loops). modes: comma list, one failure mode per car (car1 first), or
     empty for all nominal. -->
<launch>
  <arg name="cars" doc="number of cars N (car1..carN)"/>
  <arg name="modes" default="" doc="comma list of N failure modes, or empty: all nominal"/>
  <arg name="first" default="1" doc="index of the car this level starts"/>
  <arg name="seed" default="0" doc="session seed: car k gets seed*100 + k - 1"/>
  <arg name="map" default="city"/>
  <arg name="route_mode" default="mission" doc="car.launch route_mode"/>
  <arg name="camera_intrinsics" default="$(find minicity_sim)/config/camera/front_camera_320x240.yaml" doc="the SIL camera's calibration, for the lane detectors"/>
  <arg name="all_nominal" value="$(eval str(arg('modes')).strip() == '')"/>
  <!-- a modes list of the wrong length stops roslaunch, naming this undefined arg -->
  <arg name="checked" value="$(eval 1 if arg('all_nominal') or str(arg('modes')).count(',') + 1 == int(arg('cars')) else arg('modes_must_list_one_failure_mode_per_car'))"/>

  <include file="$(dirname)/car.launch">
    <arg name="car" value="car$(arg first)"/>
    <arg name="failure" value="$(eval 'nominal' if arg('all_nominal') else str(arg('modes')).split(',')[int(arg('first')) - 1].strip())"/>
    <arg name="seed" value="$(eval int(arg('seed')) * 100 + int(arg('first')) - 1)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="sim_camera_intrinsics" value="$(arg camera_intrinsics)"/>
    <arg name="route_mode" value="$(arg route_mode)"/>
  </include>
  <include if="$(eval int(arg('first')) &lt; int(arg('cars')))" file="$(dirname)/sil_cars.launch">
    <arg name="cars" value="$(arg cars)"/>
    <arg name="modes" value="$(arg modes)"/>
    <arg name="first" value="$(eval int(arg('first')) + 1)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="camera_intrinsics" value="$(arg camera_intrinsics)"/>
    <arg name="route_mode" value="$(arg route_mode)"/>
  </include>
</launch>
