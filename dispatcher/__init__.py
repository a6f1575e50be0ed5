"""The executive: the pure Petri-net engine, its log and replay, deployment, and the ROS 2 side.

Subpackages: `engine` (pure, deterministic, no ROS and no compiler), `deploy` (bundles and
loading), `log` (the MCAP log and replay), `sim` (scenarios on virtual time) and `ros` (the
only rclpy importer: node, client, environment, simulated car). It imports `rulecore`, never
`rulelang`.
"""
