"""The ROS 2 nodes of the graph: thin adapters between the wire contract and the core."""
