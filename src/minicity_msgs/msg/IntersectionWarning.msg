# Warning from the intersection manager to a car inside an entrance zone.
Header header
string intersection_id
string recipient          # vehicle the warning is addressed to
bool active               # true: do not enter the intersection; false: warning cleared
string[] flagged_vehicles # vehicles currently judged unsafe
float32[] probabilities   # their failure probabilities, same order
