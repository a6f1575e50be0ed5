"""The ROS 2 side of the dispatcher: the node and its parts, and the ROS helpers the car-side programs (dispatcher.car) share: environment, conversions, QoS, the client, the stop request."""
