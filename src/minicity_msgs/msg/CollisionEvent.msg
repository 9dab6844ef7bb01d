# A collision or road departure detected by the simulator (or an operator).
Header header
string kind               # car_car | road_departure
string vehicle_a
string vehicle_b          # empty for road_departure
geometry_msgs/Point location  # world frame (m)
