<?xml version="1.0"?>
<!-- Car-side nodes without the simulator, for integration tests that drive their inputs directly. -->
<launch>
  <arg name="ns" default="cartest"/>
  <arg name="failure" default="nominal"/>
  <group ns="$(arg ns)">
    <node pkg="failure_injection" type="failure_manager" name="failure_manager" output="screen">
      <param name="mode" value="$(arg failure)"/>
      <param name="seed" value="3"/>
    </node>
    <node pkg="minicity_autonomy" type="command_mux" name="command_mux" output="screen">
      <rosparam command="load" file="$(find minicity_autonomy)/config/mux.yaml"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/limits.yaml" ns="limits"/>
    </node>
    <node pkg="failure_injection" type="joy_teleop" name="joy_teleop" output="screen">
      <rosparam command="load" file="$(find failure_injection)/config/teleop.yaml"/>
    </node>
    <node pkg="failure_injection" type="noisy_driver" name="noisy_driver" output="screen"/>
    <node pkg="minicity_autonomy" type="lane_detector" name="lane_detector" output="screen">
      <rosparam command="load" file="$(find minicity_autonomy)/config/lane_detector.yaml"/>
    </node>
  </group>
</launch>
