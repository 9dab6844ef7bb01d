<?xml version="1.0"?>
<!-- The SIL MiniCity: simulated cars, motion capture, cameras and perception, publishing exactly
     what the hardware does. Include it, then one car.launch per car. -->
<launch>
  <arg name="cars" default="2" doc="number of cars (named car1..carN) or a yaml list of names, e.g. [car1,car7]"/>
  <arg name="map" default="city" doc="map name (minicity_common/config/maps/NAME.yaml) or a yaml path"/>
  <arg name="use_sim_time" default="false" doc="true: the simulator drives /clock"/>
  <arg name="real_time_factor" default="1.0" doc="sim s per wall s on sim time (0: as fast as possible)"/>
  <arg name="seed" default="0"/>
  <arg name="duration" default="0" doc="s of sim time after which the simulator (and this launch) ends; 0 = forever"/>
  <arg name="camera" default="true" doc="render the forward cameras"/>
  <arg name="camera_rate" default="15" doc="Hz per car"/>
  <arg name="clock_rate" default="100" doc="Hz of /clock on sim time (divides the 100 Hz step rate)"/>
  <arg name="mocap_rate" default="100" doc="Hz per car"/>
  <arg name="sim_cpu_priority" default="0" doc="nice of the sim's scheduling group (config/sim.yaml cpu_priority); -10 keeps the world from lagging the wall clock on a saturated machine"/>
  <arg name="lockstep" default="false" doc="on sim time, hold the clock while a car's lane detection or autonomy lags it (config/sim.yaml lockstep)"/>
  <arg name="intrinsics" default="$(find minicity_sim)/config/camera/front_camera_320x240.yaml" doc="the SIL camera: front_camera.yaml binned to the lane detector's 320 px (car.launch sim:=true gives the detector the same file)"/>
  <arg name="extrinsics" default="$(find minicity_common)/config/camera/front_camera_mount.yaml"/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>

  <node pkg="minicity_sim" type="sim" name="minicity_sim" output="screen" required="true">
    <rosparam command="load" file="$(find minicity_sim)/config/sim.yaml"/>
    <rosparam command="load" file="$(find minicity_sim)/config/vehicle.yaml" ns="vehicle"/>
    <rosparam command="load" file="$(find minicity_sim)/config/mocap.yaml" ns="mocap"/>
    <rosparam param="cars" subst_value="true">$(arg cars)</rosparam>
    <param name="map" value="$(arg map)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="duration" value="$(arg duration)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="clock_rate" value="$(arg clock_rate)"/>
    <param name="mocap/rate_hz" value="$(arg mocap_rate)"/>
    <param name="cpu_priority" value="$(arg sim_cpu_priority)"/>
    <param name="lockstep/enabled" value="$(arg lockstep)"/>
  </node>

  <!-- one camera node per car (sil_cameras.launch); cars is a count or a yaml list of names -->
  <arg name="camera_names" value="$(eval ','.join('car%d' % (k + 1) for k in range(int(cars))) if str(cars).strip().isdigit() else ','.join(n.strip() for n in str(cars).strip().strip('[]').split(',') if n.strip()))"/>
  <include if="$(arg camera)" file="$(dirname)/sil_cameras.launch">
    <arg name="names" value="$(arg camera_names)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="rate" value="$(arg camera_rate)"/>
    <arg name="intrinsics" value="$(arg intrinsics)"/>
    <arg name="extrinsics" value="$(arg extrinsics)"/>
  </include>
</launch>
