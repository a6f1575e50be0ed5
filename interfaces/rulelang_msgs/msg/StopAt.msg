# Local-navigator command: stop at the line of a regulatory element.
int32 element_id
float64 distance
geometry_msgs/Point position
