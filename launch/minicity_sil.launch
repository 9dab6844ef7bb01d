<?xml version="1.0"?>
<!-- The whole MiniCity in SIL on one machine: simulator, up to three cars and the intersection
     computer. A car's argument is its failure mode, or "none" to leave it out; the cars present
     must be car1..carN in order (the simulator spawns N cars). -->
<launch>
  <arg name="car1" default="nominal"/>
  <arg name="car2" default="nominal"/>
  <arg name="car3" default="none"/>
  <arg name="model" default="gru"/>
  <arg name="checkpoint" default=""/>
  <arg name="threshold" default="0.5"/>
  <arg name="map" default="minicity"/>
  <arg name="use_sim_time" default="false"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="seed" default="0"/>
  <arg name="camera" default="true"/>
  <arg name="record" default="false" doc="also record the session with record.launch"/>
  <arg name="prefix" default="$(env HOME)/minicity_bags/sil"/>
  <arg name="n" value="$(eval 1 + (car2 != 'none') + (car3 != 'none'))"/>
  <arg name="vehicles" value="$(eval '[' + ','.join(c for c, m in (('car1', car1), ('car2', car2), ('car3', car3)) if m != 'none') + ']')"/>

  <include file="$(dirname)/sil.launch">
    <arg name="cars" value="$(arg n)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="use_sim_time" value="$(arg use_sim_time)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="camera" value="$(arg camera)"/>
  </include>
  <include file="$(dirname)/car.launch">
    <arg name="car" value="car1"/>
    <arg name="failure" value="$(arg car1)"/>
    <arg name="seed" value="$(eval seed * 100)"/>
    <arg name="map" value="$(arg map)"/>
  </include>
  <include if="$(eval car2 != 'none')" file="$(dirname)/car.launch">
    <arg name="car" value="car2"/>
    <arg name="failure" value="$(arg car2)"/>
    <arg name="seed" value="$(eval seed * 100 + 1)"/>
    <arg name="map" value="$(arg map)"/>
  </include>
  <include if="$(eval car3 != 'none')" file="$(dirname)/car.launch">
    <arg name="car" value="car3"/>
    <arg name="failure" value="$(arg car3)"/>
    <arg name="seed" value="$(eval seed * 100 + 2)"/>
    <arg name="map" value="$(arg map)"/>
  </include>
  <include file="$(dirname)/intersection.launch">
    <arg name="model" value="$(arg model)"/>
    <arg name="checkpoint" value="$(arg checkpoint)"/>
    <arg name="threshold" value="$(arg threshold)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="vehicles" value="$(arg vehicles)"/>
  </include>
  <include if="$(arg record)" file="$(dirname)/record.launch">
    <arg name="prefix" value="$(arg prefix)"/>
  </include>
</launch>
