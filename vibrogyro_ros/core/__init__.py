"""Functional core: resonator model, propagator, estimators and identification.

Nothing in this package imports rclpy or ROS messages.
"""

from __future__ import annotations
