"""antislip_ros: wheel-slide protection of a braked railway coach, simulated on ROS 2.

``antislip_ros.core`` holds the physics and control (numpy only), ``antislip_ros.nodes`` the ROS 2
nodes over it, and the top-level package ``msg_defs`` the wire contract between them.
"""

__version__ = "0.1.0"
