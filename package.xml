<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vibrogyro</name>
  <version>0.1.0</version>
  <description>
    Physics-level simulator of a single-axis vibratory (Coriolis, MEMS-type) gyroscope
    (Bugrov 2005): resonator simulation, angular-rate and rotation-angle estimation,
    suspension-stiffness identification, sensor_msgs/Imu output and MCAP recording.
  </description>
  <maintainer email="vibrogyro@example.org">vibrogyro developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-allantools-pip</exec_depend>
  <!-- the closed loop's compiled interval loop (optional at run time: the numpy path) -->
  <exec_depend>python3-numba-pip</exec_depend>
  <!-- the offline tools decode messages with rosbags (vibrogyro_ros/mcap_io/cdr.py) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- vibrogyro sweep (docs/campaigns.md): the Dask engine and Parquet rows, keys defined
       in rosdep/vibrogyro.yaml -->
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <!-- the live view's Foxglove WebSocket server (vibrogyro run with live view) -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <!-- the MCAP tests' independent reader; it, python3-rosbags-pip and python3-mcap-pip are
       defined in rosdep/vibrogyro.yaml (rosdistro has no key for them) -->
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <!-- test/e2e/test_live.py's WebSocket client -->
  <test_depend>python3-websockets</test_depend>
  <!-- test/test_rosdep.py resolves the keys above with rosdep itself -->
  <test_depend>python3-rosdep</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
