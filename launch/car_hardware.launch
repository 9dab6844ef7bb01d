<?xml version="1.0"?>
<!-- The drivers of one real car (car.launch includes this with sim:=false): camera, VESC, optional mocap.
     Calibration: one folder per car, $(find minicity_hardware)/config/cars/<car>/ (vesc.yaml,
     camera_intrinsics.yaml, camera_mount.yaml); see README "On the real MiniCity". -->
<launch>
  <arg name="car" default="car1"/>
  <arg name="calibration_dir" default="$(find minicity_hardware)/config/cars/$(arg car)" doc="the car's calibration folder"/>
  <arg name="camera_device" default="/dev/camera" doc="V4L2 device (udev name), index, GStreamer pipeline or video file"/>
  <arg name="vesc_port" default="/dev/vesc" doc="VESC serial device (udev name)"/>
  <arg name="hw_camera_topic" default="camera/image_raw"/>
  <arg name="hw_motor_topic" default="vesc/high_level/ackermann_cmd_mux/input/nav_0"/>
  <arg name="command_source" default="/$(arg car)/command_mux" doc="the only publisher the VESC driver obeys; empty: any (calibration drives only)"/>
  <arg name="mocap" default="none" doc="none (mocap.launch runs once for the city) | natnet | vrpn: start the mocap client with this car"/>
  <arg name="mocap_server" default="" doc="with mocap natnet | vrpn: the Motive / VRPN server address (required)"/>

  <group ns="$(arg car)">
    <node pkg="minicity_hardware" type="camera_driver" name="camera_driver" output="screen" respawn="true" respawn_delay="2">
      <rosparam command="load" file="$(find minicity_hardware)/config/camera_driver.yaml"/>
      <param name="device" value="$(arg camera_device)"/>
      <param name="intrinsics" value="$(arg calibration_dir)/camera_intrinsics.yaml"/>
      <param name="extrinsics" value="$(arg calibration_dir)/camera_mount.yaml"/>
      <param name="frame_id" value="$(arg car)/camera_optical"/>
      <remap from="camera/image_raw" to="$(arg hw_camera_topic)"/>
    </node>
    <!-- respawn is the last resort: the driver itself re-opens the port after a serial error -->
    <node pkg="minicity_hardware" type="vesc_driver" name="vesc_driver" output="screen" respawn="true" respawn_delay="1">
      <rosparam command="load" file="$(find minicity_hardware)/config/vesc_driver.yaml"/>
      <rosparam command="load" file="$(arg calibration_dir)/vesc.yaml"/>
      <param name="port" value="$(arg vesc_port)"/>
      <param name="base_frame" value="$(arg car)/base_link"/>
      <param name="odom_frame" value="$(arg car)/odom"/>
      <param name="command_source" value="$(arg command_source)"/>
      <remap from="ackermann_cmd" to="$(arg hw_motor_topic)"/>
    </node>
  </group>
  <include unless="$(eval mocap == 'none')" file="$(dirname)/mocap.launch">
    <arg name="mocap" value="$(arg mocap)"/>
    <arg name="server" value="$(arg mocap_server)"/>
  </include>
</launch>
