# A merge reading from the event monitors about one junction or roundabout entry (the element
# the monitor was switched on for by a MonitorRequest): a behaviour hears only the readings
# about its own. The overtaking's right-gap monitor belongs to no element: element_id 0.
std_msgs/Header header
int32 element_id
# true: no foe with priority within the gap, merging is safe
bool safe
