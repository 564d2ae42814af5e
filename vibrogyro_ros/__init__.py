"""vibrogyro: a physics-level single-axis vibratory gyroscope for ROS 2 (Bugrov 2005).

``vibrogyro_ros.core`` holds the physics, estimators and identification (numpy/scipy only);
``vibrogyro_ros.nodes`` holds thin rclpy nodes around it; ``vibrogyro_ros.cli`` the
``vibrogyro`` command line.
"""

from __future__ import annotations

__version__ = "0.1.0"
