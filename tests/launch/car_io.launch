<?xml version="1.0"?>
<!-- Car-side nodes without the simulator, for integration tests that drive their inputs directly.
     The autonomy node's outputs are remapped under autonomy_under_test/ so they do not reach the mux. -->
<launch>
  <arg name="ns" default="cartest"/>
  <arg name="failure" default="nominal"/>
  <group ns="$(arg ns)">
    <node pkg="failure_injection" type="failure_manager" name="failure_manager" output="screen">
      <rosparam command="load" file="$(find failure_injection)/config/failure_manager.yaml"/>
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
    <node pkg="failure_injection" type="noisy_driver" name="noisy_driver" output="screen">
      <rosparam command="load" file="$(find failure_injection)/config/noisy_driver.yaml"/>
    </node>
    <node pkg="minicity_autonomy" type="lane_detector" name="lane_detector" output="screen">
      <rosparam command="load" file="$(find minicity_autonomy)/config/lane_detector.yaml"/>
    </node>
    <node pkg="minicity_autonomy" type="autonomy" name="autonomy" output="screen">
      <rosparam command="load" file="$(find minicity_autonomy)/config/autonomy.yaml"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/planner.yaml" ns="planner"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/controller.yaml" ns="controller"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/limits.yaml" ns="limits"/>
      <remap from="autonomy/cmd_raw" to="autonomy_under_test/cmd_raw"/>
      <remap from="safety/stop" to="autonomy_under_test/safety_stop"/>
    </node>
  </group>
</launch>
