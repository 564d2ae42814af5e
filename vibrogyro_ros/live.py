"""A live view of a run: serialized ROS messages served on a Foxglove WebSocket.

:class:`LiveServer` wraps the ``foxglove-sdk`` WebSocket server (the Foxglove WebSocket
protocol, ``foxglove.websocket.v1``). Each topic becomes one channel whose schema is the
``ros2msg`` text of its type (:func:`~vibrogyro_ros.mcap_io.schema.ros2msg_definition`, the
text a recording holds) and whose messages are the CDR bytes DDS delivered, forwarded as they
are, never re-serialized: the Foxglove app decodes them as it decodes a ``ros2 bag``
recording. A message's timestamp is its simulation time (the recording's log time,
:func:`~vibrogyro_ros.mcap_io.writer.log_time_ns`), and ``/clock`` is broadcast as the
server's time, so the app's clock follows the simulation.

The server listens on 127.0.0.1 only: a live view is for this machine (DDS stays on
loopback, and so does this). It buffers per client and drops a slow client's oldest
messages, so a viewer never holds up the run.
"""

from __future__ import annotations

from typing import Any

import foxglove
from foxglove.websocket import Capability

from vibrogyro_ros.contract import CLOCK_TOPIC, LIVE_HOST, live_url
from vibrogyro_ros.mcap_io.cdr import stamp_ns
from vibrogyro_ros.mcap_io.schema import normalize_type, ros2msg_definition
from vibrogyro_ros.mcap_io.writer import log_time_ns

#: Messages buffered per client before its oldest are dropped.
BACKLOG = 4096


class LiveServer:
    """Foxglove WebSocket server on 127.0.0.1 forwarding CDR messages of ROS 2 topics.

    ``port`` is live_bridge's parameter (its row in :mod:`vibrogyro_ros.core.parameters`
    holds the default and range). Raises ``ValueError`` naming ``port`` when it cannot be
    bound.
    """

    def __init__(self, *, port: int, name: str = "vibrogyro") -> None:
        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=name,
                host=LIVE_HOST,
                port=port,
                capabilities=[Capability.Time],
                context=self._ctx,
                message_backlog_size=BACKLOG,
            )
        except RuntimeError as exc:
            raise ValueError(f"port: cannot serve on {LIVE_HOST}:{port}: {exc}") from None
        self._channels: dict[str, tuple[Any, str]] = {}
        self._closed = False

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """What to open in the Foxglove app (Open connection → Foxglove WebSocket)."""
        return live_url(self.port)

    def add_channel(self, topic: str, type_name: str) -> None:
        """Advertise ``topic`` with the ``ros2msg`` schema of ``type_name`` (``pkg/msg/Type``)."""
        schema = foxglove.Schema(
            name=normalize_type(type_name),
            encoding="ros2msg",
            data=ros2msg_definition(type_name).encode("utf-8"),
        )
        channel = foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self._ctx)
        self._channels[topic] = (channel, normalize_type(type_name))

    def write(self, topic: str, data: bytes | memoryview, log_time: int | None = None) -> None:
        """Forward one serialized message of an advertised ``topic``.

        ``log_time`` defaults to the message's simulation time (its stamp; a batch's last
        sample), as the recorder's. A ``/clock`` message also sets the server's time.
        """
        channel, type_name = self._channels[topic]
        raw = bytes(data)
        if log_time is None:
            log_time = log_time_ns(type_name, raw)
        if type_name == CLOCK_TOPIC.type_name:
            self._server.broadcast_time(stamp_ns(raw))
        channel.log(raw, log_time=log_time if log_time is not None and log_time >= 0 else None)

    def close(self) -> None:
        """Stop serving (idempotent): clients see the connection close."""
        if not self._closed:
            self._closed = True
            for channel, _ in self._channels.values():
                channel.close()
            self._server.stop()
