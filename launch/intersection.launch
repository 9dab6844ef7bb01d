<?xml version="1.0"?>
<!-- The intersection computer: reservation manager (AIM tiles) and the online failure detector
     (FailureNet or a baseline on every listed car's mocap pose) with warnings to approaching cars.
     vehicles:=[car1,...] (the session's cars) is required: roslaunch refuses to start without it.
     The two nodes do not take each other down (no required) and both respawn; each publishes its
     part of the heartbeat (/intersection/signal_state, /intersection/detector_status). -->
<launch>
  <arg name="model" default="gru" doc="shipped model name (lstm, gru, cfc, mlp, speed-mlp, fft-mlp, speed-threshold, fft-threshold, kalman)"/>
  <arg name="checkpoint" default="" doc="a checkpoint/baseline file instead of a shipped model"/>
  <arg name="threshold" default="0.5" doc="detection threshold Z_bar"/>
  <arg name="rate" default="2.0" doc="Hz, pose sampling rate of the windows (must match the model)"/>
  <arg name="intersection_id" default="I0"/>
  <arg name="map" default="minicity"/>
  <arg name="vehicles" doc="REQUIRED: yaml list of the session's vehicle ids, watched by the detector and allowed to reserve, e.g. [car1,car2]"/>
  <arg name="respawn_delay" default="1.0" doc="s before a crashed node is restarted"/>

  <node pkg="intersection_manager" type="failure_detector" name="failure_detector" output="screen"
        respawn="true" respawn_delay="$(arg respawn_delay)">
    <rosparam command="load" file="$(find intersection_manager)/config/failure_detector.yaml"/>
    <param name="model" value="$(arg model)" if="$(eval checkpoint == '')"/>
    <param name="model" value="$(arg checkpoint)" unless="$(eval checkpoint == '')"/>
    <param name="threshold" value="$(arg threshold)"/>
    <param name="rate_hz" value="$(arg rate)"/>
    <param name="intersection_id" value="$(arg intersection_id)"/>
    <param name="map_name" value="$(arg map)"/>
    <rosparam param="vehicles" subst_value="true">$(arg vehicles)</rosparam>
  </node>

  <node pkg="intersection_manager" type="reservation_manager" name="reservation_manager" output="screen"
        respawn="true" respawn_delay="$(arg respawn_delay)">
    <rosparam command="load" file="$(find intersection_manager)/config/reservation_manager.yaml"/>
    <param name="intersection_id" value="$(arg intersection_id)"/>
    <param name="map" value="$(arg map)"/>
    <rosparam param="known_vehicles" subst_value="true">$(arg vehicles)</rosparam>
  </node>
</launch>
