"""The car side over ROS 2: the programs that play the car's modules against a dispatcher (the simulated car, the SUMO bridge node and its runs), apart from the node."""
