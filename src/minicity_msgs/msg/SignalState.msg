# State of the intersection signal for display, per entry approach.
Header header
string intersection_id
string[] approaches       # entry approach ids from the map
uint8[] states            # one per approach
uint8 RED=0
uint8 GREEN=1
uint8 WARNING=2
string[] holders          # vehicles holding a reservation now
string[] flagged_vehicles # vehicles judged unsafe now
