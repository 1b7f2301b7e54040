"""Reading recordings: KPI report and plots, and replay onto the ROS graph."""
