"""The live view: a run's messages over the Foxglove WebSocket protocol (SPEC 17.2).

`LiveServer` is a Foxglove WebSocket server (foxglove-sdk, the optional `live` extra: `pip
install 'walker[live]'`, imported when a server starts) and an outlet of the run log
(`walker.io.outlets.Outlet`): `walker.io.runlog.RunLog` builds and serialises each message once
and hands the same bytes to the bag and to the server. So the live channels are the run log's
topics, with the same ROS 2 message schemas (`ros2msg` schema text, CDR messages, the message's
bag time as its log time), and a live run and a recorded log open in Foxglove with the same
panels (the layout `walker/viz/foxglove_layout.json`).

Channels appear as their first message is written (a client connecting later is told of all of
them). Latched topics (`/map`, `/tf_static`, `/walker/setup`: transient local in the bag) keep
their latest message, and the server sends it again whenever a client subscribes to one, so a
client that connects after the start still gets the map. The SDK does not name the new
client's sink to Python, so the message goes to every subscriber of that topic; a map sent
twice is drawn once.

Nothing here runs on the control loop's thread: the run log's writer thread
(`walker.runtime.log_fanout.LogThread`) serialises and calls `write`, which hands the bytes to
the SDK; the SDK's own threads encode the frames and send them, and drop the oldest data
messages of a client that cannot keep up (`message_backlog_size`) rather than wait for it.
The server listens on 127.0.0.1 unless told otherwise: the WebSocket has no authentication.
"""

from __future__ import annotations

import threading
from typing import Any

from walker.errors import WalkerError
from walker.io.bag_writer import BagTopic
from walker.optional import optional_import

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
"""Foxglove's default connection string is ws://localhost:8765."""
MESSAGE_ENCODING = "cdr"


def import_foxglove() -> Any:
    """The `foxglove` module (foxglove-sdk), or a WalkerError naming the extra."""
    return optional_import("foxglove", package="foxglove-sdk",
                           needed_for="the live view (--live)", extra="live")


class LiveServer:
    """A Foxglove WebSocket server publishing a run's serialised messages (an `Outlet`).

    Args:
        host: the interface to listen on (127.0.0.1: this machine only).
        port: TCP port; 0 picks a free one (`port` then tells which).
        name: the server name Foxglove shows.

    Raises:
        WalkerError: foxglove-sdk is missing, or the server cannot listen there (the port is
            taken, the host is unknown).
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 name: str = "walker") -> None:
        fox = import_foxglove()
        websocket = optional_import("foxglove.websocket", package="foxglove-sdk",
                                    needed_for="the live view (--live)", extra="live")
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise WalkerError(f"live view: the port must be 0..65535, got {port!r}")
        self._fox = fox
        self._context = fox.Context()  # its own channels: several servers in one process
        # By channel id - 1, as `add_topic` numbers them: (SDK channel, latched).
        self._channels: list[tuple[Any, bool]] = []
        self._latched: dict[int, tuple[Any, bytes, int]] = {}  # SDK channel id -> last message
        self._lock = threading.Lock()
        self._closed = False
        self.host = host
        try:
            self._server = fox.start_server(
                name=name, host=host, port=port, context=self._context,
                server_listener=_listener(websocket.ServerListener, self._resend_latched))
        except RuntimeError as exc:
            raise WalkerError(f"live view: cannot listen on {host}:{port} ({exc}); choose "
                              "another port (--live-port) or host (--live-host)") from None
        self.port: int = self._server.port

    @property
    def url(self) -> str:
        """Where a Foxglove client connects: ws://HOST:PORT."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    # ---- Outlet ------------------------------------------------------------------------------
    def add_topic(self, topic: BagTopic) -> int:
        """Advertise a topic to the clients (its ROS 2 type as the schema name, the `ros2msg`
        text as the schema); returns its channel id for `write`."""
        schema = self._fox.Schema(name=topic.msgtype, encoding=topic.schema_encoding,
                                  data=topic.msgdef.encode())
        channel = self._fox.Channel(topic.name, schema=schema, message_encoding=MESSAGE_ENCODING,
                                    context=self._context)
        latched = any(q.get("durability") == "transient_local" for q in topic.qos)
        with self._lock:
            self._channels.append((channel, latched))
            return len(self._channels)

    def write(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        """Send one CDR message to the topic's subscribers, stamped `log_time_ns`."""
        channel, latched = self._channels[channel_id - 1]
        if latched:
            with self._lock:
                self._latched[channel.id()] = (channel, bytes(data), log_time_ns)
        channel.log(bytes(data), log_time=log_time_ns)

    def flush(self) -> None:
        """Nothing to do: the SDK sends as messages come."""

    def close(self) -> None:
        """Stop the server (clients see the connection close); safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            channels = [channel for channel, _ in self._channels]
        for channel in channels:
            channel.close()
        self._server.stop()

    # ---- latching ----------------------------------------------------------------------------
    def _resend_latched(self, channel_id: int) -> None:
        """A client subscribed to `channel_id` (SDK id): send a latched topic's last message."""
        with self._lock:
            latest = None if self._closed else self._latched.get(channel_id)
        if latest is not None:
            channel, data, log_time_ns = latest
            channel.log(data, log_time=log_time_ns)


def _listener(base: type, on_subscribe: Any) -> Any:
    """A `foxglove.websocket.ServerListener` (defined here: foxglove is imported lazily) that
    calls `on_subscribe(channel_id)` for every new subscription."""

    class Listener(base):  # type: ignore[misc, valid-type]
        def on_subscribe(self, client: Any, channel: Any) -> None:
            on_subscribe(channel.id)

    return Listener()


def connect_hint(url: str, layout: str) -> str:
    """The line that tells a user how to watch: where to connect and which layout to import."""
    return (f"live view: open Foxglove, Open connection, Foxglove WebSocket, {url}, then import "
            f"the layout {layout}")
