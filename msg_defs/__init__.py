"""The wire contract of the antislip_ros node graph.

:mod:`msg_defs.contract` names every topic with its message type, units, QoS, publisher and
subscribers, and describes the lock-step handshake; :mod:`msg_defs.convert` turns messages into
numpy arrays and back and validates commands. Both import without rclpy, and the conversions work
on any object with the messages' attribute names (rclpy messages or messages decoded from a bag).
"""
