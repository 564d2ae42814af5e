"""runner.processes.loopback_env: the runner's node set stays on loopback whatever the shell had."""

from __future__ import annotations

from vibrogyro_ros.runner.processes import FASTDDS_PROFILE, loopback_env


def test_loopback_is_forced_over_the_callers_settings() -> None:
    env = loopback_env(
        {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
            "FASTDDS_DEFAULT_PROFILES_FILE": "/elsewhere/wide_open.xml",
            "ROS_DOMAIN_ID": "42",
        }
    )
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)
    assert env["ROS_DOMAIN_ID"] == "42"  # a chosen domain is kept
    # the profile: UDPv4 whitelisted to 127.0.0.1, every locator (discovery, initial peers)
    # on 127.0.0.1 (user data has none of its own: it goes by SHM), no multicast, no
    # built-in transports
    import xml.etree.ElementTree as ET

    root = ET.parse(FASTDDS_PROFILE).getroot()
    addresses = [e.text for e in root.iter() if e.tag.endswith("address")]
    assert addresses and set(addresses) == {"127.0.0.1"}
    assert not [e for e in root.iter() if "Multicast" in e.tag]
    builtin = [e.text for e in root.iter() if e.tag.endswith("useBuiltinTransports")]
    assert builtin and all(b == "false" for b in builtin)
    fresh = loopback_env({})
    assert 1 <= int(fresh["ROS_DOMAIN_ID"]) <= 100
