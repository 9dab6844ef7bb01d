<?xml version="1.0"?>
<!-- Records a MiniCity session (hardware or SIL) with the real `rosbag record`: every car's mocap
     pose, ground-truth failure status, commands, lane detections, each intersection computer's estimates,
     signal state, releases and heartbeat (/intersection/<id>/...; also side-by-side detectors'
     /intersection/<label>/failure_estimates), the warnings, collisions, each car's plan/status (stop reason) and plan/destinations_reached. Bags are split by duration; Ctrl-C closes the current bag cleanly. A .bag.active
     left by a crash is recovered with `minicity reindex DIR` (rosbag reindex), never dropped. -->
<launch>
  <arg name="prefix" default="$(env HOME)/minicity_bags/session" doc="absolute bag path prefix (a timestamp is appended; relative paths land in ROS_HOME)"/>
  <arg name="split_duration" default="5m" doc="start a new bag after this long (rosbag record --duration syntax)"/>
  <arg name="compression" default="--lz4" doc="--lz4, --bz2 or empty"/>
  <arg name="chunksize" default="64" doc="KB per chunk: smaller loses less on a crash (what is not yet written is lost)"/>
  <arg name="ground_truth" default="true" doc="also record the SIL's exact poses (/car*/ground_truth/pose)"/>
  <arg name="topics" default="/vrpn_client_node/[^/]+/pose|/[^/]+/failure_status|/[^/]+/ackermann_cmd|/[^/]+/autonomy/cmd_raw|/[^/]+/lane_lines|/[^/]+/intersection_warning|/intersection/[^/]+/(failure_estimates|signal_state|release|detector_status)|/sim/collisions|/[^/]+/mux/selected|/[^/]+/plan/(status|destinations_reached)"/>
  <arg name="gt_topics" value="|/[^/]+/ground_truth/pose" if="$(arg ground_truth)"/>
  <arg name="gt_topics" value="" unless="$(arg ground_truth)"/>
  <node pkg="rosbag" type="record" name="recorder" output="screen"
        args="-o $(arg prefix) --split --duration=$(arg split_duration) --chunksize=$(arg chunksize) $(arg compression) -e ($(arg topics)$(arg gt_topics))"/>
</launch>
