"""Thin rclpy nodes around the functional core, one module per executable.

Importing this package does not import rclpy (the node modules do). Which nodes run in which
mode is :data:`vibrogyro_ros.contract.MODE_NODES`; their parameters come from
``config/<mode>.yaml`` (standard ROS 2 parameter-file format, one file for all nodes of a mode).
"""
