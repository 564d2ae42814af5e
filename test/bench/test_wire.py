"""The user-space link's one change to a frame: a UDP/IPv4 checksum set to 0 (RFC 768)."""

from __future__ import annotations

import struct

from vibrogyro_ros.bench.wire import clear_udp_checksum


def _frame(*, protocol: int = 17, fragment: int = 0, ethertype: bytes = b"\x08\x00") -> bytearray:
    eth = b"\x02" * 6 + b"\x04" * 6 + ethertype
    ip = struct.pack(
        "!BBHHHBBH4s4s",
        0x45,
        0,
        20 + 8 + 4,
        1,
        fragment,
        64,
        protocol,
        0,
        bytes([10, 231, 0, 1]),
        bytes([10, 231, 0, 2]),
    )
    udp = struct.pack("!HHHH", 7400, 7410, 12, 0xBEEF)
    return bytearray(eth + ip + udp + b"data")


def test_the_udp_checksum_is_cleared_and_nothing_else_changes() -> None:
    frame = _frame()
    before = bytes(frame)
    clear_udp_checksum(frame)
    assert frame[40:42] == b"\x00\x00"  # 14 Ethernet + 20 IP + 6 into UDP
    assert frame[:40] == before[:40] and frame[42:] == before[42:]


def test_other_frames_pass_unchanged() -> None:
    for frame in (
        _frame(protocol=6),  # TCP
        _frame(fragment=0x0010),  # a later fragment: no UDP header in it
        _frame(ethertype=b"\x08\x06"),  # ARP
        bytearray(b"\x00" * 20),  # runt
    ):
        before = bytes(frame)
        clear_udp_checksum(frame)
        assert bytes(frame) == before
