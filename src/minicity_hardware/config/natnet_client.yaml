# OptiTrack NatNet client (minicity_hardware.natnet.NatNetParams). Motive: Edit > Settings > Streaming,
# "Broadcast Frame Data" on, Transmission Type Multicast (or Unicast), Up Axis Y (default) or Z.
connection: multicast          # multicast | unicast (default multicast)
multicast_group: 239.255.42.99 # Motive's data multicast group (default 239.255.42.99)
data_port: 1511                # UDP port of the frame stream (default 1511)
command_port: 1510             # Motive's command port, unicast NAT_CONNECT goes there (default 1510)
server_address: ""             # Motive PC address; unicast only, "" = do not send NAT_CONNECT (default "")
local_address: 0.0.0.0         # interface address to listen on / join the group on (default 0.0.0.0)
version: "3.1"                 # NatNet version Motive streams: 3.0, 3.1, 4.0 or 4.1 (default "3.1")
rigid_bodies:                  # Motive streaming id (quoted: rosparam keys are strings) -> rigid body name = car namespace (default "1": car1, "2": car2)
  "1": car1
  "2": car2
up_axis: "y"                   # y = Motive default, converted to z-up REP-103 | z = Motive streams z-up (default y)
frame_id: world                # frame of the published poses (default world)
topic_prefix: /vrpn_client_node  # poses on <prefix>/<name>/pose, the vrpn_client_ros convention (default /vrpn_client_node)
max_pose_age: 0.1              # s, a body whose newest pose is older is reported stale in /diagnostics (default 0.1)
keepalive_interval: 1.0        # s, unicast NAT_CONNECT repeat (default 1.0)
