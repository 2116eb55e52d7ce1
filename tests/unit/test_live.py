"""The live view (SPEC 17.2): a real foxglove-sdk server fed by the run log, a real WebSocket
client speaking the Foxglove protocol. The live channels are the run log's topics with the same
schemas and bytes; a late subscriber still gets the latched map."""

from __future__ import annotations

import asyncio
import sys
import threading
import time

import numpy as np
import pytest

from walker.core.messages import Command, Odometry, Pose2D, Wrench
from walker.core.record import STATES
from walker.errors import WalkerError

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("rosbags")
from foxglove_ws_client import FoxgloveClient, bag_channels  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

from walker.io.live_view import LiveServer  # noqa: E402
from walker.io.runlog import SIM_TOPICS, TOPICS, VIEW_TOPICS, RunLog  # noqa: E402

FORK = [(2.6, -0.6, 4.5, 0.6)]  # a pillar ahead: the far level sees a way past on each side
PUSH_N = 10.0
FED = {"/left_ft/wrench", "/right_ft/wrench", "/scan", "/odom", "/tf", "/ground_truth/odom",
       "/walker/record", "/walker/state", "/walker/paths", "/cmd_vel", "/people/markers"}
LATCHED = {"/map", "/tf_static"}
TYPES = {**TOPICS, **SIM_TOPICS, **VIEW_TOPICS}
TIMEOUT_S = 30.0  # generous: the machine may be busy; every wait ends on an event


def feed(log: RunLog, driver, stop: threading.Event) -> None:
    """What the control loop's log thread writes, at about 200 cycles a second, until `stop`."""
    last_scan = None
    while not stop.is_set():
        t = driver.t
        rec = driver.step(PUSH_N / 2, PUSH_N / 2)
        log.wrenches(t, Wrench(t, (0.0, 4.0, PUSH_N / 2)), Wrench(t, (0.0, 4.0, PUSH_N / 2)))
        if driver.scan is not last_scan:
            log.scan(driver.scan)
            last_scan = driver.scan
        log.odometry(Odometry(t, 0.2, 0.0, 0.2 * t, 0.0, 0.0))
        log.ground_truth(t, Pose2D(0.2 * t, 0.0, 0.0), 0.2, 0.0)
        log.record(rec, {"gate": None})
        if rec.planned:
            log.paths(rec)
        log.command(t, rec.command)
        log.people(t, np.array([[3.0, 1.5]]), 0.23, 1.7)
        time.sleep(0.005)


def bag_message(bag, topic: str) -> bytes:
    with open(bag / f"{bag.name}.mcap", "rb") as f:
        (_, _, message), = make_reader(f).iter_messages(topics=[topic])
    return message.data


def test_live_channels_are_the_run_logs_topics_schemas_and_bytes(tmp_path, driver,
                                                                 make_box_map):
    world = make_box_map(FORK)
    d = driver(world, Pose2D(0.0, 0.0, 0.0))
    d.grip()
    server = LiveServer(port=0)
    assert server.url == f"ws://127.0.0.1:{server.port}" and server.port > 0
    bag = tmp_path / "run"
    log = RunLog(bag, occupancy_map=world, laser_mount=Pose2D(0.4, 0.0, 0.0), outlets=[server])
    stop = threading.Event()
    writer = threading.Thread(target=feed, args=(log, d, stop), daemon=True)
    writer.start()

    async def watch():
        client = await FoxgloveClient.connect(server.url, TIMEOUT_S)
        await client.wait_for_topics(FED | LATCHED, TIMEOUT_S)
        assert client.server_info["name"] == "walker"
        for topic, channel in client.channels.items():
            assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
            assert channel["schemaName"] == TYPES[topic], topic
        await client.subscribe("/scan", "/left_ft/wrench", "/walker/state", "/walker/paths",
                               "/people/markers")
        first = await client.first_of_each({"/scan", "/left_ft/wrench", "/walker/state",
                                            "/walker/paths", "/people/markers"}, TIMEOUT_S)
        # The map was written when the log opened, before this client connected.
        await client.subscribe("/map")
        late = await client.first_of_each({"/map"}, TIMEOUT_S)
        # And a client that connects later still gets it.
        other = await FoxgloveClient.connect(server.url, TIMEOUT_S)
        await other.wait_for_topics({"/map", "/tf_static"}, TIMEOUT_S)
        await other.subscribe("/map", "/tf_static")
        later = await other.first_of_each({"/map", "/tf_static"}, TIMEOUT_S)
        channels = {t: (c["schemaName"], c["schemaEncoding"], c["schema"])
                    for t, c in client.channels.items()}
        await other.close()
        await client.close()
        return first, late["/map"], later, channels

    try:
        first, live_map, later, channels = asyncio.run(watch())
    finally:
        stop.set()
        writer.join(TIMEOUT_S)
        log.close()

    scan = first["/scan"].msg
    assert len(scan.ranges) == 1081 and scan.header.frame_id == "laser"
    assert np.isfinite(scan.ranges).any()
    wrench = first["/left_ft/wrench"].msg
    assert wrench.header.frame_id == "left_ft" and wrench.wrench.force.z == PUSH_N / 2
    assert first["/walker/state"].msg.data in STATES
    paths = first["/walker/paths"].msg.markers
    assert paths[0].action == 3 and {m.header.frame_id for m in paths} == {"base_link"}
    assert [m.type for m in first["/people/markers"].msg.markers] == [3]  # a cylinder
    for message in (live_map, later["/map"]):
        grid = message.msg
        assert (grid.info.height, grid.info.width) == world.occupied.shape
        assert (np.asarray(grid.data).reshape(world.occupied.shape) == 100).sum() == \
            world.occupied.sum()
    (tf,) = later["/tf_static"].msg.transforms
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "laser")

    # A log and a live run look the same: the same topics, schema names and schema text, and
    # the same bytes (the map, sent live three times, is written once to the log).
    assert channels == bag_channels(bag)
    assert live_map.data == later["/map"].data == bag_message(bag, "/map")


def test_closing_the_log_stops_the_server(make_box_map):
    server = LiveServer(port=0)
    log = RunLog(None, outlets=[server], occupancy_map=make_box_map([]))
    assert log.counts() == {"/map": 1}

    async def watch():
        client = await FoxgloveClient.connect(server.url, TIMEOUT_S)
        await client.wait_for_topics({"/map"}, TIMEOUT_S)
        log.close()
        await asyncio.wait_for(client.ws.wait_closed(), TIMEOUT_S)

    asyncio.run(watch())
    with pytest.raises(WalkerError, match="closed"):
        log.command(0.0, Command(0.0, 0.0))
    with pytest.raises(WalkerError, match="no bag folder"):
        _ = log.mcap_path


def test_a_taken_port_is_one_line_naming_the_option():
    server = LiveServer(port=0)
    try:
        with pytest.raises(WalkerError, match=r"cannot listen on 127\.0\.0\.1:\d+ .*--live-port"):
            LiveServer(port=server.port)
    finally:
        server.close()


def test_missing_foxglove_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "foxglove", None)
    with pytest.raises(WalkerError, match=r"foxglove-sdk.*pip install 'walker\[live\]'"):
        LiveServer(port=0)
