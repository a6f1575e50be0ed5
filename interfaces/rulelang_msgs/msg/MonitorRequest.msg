# Asks an event monitor to start or stop watching for something (pedestrians, merge, light).
string monitor
bool enable
int32 element_id
geometry_msgs/Point position
