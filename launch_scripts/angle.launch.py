"""``ros2 launch vibrogyro angle.launch.py``: free line oscillation, rotation angle by eq. (8).

:file:`vibrogyro.launch.py` with ``mode:=angle``; its other arguments (``duration``,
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
                launch_arguments={"mode": "angle"}.items(),
            )
        ]
    )
