<?xml version="1.0"?>
<!-- The SIL forward cameras of sil.launch, one camera_sim node per car (/<car>/camera_sim), as each
     real car has its own camera driver: includes itself for the next car (roslaunch has no loops).
     One node per car also keeps a loaded computer fair to the cars: the scheduler shares the CPU
     between processes, and one process rendering every car's frames got a single share of it. -->
<launch>
  <arg name="names" doc="comma list of car names, e.g. car1,car2"/>
  <arg name="map"/>
  <arg name="rate" doc="Hz per car"/>
  <arg name="intrinsics"/>
  <arg name="extrinsics"/>
  <arg name="car" value="$(eval names.split(',')[0].strip())"/>
  <arg name="rest" value="$(eval ','.join(names.split(',')[1:]))"/>

  <node pkg="minicity_sim" type="camera_sim" name="camera_sim" ns="$(arg car)" output="screen" required="true">
    <rosparam command="load" file="$(find minicity_sim)/config/camera_sim.yaml"/>
    <rosparam command="load" file="$(find minicity_sim)/config/camera/render.yaml" ns="render"/>
    <rosparam param="cars" subst_value="true">[$(arg car)]</rosparam>
    <param name="map" value="$(arg map)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="intrinsics" value="$(arg intrinsics)"/>
    <param name="extrinsics" value="$(arg extrinsics)"/>
  </node>
  <include if="$(eval rest != '')" file="$(dirname)/sil_cameras.launch">
    <arg name="names" value="$(arg rest)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="rate" value="$(arg rate)"/>
    <arg name="intrinsics" value="$(arg intrinsics)"/>
    <arg name="extrinsics" value="$(arg extrinsics)"/>
  </include>
</launch>
