"""Where a run's serialised messages go: a bag folder, a live view, or both (SPEC 1, 17.2).

`walker.io.runlog.RunLog` builds each message once and serialises it to CDR once; an `Outlet`
takes the serialised message. The bag writer (`walker.io.bag_writer.BagWriter`, the run log's
MCAP file) is one, the Foxglove WebSocket server (`walker.io.live_view.LiveServer`) another, so
a recorded log and a live run carry the same topics, the same `ros2msg` schemas and the same
bytes. `Outlets` hands every message to each of several.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from walker.io.bag_writer import BagTopic


class Outlet(Protocol):
    """What takes a run's serialised messages (`BagWriter` has exactly these methods)."""

    def add_topic(self, topic: BagTopic) -> int:
        """Register a topic (name, type, schema text, QoS); returns its channel id."""
        ...

    def write(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        """One CDR message of a registered topic at bag time `log_time_ns` (ns since 1970)."""
        ...

    def flush(self) -> None: ...

    def close(self) -> None: ...


class Outlets:
    """Several outlets as one `Outlet`: each topic is registered in all of them, each message
    written to each in the order given.

    One outlet that fails (a full disk under the bag) does not keep a message from the others:
    all are called, then the first error is raised.
    """

    def __init__(self, outlets: Sequence[Outlet]) -> None:
        self._outlets = tuple(outlets)
        self._ids: list[tuple[int, ...]] = []  # per channel id - 1: each outlet's own id

    def add_topic(self, topic: BagTopic) -> int:
        self._ids.append(tuple(outlet.add_topic(topic) for outlet in self._outlets))
        return len(self._ids)

    def write(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        first: Exception | None = None
        for outlet, own_id in zip(self._outlets, self._ids[channel_id - 1], strict=True):
            try:
                outlet.write(own_id, log_time_ns, data)
            except Exception as exc:  # noqa: BLE001 - raised below, once the others have it
                first = first or exc
        if first is not None:
            raise first

    def flush(self) -> None:
        _call_each(self._outlets, "flush")

    def close(self) -> None:
        _call_each(self._outlets, "close")


def _call_each(outlets: Sequence[Outlet], method: str) -> None:
    """Call `method` of every outlet, then raise the first error (if any)."""
    first: Exception | None = None
    for outlet in outlets:
        try:
            getattr(outlet, method)()
        except Exception as exc:  # noqa: BLE001 - raised below, once the others ran
            first = first or exc
    if first is not None:
        raise first
