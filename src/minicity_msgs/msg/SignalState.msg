# State of one intersection's signal, per entry approach, from its intersection computer
# (/intersection/<id>/signal_state), latched and at a steady rate: it is also the computer's
# heartbeat, so a car can tell a live light from a dead one (a state older than its timeout is dead).
# control signal: the fixed-time light the cars obey (RED, YELLOW, GREEN);
# control reservation: the display of the reservation manager (RED, GREEN, WARNING).
Header header             # stamp: when the state was computed (ROS time, sim or wall)
string intersection_id
string control            # CONTROL_SIGNAL | CONTROL_RESERVATION
string CONTROL_SIGNAL=signal
string CONTROL_RESERVATION=reservation
string[] approaches       # entry approach lane ids from the map
uint8[] states            # one per approach
uint8 RED=0
uint8 GREEN=1
uint8 WARNING=2
uint8 YELLOW=3
float32[] time_to_change  # s from the stamp until each approach's state changes (inf: no timed change)
string[] holders          # vehicles holding a reservation now (reservation control)
string[] flagged_vehicles # vehicles judged unsafe now
