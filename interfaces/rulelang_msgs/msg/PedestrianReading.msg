# A pedestrian reading from the event monitors about one crosswalk (the element the monitor
# was switched on for by a MonitorRequest): a behaviour hears only the readings about its own.
std_msgs/Header header
int32 element_id
# true: a pedestrian is on the crossing or stepping onto it
bool present
