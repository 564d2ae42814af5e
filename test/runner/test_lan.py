"""The LAN Fast DDS profile: one interface by name or address, UDP only, small datagrams."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from vibrogyro_ros.runner.lan import INTERFACE_VARIABLE, lan_env, lan_profile

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


@pytest.mark.parametrize("interface", ["eth0", "enp3s0.10", "10.231.0.2"])
def test_the_profile_allows_exactly_the_named_interface(interface: str) -> None:
    root = ET.fromstring(lan_profile(interface))
    transports = root.findall(".//f:transport_descriptor", NS)
    assert [t.findtext("f:type", namespaces=NS) for t in transports] == ["UDPv4"]  # no SHM
    allowed = root.findall(".//f:interfaces/f:allowlist/f:interface", NS)
    assert [a.get("name") for a in allowed] == [interface]
    assert int(transports[0].findtext("f:maxMessageSize", namespaces=NS) or 0) <= 1472
    assert root.findtext(".//f:participant//f:useBuiltinTransports", namespaces=NS) == "false"
    assert "@" not in lan_profile(interface)  # every placeholder filled in


@pytest.mark.parametrize("bad", ["", "a b", "x" * 16, 'eth0"/><x', "fe80::1"])
def test_a_bad_interface_is_named(bad: str) -> None:
    with pytest.raises(ValueError, match="interface"):
        lan_profile(bad)


def test_the_environment_points_at_the_profile_with_subnet_discovery(tmp_path: Path) -> None:
    env = lan_env(tmp_path / "p.xml", {"ROS_DOMAIN_ID": "7"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str((tmp_path / "p.xml").resolve())
    assert env["ROS_DOMAIN_ID"] == "7"


def test_the_command_reads_the_interface_from_the_environment(tmp_path: Path) -> None:
    out = tmp_path / "lan.xml"
    cmd = [sys.executable, "-m", "vibrogyro_ros.runner.lan", "--out", str(out)]
    env = {**os.environ, INTERFACE_VARIABLE: "eth1"}
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert '<interface name="eth1"/>' in out.read_text()
    env.pop(INTERFACE_VARIABLE)
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60, check=False)
    assert (
        done.returncode == 2 and done.stderr.count("\n") == 1 and INTERFACE_VARIABLE in done.stderr
    )
