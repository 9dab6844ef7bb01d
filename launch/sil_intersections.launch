<?xml version="1.0"?>
<!-- One intersection computer (intersection.launch) per id of a comma list: starts the first and
     includes itself with the rest (roslaunch has no loops). minicity_sil.launch passes the ids of
     every intersection of its map. -->
<launch>
  <arg name="ids" doc="comma list of intersection ids, e.g. I1,I2,I3"/>
  <arg name="map" default="city"/>
  <arg name="vehicles" doc="yaml list of the session's vehicle ids, e.g. [car1,car2]"/>
  <arg name="model" default="" doc="empty: failure_detector.yaml's model (the deployed one)"/>
  <arg name="checkpoint" default=""/>
  <arg name="threshold" default="" doc="empty: failure_detector.yaml's"/>
  <arg name="head" value="$(eval str(arg('ids')).split(',')[0].strip())"/>
  <arg name="tail" value="$(eval ','.join(str(arg('ids')).split(',')[1:]))"/>

  <include file="$(dirname)/intersection.launch">
    <arg name="intersection_id" value="$(arg head)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="checkpoint" value="$(arg checkpoint)"/>
    <arg name="threshold" value="$(arg threshold)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="vehicles" value="$(arg vehicles)"/>
  </include>
  <include if="$(eval tail != '')" file="$(dirname)/sil_intersections.launch">
    <arg name="ids" value="$(arg tail)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="vehicles" value="$(arg vehicles)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="checkpoint" value="$(arg checkpoint)"/>
    <arg name="threshold" value="$(arg threshold)"/>
  </include>
</launch>
