"""DDS for nodes on several hosts: the LAN Fast DDS profile, filled in for one interface.

``config/fastdds_lan.xml`` is a template (UDPv4 on one interface, no shared memory, small
datagrams, fast heartbeats; its comment says why). :func:`lan_profile` fills in the
interface, by name or IPv4 address; :func:`lan_env` is the environment a node process on a
LAN host runs with. From a shell::

    python -m vibrogyro_ros.runner.lan --interface eth0 --out lan.xml
    export FASTDDS_DEFAULT_PROFILES_FILE=$PWD/lan.xml ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET

or ``source scripts/lan_env.sh`` with ``VIBROGYRO_DDS_INTERFACE`` set (docs/multihost.md).
Everything else the project runs stays on loopback (:func:`.processes.loopback_env`).
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import re
import sys
from pathlib import Path

from vibrogyro_ros.runner.options import CONFIG_DIR

#: The template.
TEMPLATE = CONFIG_DIR / "fastdds_lan.xml"
#: The environment variable that names the interface (scripts/lan_env.sh).
INTERFACE_VARIABLE = "VIBROGYRO_DDS_INTERFACE"
#: Largest datagram: a 1500-byte MTU less IPv4 and UDP headers (28) and room for a tunnel.
MAX_MESSAGE_SIZE = 1400
#: Smallest datagram Fast DDS works with (an RTPS header and a fragment of some size).
MIN_MESSAGE_SIZE = 576
# Linux interface names: 1-15 characters, no '/', no white space (and no XML specials here).
_IFNAME = re.compile(r"^[A-Za-z0-9_.:-]{1,15}$")


def check_interface(interface: str) -> str:
    """``interface`` if it is an interface name or an IPv4 address (ValueError naming it)."""
    try:
        addr = ipaddress.ip_address(interface)
    except ValueError:
        if not _IFNAME.match(interface):
            raise ValueError(
                f"interface: {interface!r} is neither an IPv4 address nor an interface name"
            ) from None
        return interface
    if addr.version != 4:
        raise ValueError(f"interface: {interface!r}: the LAN profile is UDPv4")
    return str(addr)


def lan_profile(interface: str, *, max_message_size: int = MAX_MESSAGE_SIZE) -> str:
    """The LAN profile's XML for one interface (name or IPv4 address)."""
    if not MIN_MESSAGE_SIZE <= max_message_size <= 65500:
        raise ValueError(
            f"max_message_size: must be in {MIN_MESSAGE_SIZE}..65500, got {max_message_size!r}"
        )
    text = TEMPLATE.read_text(encoding="utf-8")
    return text.replace("@INTERFACE@", check_interface(interface)).replace(
        "@MAX_MESSAGE_SIZE@", str(max_message_size)
    )


def write_lan_profile(interface: str, path: str | os.PathLike[str]) -> Path:
    """Write :func:`lan_profile` to ``path`` and return it (resolved)."""
    out = Path(path).resolve()
    out.write_text(lan_profile(interface), encoding="utf-8")
    return out


def lan_env(profile: str | os.PathLike[str], base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of a node process on a LAN host: the written profile, SUBNET discovery.

    A domain id already set is kept (all hosts of one robot must share it).
    """
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(Path(profile).resolve())
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def main(argv: list[str] | None = None) -> int:
    """Write the filled-in profile; bad input is one line on stderr and exit 2."""
    p = argparse.ArgumentParser(
        prog="python -m vibrogyro_ros.runner.lan",
        description="Write vibrogyro's LAN Fast DDS profile for one interface.",
    )
    p.add_argument(
        "--interface",
        default=os.environ.get(INTERFACE_VARIABLE),
        help=f"interface name or IPv4 address (default ${INTERFACE_VARIABLE})",
    )
    p.add_argument("--out", required=True, help="where to write the profile")
    args = p.parse_args(argv)
    if not args.interface:
        sys.stderr.write(f"lan: error: interface: give --interface or set {INTERFACE_VARIABLE}\n")
        return 2
    try:
        out = write_lan_profile(args.interface, args.out)
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"lan: error: {exc}\n")
        return 2
    sys.stdout.write(f"{out}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
