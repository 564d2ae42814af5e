"""A lossy, slow Ethernet link in user space: frames between two interfaces, some dropped.

The kernel here has no netem queueing discipline (``CONFIG_NET_SCH_NETEM`` is not set), so
the two-host test (:mod:`vibrogyro_ros.bench.link`) joins its hosts through this wire
instead: it runs in a namespace of its own holding one end of each host's veth pair, reads
every frame arriving on either end (``AF_PACKET``), drops it with probability ``loss``
(a seeded generator: the same frames are lost on a rerun that sends the same frames) and
sends the others out of the other end ``delay`` seconds later, in order. That is netem's
``loss 2% delay 20ms`` on both directions: an i.i.d. loss and a fixed one-way delay.

Frames pass unchanged but for one field: a UDP/IPv4 checksum is set to 0 ("none", RFC 768).
A veth leaves the checksum of what its host sends to the receiver's hardware (checksum
offload), so the copy read here carries a partial one, which the receiving host would
reject. On SIGTERM or SIGINT it prints its counts as one JSON object and exits 0.
"""

from __future__ import annotations

import argparse
import heapq
import json
import select
import signal
import socket
import sys
import time
from typing import Any

import numpy as np

ETH_P_ALL = 0x0003
_ETH_HEADER = 14
_ETHERTYPE_IPV4 = b"\x08\x00"
_UDP = 17


def clear_udp_checksum(frame: bytearray) -> None:
    """Set the checksum of a UDP/IPv4 frame's first fragment to 0; other frames unchanged."""
    if len(frame) < _ETH_HEADER + 20 or frame[12:14] != _ETHERTYPE_IPV4:
        return
    ip = _ETH_HEADER
    ihl = (frame[ip] & 0x0F) * 4
    fragment_offset = ((frame[ip + 6] & 0x1F) << 8) | frame[ip + 7]
    if frame[ip + 9] != _UDP or fragment_offset != 0 or len(frame) < ip + ihl + 8:
        return
    frame[ip + ihl + 6 : ip + ihl + 8] = b"\x00\x00"


class Wire:
    """Forwards frames between interfaces ``a`` and ``b`` with loss and delay (see module)."""

    def __init__(self, a: str, b: str, *, loss: float, delay: float, seed: int) -> None:
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss: must be in [0, 1), got {loss!r}")
        if not 0.0 <= delay <= 10.0:
            raise ValueError(f"delay: must be in [0, 10] s, got {delay!r}")
        self.loss, self.delay = loss, delay
        self._rng = np.random.default_rng(seed)
        self._socks: dict[str, socket.socket] = {}
        for name in (a, b):
            s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
            s.bind((name, ETH_P_ALL))
            s.setblocking(False)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
            self._socks[name] = s
        self._peer = {self._socks[a]: self._socks[b], self._socks[b]: self._socks[a]}
        self._queue: list[tuple[float, int, socket.socket, bytes]] = []
        self._seq = 0
        self.counts = {"frames": 0, "dropped": 0, "forwarded": 0, "bytes": 0}

    def _receive(self, sock: socket.socket) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(65536)
            except BlockingIOError:
                return
            if addr[2] == socket.PACKET_OUTGOING:
                continue  # what this wire itself sent out of the interface
            self.counts["frames"] += 1
            if self._rng.random() < self.loss:
                self.counts["dropped"] += 1
                continue
            frame = bytearray(data)
            clear_udp_checksum(frame)
            self._seq += 1
            heapq.heappush(
                self._queue,
                (time.monotonic() + self.delay, self._seq, self._peer[sock], bytes(frame)),
            )

    def _send_due(self) -> None:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            _, _, out, frame = heapq.heappop(self._queue)
            try:
                out.send(frame)
            except OSError:
                self.counts["dropped"] += 1  # the interface's queue was full: a loss too
                continue
            self.counts["forwarded"] += 1
            self.counts["bytes"] += len(frame)

    def serve(self, stop: dict[str, bool]) -> None:
        """Forward until ``stop["now"]`` is set (by a signal handler)."""
        socks = list(self._socks.values())
        while not stop["now"]:
            timeout = 0.05
            if self._queue:
                timeout = max(0.0, min(timeout, self._queue[0][0] - time.monotonic()))
            try:
                ready, _, _ = select.select(socks, [], [], timeout)
            except InterruptedError:
                continue
            for s in ready:
                self._receive(s)
            self._send_due()


def main(argv: list[str] | None = None) -> int:
    """Run the wire between two interfaces of this namespace until SIGTERM/SIGINT."""
    p = argparse.ArgumentParser(prog="python -m vibrogyro_ros.bench.wire", description=__doc__)
    p.add_argument("a", help="one interface")
    p.add_argument("b", help="the other interface")
    p.add_argument("--loss", type=float, default=0.02, help="drop probability per frame")
    p.add_argument("--delay", type=float, default=0.02, help="one-way delay (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the loss draws")
    args = p.parse_args(argv)
    stop = {"now": False}

    def on_signal(signum: int, frame: Any) -> None:
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        wire = Wire(args.a, args.b, loss=args.loss, delay=args.delay, seed=args.seed)
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"wire: error: {exc}\n")
        return 2
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    wire.serve(stop)
    sys.stdout.write(json.dumps(wire.counts) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
