# rosdep keys that vibrogyro's package.xml names and ros/rosdistro does not define (checked
# against rosdistro's rosdep/python.yaml: no key installs the allantools, mcap,
# mcap-ros2-support, rosbags or foxglove-sdk pip packages). Register this file once, then
# `rosdep update` (README, Installing):
#   echo "yaml file://$PWD/rosdep/vibrogyro.yaml" \
#     | sudo tee /etc/ros/rosdep/sources.list.d/50-vibrogyro.list
# test/test_rosdep.py resolves every key with rosdep itself.
python3-allantools-pip:
  debian:
    pip:
      packages: [allantools]
  fedora:
    pip:
      packages: [allantools]
  ubuntu:
    pip:
      packages: [allantools]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  fedora:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  fedora:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  fedora:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
# vibrogyro sweep's engine and rows, as pip packages (the versions setup.py's campaign extra
# and requirements-dev.txt install)
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  fedora:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  fedora:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-numba-pip:
  debian:
    pip:
      packages: [numba]
  fedora:
    pip:
      packages: [numba]
  ubuntu:
    pip:
      packages: [numba]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  fedora:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
