# What the event monitors know of the adjacent left lane.
std_msgs/Header header
bool clear
# Free distance ahead in the left lane, metres.
float64 free_distance
