"""`walker sim --live` and `walker run --live` (SPEC 17.2): a short simulated run served by the
real foxglove-sdk server, watched by a real WebSocket client speaking the Foxglove protocol;
the channels are the run log's; the map reaches a late subscriber; the layout ships."""

from __future__ import annotations

import asyncio
import json
import queue
import re
import subprocess
import sys
import threading

import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.core.record import STATES

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("rosbags")
from foxglove_ws_client import FoxgloveClient, bag_channels  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from walker.cli.sim_cmd import layout_path  # noqa: E402
from walker.io.runlog import SIM_TOPICS, TOPICS, VIEW_TOPICS  # noqa: E402

TYPES = {**TOPICS, **SIM_TOPICS, **VIEW_TOPICS}
SIM_RUN = set(TOPICS) | {"/walker/paths", "/tf_static"}  # what every simulated run has
TIMEOUT_S = 60.0  # generous: a loaded machine; every wait ends on an event
URL = re.compile(r"ws://127\.0\.0\.1:(\d+)")
runner = CliRunner()


def _lines(stream, into: queue.Queue) -> None:
    for line in stream:
        into.put(line)
    into.put(None)


def wait_for_url(lines: queue.Queue, seen: list[str]) -> str:
    """The live view's address from the run's stderr (its first lines)."""
    while True:
        line = lines.get(timeout=TIMEOUT_S)
        if line is None:
            raise AssertionError("the run ended before serving:\n" + "".join(seen))
        seen.append(line)
        if (match := URL.search(line)) is not None:
            return match.group(0)


def test_sim_live_serves_the_run_logs_channels_to_a_foxglove_client(tmp_path):
    bag = tmp_path / "run"
    # --live paces the run to the wall clock: 4 s of simulated time last at least ~4 s.
    proc = subprocess.Popen(
        [sys.executable, "-m", "walker.cli", "sim", "t-junction", "--duration", "4", "--live",
         "--live-port", "0", "--log", str(bag), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc.stderr, lines), daemon=True).start()
    stdout: list[str] = []
    out_reader = threading.Thread(target=lambda: stdout.append(proc.stdout.read()), daemon=True)
    out_reader.start()
    seen: list[str] = []
    try:
        url = wait_for_url(lines, seen)
        assert "import the layout" in seen[-1] and seen[-1].rstrip().endswith(
            "foxglove_layout.json")

        async def watch():
            client = await FoxgloveClient.connect(url, TIMEOUT_S)
            await client.wait_for_topics(SIM_RUN, TIMEOUT_S)
            watched = {"/scan", "/left_ft/wrench", "/walker/state", "/walker/paths",
                       "/ground_truth/odom"}
            await client.subscribe(*watched)
            first = await client.first_of_each(watched, TIMEOUT_S)
            await client.subscribe("/map")  # late: the map was sent before we connected
            first.update(await client.first_of_each({"/map"}, TIMEOUT_S))
            channels = {t: (c["schemaName"], c["schemaEncoding"], c["schema"])
                        for t, c in client.channels.items()}
            await client.close()
            return first, channels

        first, channels = asyncio.run(watch())
        proc.wait(timeout=TIMEOUT_S * 2)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out_reader.join(TIMEOUT_S)
    assert proc.returncode in (0, 1), "".join(seen)  # 4 s may be short of the exit region
    result = json.loads(stdout[0])

    for topic in SIM_RUN:
        assert channels[topic][:2] == (TYPES[topic], "ros2msg"), topic
    scan = first["/scan"].msg
    assert len(scan.ranges) == 1081 and scan.header.frame_id == "laser"
    assert first["/left_ft/wrench"].msg.header.frame_id == "left_ft"
    assert first["/walker/state"].msg.data in STATES
    assert first["/walker/paths"].msg.markers[0].header.frame_id == "base_link"
    assert first["/ground_truth/odom"].msg.header.frame_id == "map"
    grid = first["/map"].msg
    assert grid.info.width > 100 and grid.info.height > 100 and 100 in set(grid.data)

    # The run log holds the same channels with the same schemas ...
    in_bag = bag_channels(bag)
    assert {t: in_bag.get(t) for t in channels} == channels
    # ... and the planner's paths, from planning steps at most 10 Hz (SPEC 17.2).
    with AnyReader([bag]) as reader:
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        records = [c for c in reader.connections if c.topic == "/walker/record"]
        planned = sum(json.loads(reader.deserialize(raw, c.msgtype).data)["planned"]
                      for c, _, raw in reader.messages(connections=records))
    assert planned > 100
    assert 10 * (result["sim_time_s"] - 0.5) * 0.8 <= counts["/walker/paths"] < planned / 2
    # Paced: the wall clock took about as long as the simulated run (the tare is not paced).
    assert result["wall_time_s"] >= result["sim_time_s"] - 0.5


def test_run_live_without_a_log_and_without_a_client():
    r = runner.invoke(app, ["run", "--scenario", "t-junction", "--clock", "sim", "--duration",
                            "1", "--live", "--live-port", "0", "--json"])
    assert r.exit_code == 0, r.stderr
    assert URL.search(r.stderr) and "foxglove_layout.json" in r.stderr
    d = json.loads(r.stdout)
    assert d["log"] is None
    # 1 s of cycles: the paths at most every 0.1 s, and at each change of state or cluster.
    assert d["log_counts"]["/map"] == 1 and 5 <= d["log_counts"]["/walker/paths"] <= 15


def test_missing_foxglove_is_one_line_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "foxglove", None)
    r = runner.invoke(app, ["sim", "t-junction", "--live", "--json"])
    assert r.exit_code == 2
    (line,) = r.stderr.strip().splitlines()
    assert "foxglove-sdk" in line and "pip install 'walker[live]'" in line


def test_the_layout_ships_and_shows_only_topics_a_run_writes():
    layout = json.loads(open(layout_path(), encoding="utf-8").read())
    panels = layout["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(
            node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    kinds = {panel_id.split("!")[0] for panel_id in panels}
    assert {"3D", "Plot", "StateTransitions", "RawMessages"} <= kinds
    three_d = panels["3D!walker"]
    assert three_d["followTf"] == "map"
    assert {"/scan", "/walker/paths", "/map", "/people/markers"} <= set(three_d["topics"])
    shown = set(three_d["topics"])
    for panel in panels.values():
        for series in panel.get("paths", []):
            shown.add(series["value"].split(".")[0])
        if "topicPath" in panel:
            shown.add(panel["topicPath"].split(".")[0])
    assert {"/left_ft/wrench", "/right_ft/wrench", "/cmd_vel", "/walker/state"} <= shown
    assert shown <= set(TYPES)


def test_realtime_pacing_changes_when_not_what():
    fast = runner.invoke(app, ["sim", "t-junction", "--duration", "2", "--json"])
    paced = runner.invoke(app, ["sim", "t-junction", "--duration", "2", "--json", "--realtime"])
    assert fast.exit_code == paced.exit_code, paced.stderr
    a, b = json.loads(fast.stdout), json.loads(paced.stdout)
    timing = {"wall_time_s", "real_time_factor", "controller_cycle_ms"}
    assert {k: v for k, v in a.items() if k not in timing} == \
        {k: v for k, v in b.items() if k not in timing}
    assert b["wall_time_s"] >= b["sim_time_s"] - 0.5  # the tare is not paced
