#!/usr/bin/env bash
# DDS over one LAN interface, for nodes on several hosts (docs/multihost.md). Source it on
# each host with the interface the hosts share, by name or IPv4 address:
#   VIBROGYRO_DDS_INTERFACE=eth0 ROS_DOMAIN_ID=7 source scripts/lan_env.sh
# It writes the filled-in profile (vibrogyro_ros/config/fastdds_lan.xml) under
# ${XDG_RUNTIME_DIR:-/tmp} and exports FASTDDS_DEFAULT_PROFILES_FILE and SUBNET discovery.
# The domain id must be the same on every host; no random one is picked here.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -z "${VIBROGYRO_DDS_INTERFACE:-}" ]; then
  echo "lan_env.sh: set VIBROGYRO_DDS_INTERFACE to the LAN interface (name or IPv4 address)" >&2
  return 2 2>/dev/null || exit 2
fi
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  echo "lan_env.sh: set ROS_DOMAIN_ID, the same on every host" >&2
  return 2 2>/dev/null || exit 2
fi
profile="${XDG_RUNTIME_DIR:-/tmp}/vibrogyro_fastdds_lan_${VIBROGYRO_DDS_INTERFACE//[^A-Za-z0-9_.-]/_}.xml"
PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}" python3 -m vibrogyro_ros.runner.lan --out "$profile" \
  || { return 2 2>/dev/null || exit 2; }
export FASTDDS_DEFAULT_PROFILES_FILE="$profile"
export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
unset ROS_LOCALHOST_ONLY
