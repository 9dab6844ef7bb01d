# OptiTrack NatNet client (minicity_hardware.natnet.NatNetParams). Motive: Edit > Settings > Streaming,
# "Broadcast Frame Data" on, Transmission Type Multicast (or Unicast), Up Axis Y (default) or Z.
# The client asks Motive (server_address:command_port) for its NatNet version and rigid-body names.
connection: multicast          # multicast | unicast (default multicast)
multicast_group: 239.255.42.99 # Motive's data multicast group (default 239.255.42.99)
data_port: 1511                # UDP port of the frame stream (default 1511)
command_port: 1510             # Motive's command port: NAT_CONNECT and model-definition requests go there, also in multicast (default 1510)
server_address: ""             # Motive PC address; required with version auto; "" = ask nothing (default "")
local_address: 0.0.0.0         # interface address to listen on / join the group on (default 0.0.0.0)
version: auto                  # NatNet version: auto (or null) = the server's; 3.0, 3.1, 4.0 or 4.1 = refused unless the server streams it (default auto)
rigid_bodies: {}               # Motive streaming id (quoted: rosparam keys are strings) -> name = car namespace, over Motive's rigid-body names, e.g. "3": car1 (default {}: Motive's names)
up_axis: "y"                   # y = Motive default, converted to z-up REP-103 | z = Motive streams z-up (default y)
frame_id: world                # frame of the published poses (default world)
topic_prefix: /vrpn_client_node  # poses on <prefix>/<name>/pose, the vrpn_client_ros convention (default /vrpn_client_node)
max_pose_age: 0.1              # s, a body whose newest pose is older is reported stale in /diagnostics (default 0.1)
keepalive_interval: 1.0        # s, NAT_CONNECT repeat (keep-alive, version check) and model-definition retry (default 1.0)
quaternion_tolerance: 0.01     # 1 (unitless), a frame with a tracked body whose | |q| - 1 | exceeds this is dropped (default 0.01)
max_latency: 0.5               # s, a frame latency outside 0..max_latency is not trusted: stamped on receipt (default 0.5)
