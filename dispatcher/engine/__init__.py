"""The engine: expressions, prepared nets and the executive (pure, no ROS, no I/O)."""
