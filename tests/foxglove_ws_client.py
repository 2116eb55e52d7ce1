"""A small Foxglove WebSocket protocol client for the live view's tests (SPEC 17.2).

It speaks what Foxglove speaks (the `websockets` package, subprotocol `foxglove.sdk.v1` or
`foxglove.websocket.v1`, whichever the server picks): it reads the server's `serverInfo` and
`advertise` messages, subscribes by topic and reads binary MessageData frames (opcode 1: u32
subscription id, u64 log time in ns, the message). It decodes CDR messages with a rosbags
type store built from the advertised `ros2msg` schema text only, as Foxglove decodes them.
"""

from __future__ import annotations

import asyncio
import json
import struct
from dataclasses import dataclass
from typing import Any

import websockets
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
_MESSAGE_DATA = 0x01
_HEAD = struct.Struct("<BIQ")


@dataclass(frozen=True)
class LiveMessage:
    topic: str
    log_time_ns: int
    data: bytes  # the CDR message as sent
    msg: Any  # decoded


class FoxgloveClient:
    """One connection to a Foxglove WebSocket server."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, dict[str, Any]] = {}  # by topic
        self._by_subscription: dict[int, str] = {}
        self._next_id = 1
        self._store = get_typestore(Stores.EMPTY)

    @classmethod
    async def connect(cls, url: str, timeout_s: float = 30.0) -> FoxgloveClient:
        # No limit on the frames queued unread: with one, websockets stops reading when the
        # test is not reading, and a close waits behind the data until its timeout.
        ws = await websockets.connect(url, subprotocols=list(SUBPROTOCOLS), max_size=None,
                                      max_queue=None, open_timeout=timeout_s)
        return cls(ws)

    async def close(self) -> None:
        await self.ws.close()

    async def _receive(self, timeout_s: float) -> LiveMessage | None:
        """Handle one frame from the server; a data message is returned, the rest kept."""
        frame = await asyncio.wait_for(self.ws.recv(), timeout_s)
        if isinstance(frame, str):
            op = json.loads(frame)
            if op["op"] == "serverInfo":
                self.server_info = op
            elif op["op"] == "advertise":
                for channel in op["channels"]:
                    self.channels[channel["topic"]] = channel
            return None
        if frame[0] != _MESSAGE_DATA:
            return None  # server time and the like
        _, subscription, log_time = _HEAD.unpack_from(frame)
        topic = self._by_subscription[subscription]
        data = bytes(frame[_HEAD.size:])
        return LiveMessage(topic, log_time, data, self.decode(topic, data))

    async def wait_for_topics(self, topics: set[str], timeout_s: float = 30.0) -> None:
        """Read until every topic in `topics` is advertised."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not topics <= set(self.channels):
            left = deadline - loop.time()
            if left <= 0:
                raise TimeoutError(f"not advertised within {timeout_s} s: "
                                   f"{sorted(topics - set(self.channels))}")
            await self._receive(left)

    async def subscribe(self, *topics: str) -> None:
        subscriptions = []
        for topic in topics:
            sid, self._next_id = self._next_id, self._next_id + 1
            self._by_subscription[sid] = topic
            subscriptions.append({"id": sid, "channelId": self.channels[topic]["id"]})
            schema = self.channels[topic]
            self._store.register(get_types_from_msg(schema["schema"], schema["schemaName"]))
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    async def first_of_each(self, topics: set[str],
                            timeout_s: float = 30.0) -> dict[str, LiveMessage]:
        """Read until a message of every topic in `topics` has come; the first of each."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        got: dict[str, LiveMessage] = {}
        while not topics <= set(got):
            left = deadline - loop.time()
            if left <= 0:
                raise TimeoutError(f"no message within {timeout_s} s on "
                                   f"{sorted(topics - set(got))}")
            message = await self._receive(left)
            if message is not None and message.topic in topics:
                got.setdefault(message.topic, message)
        return got

    def decode(self, topic: str, data: bytes) -> Any:
        """A CDR message of `topic`, with the types of its advertised schema."""
        return self._store.deserialize_cdr(data, self.channels[topic]["schemaName"])


def bag_channels(bag) -> dict[str, tuple[str, str, str]]:
    """topic -> (schema name, schema encoding, schema text) of the run log's MCAP file."""
    with open(bag / f"{bag.name}.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    return {c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding,
                      summary.schemas[c.schema_id].data.decode())
            for c in summary.channels.values()}
