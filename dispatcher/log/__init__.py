"""The dispatcher's log (MCAP, rosbag2 layout) and its replay through the engine."""
