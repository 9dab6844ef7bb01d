<?xml version="1.0"?>
<!-- One intersection computer, everything under /intersection/<intersection_id>/: its controller
     (reservation_manager: AIM reservations or the fixed-time light, as the map's `control` of the
     intersection selects) and the online failure detector (FailureNet or a baseline on the listed
     cars within watch_radius of its box) with warnings to the cars in its own entrance zones.
     Topics: signal_state, detector_status, request_reservation (service, reservations only),
     release, failure_estimates, markers; warnings go to /<car>/intersection_warning.
     vehicles:=[car1,...] (the session's cars) is required: roslaunch refuses to start without it;
     an intersection_id that is not in the map stops both nodes with an error naming it.
     Start one per intersection of the map. The two nodes do not take each other down (no required)
     and both respawn; each publishes its part of the heartbeat (signal_state, detector_status). -->
<launch>
  <arg name="model" default="" doc="shipped model name (stream-lstm, stream-gru, stream-cfc, lstm, gru, cfc, mlp, speed-mlp, fft-mlp, speed-threshold, fft-threshold, kalman); empty: failure_detector.yaml's model, the deployed one"/>
  <arg name="checkpoint" default="" doc="a checkpoint/baseline file instead of a shipped model"/>
  <arg name="threshold" default="" doc="detection threshold Z_bar; empty: failure_detector.yaml's"/>
  <arg name="rate" default="" doc="Hz, pose sampling rate of the windows (must match the model); empty: failure_detector.yaml's rate_hz"/>
  <arg name="intersection_id" doc="REQUIRED: intersection of the map this computer serves (its namespace /intersection/ID/), e.g. I1 on the city, I0 on the figure-eight"/>
  <arg name="map" default="city"/>
  <arg name="vehicles" doc="REQUIRED: yaml list of the session's vehicle ids, watched by the detector and allowed to reserve, e.g. [car1,car2]"/>
  <arg name="watch_radius" default="5.0" doc="m, the detector watches cars within this distance of the box (0: everywhere)"/>
  <arg name="respawn_delay" default="1.0" doc="s before a crashed node is restarted"/>

  <group ns="intersection/$(arg intersection_id)">
    <node pkg="intersection_manager" type="failure_detector" name="failure_detector" output="screen"
          respawn="true" respawn_delay="$(arg respawn_delay)">
      <rosparam command="load" file="$(find intersection_manager)/config/failure_detector.yaml"/>
      <param name="model" value="$(arg model)" if="$(eval checkpoint == '' and model != '')"/>
      <param name="model" value="$(arg checkpoint)" unless="$(eval checkpoint == '')"/>
      <param name="threshold" value="$(arg threshold)" unless="$(eval threshold == '')"/>
      <param name="rate_hz" value="$(arg rate)" unless="$(eval rate == '')"/>
      <param name="intersection_id" value="$(arg intersection_id)"/>
      <param name="map_name" value="$(arg map)"/>
      <param name="watch_radius_m" value="$(arg watch_radius)"/>
      <rosparam param="vehicles" subst_value="true">$(arg vehicles)</rosparam>
    </node>

    <node pkg="intersection_manager" type="reservation_manager" name="reservation_manager" output="screen"
          respawn="true" respawn_delay="$(arg respawn_delay)">
      <rosparam command="load" file="$(find intersection_manager)/config/reservation_manager.yaml"/>
      <param name="intersection_id" value="$(arg intersection_id)"/>
      <param name="map" value="$(arg map)"/>
      <rosparam param="known_vehicles" subst_value="true">$(arg vehicles)</rosparam>
    </node>
  </group>
</launch>
