# A traffic-light reading from the event monitors.
std_msgs/Header header
int32 element_id
# red, amber, green, unknown
string color
# Distance from the car to the stop line, metres.
float64 distance
