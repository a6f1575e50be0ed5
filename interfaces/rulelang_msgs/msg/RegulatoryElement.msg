# A regulatory element on the planned path, reported by the map manager.
std_msgs/Header header
# crosswalk, stop, yield, traffic_light, roundabout, school_zone, ...
string kind
int32 id
# Distance along the path from the car to the element, metres.
float64 distance
geometry_msgs/Point position
# The junction (or joined junction cluster) the element belongs to, by the map's id: elements
# that share a stop line or a junction share it ("" for an element of no junction).
string junction
