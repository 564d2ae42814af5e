"""ROS 2 node that serves topics live on a Foxglove WebSocket (``vibrogyro run --live``).

A thin shell around :class:`~vibrogyro_ros.live.LiveServer`: it subscribes to each of its
``topics`` raw, as the recorder does (the CDR bytes the publisher sent, with the recorder's
QoS rules, :func:`~vibrogyro_ros.nodes.recorder_node.subscription_qos`), and forwards every
message to the server, which advertises one ``ros2msg``/``cdr`` channel per topic on
127.0.0.1:``port``. Open ``ws://127.0.0.1:<port>`` in the Foxglove app to watch the run.

The subscriptions exist before the server listens, so a client that can connect sees every
message from then on. Parameters (``port``, ``topics``): the parameter table's rows
(:mod:`vibrogyro_ros.core.parameters`). A port that cannot be bound is one line on stderr
and exit 2.
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.context import Context
from rclpy.node import Node

from vibrogyro_ros.core.parameters import node_parameters
from vibrogyro_ros.live import LiveServer
from vibrogyro_ros.mcap_io.topics import message_class, parse_topics
from vibrogyro_ros.nodes.common import declare_all, main_for, read_values
from vibrogyro_ros.nodes.recorder_node import subscription_qos

#: The bridge's parameters: its rows of the parameter table.
LIVE_PARAMS = node_parameters("live_bridge")


class LiveBridge(Node):
    """Forwards raw messages of the configured topics to a Foxglove WebSocket server."""

    def __init__(self, *, context: Context | None = None, **kwargs: Any) -> None:
        super().__init__("live_bridge", context=context, **kwargs)
        declare_all(self, LIVE_PARAMS)
        values = read_values(self, LIVE_PARAMS)
        topics = parse_topics([str(t) for t in values["topics"]])
        self._server: LiveServer | None = None
        resolved = [(spec, self.resolve_topic_name(spec.name)) for spec in topics]
        self._subs = [
            self.create_subscription(
                message_class(spec.type_name),
                spec.name,
                self._forward(name),
                subscription_qos(spec.qos, spec.type_name),
                raw=True,
            )
            for spec, name in resolved
        ]
        server = LiveServer(port=int(values["port"]), name=self.get_fully_qualified_name())
        for spec, name in resolved:
            server.add_channel(name, spec.type_name)
        self._server = server
        self.get_logger().info(f"serving {len(resolved)} topics on {server.url}")

    def _forward(self, topic: str) -> Any:
        def on_message(data: bytes) -> None:
            if self._server is not None:
                self._server.write(topic, data)

        return on_message

    @property
    def url(self) -> str:
        """The server's address (``ws://127.0.0.1:<port>``)."""
        assert self._server is not None
        return self._server.url

    def close(self) -> None:
        """Stop the server (idempotent)."""
        if self._server is not None:
            self._server.close()


def main(args: list[str] | None = None) -> int:
    """Serve until SIGINT (exit 0); a bad parameter or busy port: one line, exit 2."""
    return main_for(LiveBridge, args)


if __name__ == "__main__":
    sys.exit(main())
