# A car tells the manager it has left the intersection box.
Header header
string vehicle_id
uint32 reservation_id
