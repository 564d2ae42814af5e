"""``ros2 launch vibrogyro vibrogyro.launch.py mode:=rate``: the simulated gyroscope of one mode.

Launch arguments:

* ``mode`` (default ``rate``): ``rate`` (free oscillation, rate by eq. (22)), ``angle`` (free
  line oscillation, angle by eq. (8)), ``forced`` (y driven at the resonance, rate by eqs.
  (3)-(5)), ``identify`` (forcing (28), stiffness identification of section 6), ``ftr``
  (closed loop, force-to-rebalance) or ``whole_angle`` (closed loop, controlled pattern);
* ``duration``: simulated seconds, 0 = until stopped (Ctrl-C). A bounded run ends by
  itself: sim_node exits 0 once the estimator has published everything (``exit_when_done``),
  and its exit shuts the launch down (``OnProcessExit`` → ``Shutdown``). Identify mode runs
  its tests to the end whatever ``duration`` says (a cut test gives no identification);
  at the default pace that is about 110 s of wall time, ``max_real_time_factor:=0`` runs it
  as fast as the machine can;
* ``max_real_time_factor``: 0 = as fast as possible; the default 1 paces the simulation to
  wall-clock time so an unbounded run does not outrun its readers, and the estimator then
  publishes each ``imu`` at its own time (no bursts for a sensor-data subscriber).

Every node reads ``config/<mode>.yaml``. The node set of a mode is the standalone runner's
(``vibrogyro run --mode <mode>``): estimator_node and sim_node, and profile_node except in
identify mode, whose forcing needs no rate profile (checked by test/test_launch_files.py).
"""

from __future__ import annotations

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, RegisterEventHandler, Shutdown
from launch.conditions import UnlessCondition
from launch.event_handlers import OnProcessExit
from launch.substitutions import EqualsSubstitution, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    mode = LaunchConfiguration("mode")
    params = PathJoinSubstitution([FindPackageShare("vibrogyro"), "config", [mode, ".yaml"]])
    pace = LaunchConfiguration("max_real_time_factor")
    estimator = Node(
        package="vibrogyro",
        executable="estimator_node",
        name="estimator_node",
        parameters=[params, {"max_real_time_factor": pace}],
        output="screen",
    )
    sim = Node(
        package="vibrogyro",
        executable="sim_node",
        name="sim_node",
        parameters=[
            params,
            {
                "duration": LaunchConfiguration("duration"),
                "max_real_time_factor": pace,
                "wait_for_subscribers": 1,
            },
        ],
        output="screen",
    )
    profile = Node(
        package="vibrogyro",
        executable="profile_node",
        name="profile_node",
        parameters=[params],
        output="screen",
        condition=UnlessCondition(EqualsSubstitution(mode, "identify")),
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "mode",
                default_value="rate",
                choices=["rate", "angle", "forced", "identify", "ftr", "whole_angle"],
            ),
            DeclareLaunchArgument("duration", default_value="0.0"),
            DeclareLaunchArgument("max_real_time_factor", default_value="1.0"),
            estimator,
            sim,
            profile,
            # a bounded run ends with the simulator: the rest is stopped (SIGINT) on its exit
            RegisterEventHandler(
                OnProcessExit(
                    target_action=sim,
                    on_exit=[Shutdown(reason="sim_node finished its run")],
                )
            ),
        ]
    )
