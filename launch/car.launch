<?xml version="1.0"?>
<!-- One MiniCity car's onboard stack in its namespace:
     camera -> lane_detector -> autonomy (planner + controller) -> noisy_driver -> command_mux -> motor driver,
     with failure_manager publishing the ground-truth failure status every part reads.
     sim:=true talks to the SIL (sil.launch); sim:=false starts the car's drivers (car_hardware.launch: camera,
     VESC, optionally mocap) with the calibration in minicity_hardware/config/cars/<car>/. -->
<launch>
  <arg name="car" default="car1" doc="car name = namespace = mocap rigid body name"/>
  <arg name="sim" default="true" doc="true: SIL topics; false: the car's real camera and motor driver"/>
  <arg name="failure" default="nominal" doc="nominal | periodic | lane_shift | speeding | manual"/>
  <arg name="profile" default="" doc="failure profile name or yaml path (default: the mode's profile)"/>
  <arg name="allow_failure_injection" default="false" doc="sim:=false only: allow failure_status changes and set_failure_mode (shipped profiles by name) on a real car; ROS 1 has no authentication"/>
  <arg name="inject" value="$(eval arg('sim') or arg('allow_failure_injection'))"/>
  <arg name="seed" default="0" doc="seed of the run's drawn parameters, routes and noise"/>
  <arg name="map" default="city" doc="map name (minicity_common/config/maps/NAME.yaml) or a yaml path"/>
  <arg name="route_mode" default="mission" doc="mission: seeded destinations, shortest routes (minicity_autonomy.missions) | scripted: cycle planner.yaml route_turns | random"/>
  <arg name="joystick" default="false" doc="start joy_teleop (a person drives through the mux's teleop input)"/>
  <arg name="joy_device" default="" doc="joystick for joy_reader: a path (/dev/input/js0, /dev/input/by-id/...-joystick or ...-event-joystick) or its name (e.g. 'Logitech Gamepad F710'); empty: use an external joy node"/>
  <arg name="mocap_topic" default="/vrpn_client_node/$(arg car)/pose"/>
  <arg name="sim_camera_intrinsics" default="$(find minicity_sim)/config/camera/front_camera_320x240.yaml" doc="sim:=true: calibration of the SIL camera (sil.launch arg intrinsics)"/>
  <arg name="hw_camera_topic" default="camera/image_raw" doc="real camera driver topic (sim:=false)"/>
  <arg name="hw_motor_topic" default="vesc/high_level/ackermann_cmd_mux/input/nav_0" doc="real motor driver input (sim:=false)"/>
  <arg name="camera_device" default="/dev/camera" doc="sim:=false: camera (udev name, index, GStreamer pipeline or video file)"/>
  <arg name="vesc_port" default="/dev/vesc" doc="sim:=false: VESC serial device (udev name)"/>
  <arg name="mocap" default="none" doc="sim:=false: none (mocap.launch runs once for the city) | natnet | vrpn with this car"/>
  <arg name="mocap_server" default="" doc="sim:=false with mocap natnet | vrpn: the Motive / VRPN server address (required)"/>
  <arg name="perception_timeout" default="0.5" doc="s; the car stops when its perceived_cars (obstacle sensor) report is older; 0 = a car without an obstacle sensor (no check, no collision avoidance)"/>

  <group ns="$(arg car)">
    <node pkg="failure_injection" type="failure_manager" name="failure_manager" output="screen" respawn="true" respawn_delay="1">
      <rosparam command="load" file="$(find failure_injection)/config/failure_manager.yaml"/>
      <param name="allow_failure_injection" value="$(arg inject)"/>
      <param name="vehicle_id" value="$(arg car)"/>
      <param name="mode" value="$(arg failure)"/>
      <param name="profile" value="$(arg profile)"/>
      <param name="seed" value="$(arg seed)"/>
    </node>

    <node pkg="minicity_autonomy" type="lane_detector" name="lane_detector" output="screen" respawn="true" respawn_delay="1">
      <rosparam command="load" file="$(find minicity_autonomy)/config/lane_detector.yaml"/>
      <remap unless="$(arg sim)" from="camera/image_raw" to="$(arg hw_camera_topic)"/>
      <param if="$(arg sim)" name="camera_intrinsics" value="$(arg sim_camera_intrinsics)"/>
      <param unless="$(arg sim)" name="camera_intrinsics" value="$(find minicity_hardware)/config/cars/$(arg car)/camera_intrinsics.yaml"/>
      <param unless="$(arg sim)" name="camera_extrinsics" value="$(find minicity_hardware)/config/cars/$(arg car)/camera_mount.yaml"/>
    </node>

    <node pkg="minicity_autonomy" type="autonomy" name="autonomy" output="screen" respawn="true" respawn_delay="1">
      <rosparam command="load" file="$(find minicity_autonomy)/config/autonomy.yaml"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/planner.yaml" ns="planner"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/controller.yaml" ns="controller"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/limits.yaml" ns="limits"/>
      <param name="map" value="$(arg map)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="synthetic_manual_driver" value="$(arg sim)"/>
      <param name="allow_failure_injection" value="$(arg inject)"/>
      <param name="planner/perception_timeout" value="$(arg perception_timeout)"/>
      <param name="planner/route_mode" value="$(arg route_mode)"/>
      <remap from="localization" to="$(arg mocap_topic)"/>
    </node>

    <node pkg="failure_injection" type="noisy_driver" name="noisy_driver" output="screen" respawn="true" respawn_delay="1">
      <rosparam command="load" file="$(find failure_injection)/config/noisy_driver.yaml"/>
      <param name="allow_failure_injection" value="$(arg inject)"/>
      <param name="seed" value="$(arg seed)"/>
    </node>

    <node pkg="minicity_autonomy" type="command_mux" name="command_mux" output="screen" respawn="true" respawn_delay="1">
      <rosparam command="load" file="$(find minicity_autonomy)/config/mux.yaml"/>
      <rosparam command="load" file="$(find minicity_autonomy)/config/limits.yaml" ns="limits"/>
      <remap unless="$(arg sim)" from="ackermann_cmd" to="$(arg hw_motor_topic)"/>
    </node>

    <group if="$(arg joystick)">
      <node pkg="failure_injection" type="joy_teleop" name="joy_teleop" output="screen" respawn="true" respawn_delay="1">
        <rosparam command="load" file="$(find failure_injection)/config/teleop.yaml"/>
      </node>
      <node unless="$(eval joy_device == '')" pkg="failure_injection" type="joy_reader" name="joy_reader" output="screen" respawn="true" respawn_delay="1">
        <rosparam command="load" file="$(find failure_injection)/config/joy_reader.yaml"/>
        <param name="device" value="$(arg joy_device)"/>
      </node>
    </group>
  </group>

  <include unless="$(arg sim)" file="$(dirname)/car_hardware.launch">
    <arg name="car" value="$(arg car)"/>
    <arg name="camera_device" value="$(arg camera_device)"/>
    <arg name="vesc_port" value="$(arg vesc_port)"/>
    <arg name="hw_camera_topic" value="$(arg hw_camera_topic)"/>
    <arg name="hw_motor_topic" value="$(arg hw_motor_topic)"/>
    <arg name="mocap" value="$(arg mocap)"/>
    <arg name="mocap_server" value="$(arg mocap_server)"/>
  </include>
</launch>
