#!/usr/bin/env bash
# DDS stays on loopback: sourced by every script, CI run, demo and benchmark of the project.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# SYSTEM_DEFAULT: the profile alone configures discovery (127.0.0.1 unicast); LOCALHOST would
# make rmw_fastrtps add a UDPv4 transport bound to every interface.
export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
export FASTDDS_DEFAULT_PROFILES_FILE="$root/vibrogyro_ros/config/fastdds_localhost.xml"
# A fresh domain per shell session so that parallel runs do not cross-talk (0..101 are safe ids).
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  export ROS_DOMAIN_ID=$(( ($$ + RANDOM) % 100 + 1 ))
fi
# The PyPI wheels leave AMENT_PREFIX_PATH unset; ament-index look-ups need the venv prefix.
if [ -n "${VIRTUAL_ENV:-}" ]; then export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$VIRTUAL_ENV}"; fi
