"""The dispatcher: the Petri-net engine (pure) and the ROS 2 node around it."""
