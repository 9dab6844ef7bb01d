<?xml version="1.0"?>
<!-- The whole MiniCity in SIL on one machine: simulator and cameras (sil.launch), N cars car1..carN
     (sil_cars.launch: one car.launch each) and one intersection computer per intersection of the
     map (sil_intersections.launch: one intersection.launch each, ids read from the map file). -->
<launch>
  <arg name="cars" default="2" doc="number of cars, named car1..carN"/>
  <arg name="modes" default="" doc="comma list of N failure modes, car1 first (nominal, periodic, lane_shift, speeding, manual); empty: all nominal"/>
  <arg name="model" default="" doc="empty: failure_detector.yaml's model (the deployed one)"/>
  <arg name="checkpoint" default=""/>
  <arg name="threshold" default="" doc="empty: failure_detector.yaml's"/>
  <arg name="map" default="city" doc="map name (minicity_common/config/maps/NAME.yaml) or a yaml path"/>
  <arg name="route_mode" default="mission" doc="the cars' route mode (car.launch): mission | scripted | random"/>
  <arg name="use_sim_time" default="false"/>
  <arg name="lockstep" default="false" doc="with use_sim_time: the clock waits for lagging cars (sil.launch)"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="clock_rate" default="100" doc="Hz of /clock on sim time"/>
  <arg name="seed" default="0"/>
  <arg name="camera" default="true"/>
  <arg name="camera_rate" default="15" doc="Hz per car"/>
  <arg name="mocap_rate" default="100" doc="Hz of each car's mocap pose (a divisor of the sim's 100 Hz step rate)"/>
  <arg name="sim_cpu_priority" default="0" doc="nice of the sim's scheduling group (sil.launch)"/>
  <arg name="camera_intrinsics" default="$(find minicity_sim)/config/camera/front_camera_320x240.yaml" doc="calibration of the SIL cameras, rendered and detected at its size"/>
  <arg name="record" default="false" doc="also record the session with record.launch"/>
  <arg name="prefix" default="$(env HOME)/minicity_bags/sil"/>
  <arg name="vehicles" value="$(eval '[' + ','.join('car%d' % (k + 1) for k in range(int(cars))) + ']')"/>
  <!-- the map's intersection ids, read with the yaml module (roslaunch's $(eval) has no import
       statement, hence exec); a name resolves as minicity_common.map.load_map resolves it -->
  <arg name="map_file" value="$(eval map if map.endswith(('.yaml', '.yml')) or '/' in map else find('minicity_common') + '/config/maps/' + map + '.yaml')"/>
  <arg name="intersections" value="$(eval (lambda g, path: exec('import yaml', g) or ','.join(str(i['id']) for i in g['yaml'].safe_load(open(path)).get('intersections') or []))(dict(), map_file))"/>

  <include file="$(dirname)/sil.launch">
    <arg name="cars" value="$(arg cars)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="use_sim_time" value="$(arg use_sim_time)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="clock_rate" value="$(arg clock_rate)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="camera" value="$(arg camera)"/>
    <arg name="camera_rate" value="$(arg camera_rate)"/>
    <arg name="mocap_rate" value="$(arg mocap_rate)"/>
    <arg name="sim_cpu_priority" value="$(arg sim_cpu_priority)"/>
    <arg name="intrinsics" value="$(arg camera_intrinsics)"/>
    <arg name="lockstep" value="$(arg lockstep)"/>
  </include>
  <include file="$(dirname)/sil_cars.launch">
    <arg name="cars" value="$(arg cars)"/>
    <arg name="modes" value="$(arg modes)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="camera_intrinsics" value="$(arg camera_intrinsics)"/>
    <arg name="route_mode" value="$(arg route_mode)"/>
  </include>
  <include if="$(eval intersections != '')" file="$(dirname)/sil_intersections.launch">
    <arg name="ids" value="$(arg intersections)"/>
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
