"""The physics and control of the braked coach: numpy only, no ROS."""
