<?xml version="1.0"?>
<!-- Motion capture for the whole MiniCity, once per ROS master: poses on /vrpn_client_node/<body>/pose
     (PoseStamped, frame world; rigid body names = car namespaces).
     mocap:=natnet  minicity_hardware's OptiTrack NatNet client: server:=<Motive PC> (it asks Motive for its
                    NatNet version and rigid-body names; config/natnet_client.yaml can override names by streaming id)
     mocap:=vrpn    vrpn_client_ros where it is installed (Ubuntu Noetic; not packaged in Debian).
     Every computer's clock must follow one reference (chrony, README "On the real MiniCity"). -->
<launch>
  <arg name="mocap" default="natnet" doc="natnet | vrpn"/>
  <arg name="server" default="" doc="Motive / VRPN server address, required: natnet asks Motive for its NatNet version and rigid-body names on its command port (unicast and multicast)"/>
  <arg name="connection" default="multicast" doc="natnet: multicast | unicast"/>
  <node if="$(eval mocap == 'natnet')" pkg="minicity_hardware" type="natnet_client" name="natnet_client" output="screen" respawn="true">
    <rosparam command="load" file="$(find minicity_hardware)/config/natnet_client.yaml"/>
    <param name="connection" value="$(arg connection)"/>
    <param name="server_address" value="$(arg server)"/>
  </node>
  <node if="$(eval mocap == 'vrpn')" pkg="vrpn_client_ros" type="vrpn_client_node" name="vrpn_client_node" output="screen" respawn="true">
    <param name="server" value="$(arg server)"/>
    <param name="port" value="3883"/>
    <param name="frame_id" value="world"/>
    <param name="update_frequency" value="100.0"/>
    <param name="refresh_tracker_frequency" value="1.0"/>
    <param name="broadcast_tf" value="false"/>
  </node>
</launch>
