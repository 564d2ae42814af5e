"""``ros2 launch vibrogyro whole_angle.launch.py``: closed loop, angle of the held pattern.

:file:`vibrogyro.launch.py` with ``mode:=whole_angle``; its other arguments (``duration``,
``max_real_time_factor``) pass through.
"""

from __future__ import annotations

from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import PathJoinSubstitution, ThisLaunchFileDir


def generate_launch_description():
    return LaunchDescription(
        [
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(
                    PathJoinSubstitution([ThisLaunchFileDir(), "vibrogyro.launch.py"])
                ),
                launch_arguments={"mode": "whole_angle"}.items(),
            )
        ]
    )
