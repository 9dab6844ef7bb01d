<?xml version="1.0"?>
<!-- One hardware driver of a car with its yaml files, for integration tests against emulated devices. -->
<launch>
  <arg name="ns" default="hwtest"/>
  <arg name="car" default="car1"/>
  <arg name="vesc_port" default=""/>
  <arg name="camera_device" default="" doc="empty: no camera, no lane detector; none: the lane detector alone"/>
  <arg name="camera_dir" default="$(find minicity_hardware)/config/cars/$(arg car)"/>
  <arg name="width" default="640"/>
  <arg name="height" default="480"/>
  <arg name="fps" default="30"/>
  <arg name="lane_profile" default="minicity"/>
  <group ns="$(arg ns)">
    <node unless="$(eval vesc_port == '')" pkg="minicity_hardware" type="vesc_driver" name="vesc_driver" output="screen">
      <rosparam command="load" file="$(find minicity_hardware)/config/vesc_driver.yaml"/>
      <rosparam command="load" file="$(find minicity_hardware)/config/cars/$(arg car)/vesc.yaml"/>
      <param name="port" value="$(arg vesc_port)"/>
    </node>
    <group unless="$(eval camera_device == '')">
      <node unless="$(eval camera_device == 'none')" pkg="minicity_hardware" type="camera_driver" name="camera_driver" output="screen">
        <rosparam command="load" file="$(find minicity_hardware)/config/camera_driver.yaml"/>
        <param name="device" value="$(arg camera_device)"/>
        <param name="width" value="$(arg width)"/>
        <param name="height" value="$(arg height)"/>
        <param name="fps" value="$(arg fps)"/>
        <param name="intrinsics" value="$(arg camera_dir)/camera_intrinsics.yaml"/>
        <param name="extrinsics" value="$(arg camera_dir)/camera_mount.yaml"/>
        <param name="frame_id" value="$(arg ns)/camera_optical"/>
      </node>
      <node pkg="minicity_autonomy" type="lane_detector" name="lane_detector" output="screen">
        <rosparam command="load" file="$(find minicity_autonomy)/config/lane_detector.yaml"/>
        <param name="profile" value="$(arg lane_profile)"/>
        <param name="camera_intrinsics" value="$(arg camera_dir)/camera_intrinsics.yaml"/>
        <param name="camera_extrinsics" value="$(arg camera_dir)/camera_mount.yaml"/>
      </node>
    </group>
  </group>
</launch>
