"""`walker replay` (SPEC 17.1): recorded runs through the controller again, compared with the
log. Real runs (PyBullet, and the protocol emulators for the hardware log), real run logs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.io.log_reader import read_run
from walker.io.log_recover import recover_run_log
from walker.runtime.replay import replay

pytest.importorskip("rosbags")
pytest.importorskip("mcap")

runner = CliRunner()


def _json(result):
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def tj_log(tmp_path_factory):
    """14 s of the T-junction: up the stem, observing, the vote to the left, into the branch."""
    log = tmp_path_factory.mktemp("replay") / "tj"
    r = runner.invoke(app, ["sim", "t-junction", "--duration", "14", "--log", str(log),
                            "--json"])
    assert r.exit_code in (0, 1), r.output  # cut short, it has not reached the exit: 1
    assert json.loads(r.stdout.strip().splitlines()[-1])["decision"]["branch"] == "left"
    return log


def test_a_sim_log_replays_bit_for_bit(tj_log, tmp_path):
    out = tmp_path / "again"
    d = _json(runner.invoke(app, ["replay", str(tj_log), "--json", "--out", str(out),
                                  "--plot", str(tmp_path / "replay.png")]))
    assert d["exact_replay"] and d["identical"]
    assert d["cycles"] == d["compared_cycles"] > 1300  # 13.75 s of 100 Hz cycles
    assert d["commands_differ"] == 0
    assert d["u_diff_mps"] == {"max": 0.0, "rms": 0.0}
    assert d["omega_diff_radps"] == {"max": 0.0, "rms": 0.0}
    assert d["state_agreement"] == 1.0 and d["state_differences"] == []
    assert [x["branch"] for x in d["decisions_logged"]] == ["left"]
    assert d["decisions_replayed"] == d["decisions_logged"]
    assert (tmp_path / "replay.png").stat().st_size > 20_000
    # The replayed run, written as a log of its own, replays bit for bit too.
    again = _json(runner.invoke(app, ["replay", str(out), "--json"]))
    assert again["identical"] and again["cycles"] == d["cycles"]


def test_another_configuration_shows_where_the_decision_moves(tj_log, tmp_path):
    other = tmp_path / "other.yaml"
    other.write_text("voting:\n  min_votes: 40.0\n")  # four times the votes before deciding
    d = _json(runner.invoke(app, ["replay", str(tj_log), "--config", str(other), "--json"]))
    assert not d["identical"]
    logged, replayed = d["decisions_logged"], d["decisions_replayed"]
    assert [x["branch"] for x in replayed] == ["left"]
    assert replayed[0]["t_s"] > logged[0]["t_s"] + 0.1  # more votes take longer to collect


def test_the_table_says_identical(tj_log):
    r = runner.invoke(app, ["replay", str(tj_log)], env={"COLUMNS": "120"})
    assert r.exit_code == 0, r.output
    assert "identical" in r.stdout and "left at" in r.stdout


def test_a_hardware_log_from_the_emulators_replays_bit_for_bit(tmp_path):
    log = tmp_path / "hw"
    r = runner.invoke(app, ["run", "--hardware", "--emulate", "--yes", "--duration", "3",
                            "--log", str(log), "--json"])
    assert r.exit_code == 0, r.output
    run = read_run(log)
    assert run.is_walker_log and len(run.records) > 100  # overruns skip cycles under load
    s = replay(run).summary()
    assert s["identical"], s
    assert s["controller"] == "iwalk"


def test_a_log_cut_by_a_kill_replays_up_to_its_last_chunk(tj_log, tmp_path):
    cut = tmp_path / "cut"
    shutil.copytree(tj_log, cut)
    mcap = next(cut.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])  # killed inside a flush: no footer
    r = runner.invoke(app, ["replay", str(cut)])
    assert r.exit_code == 2
    assert "walker log recover" in r.output and str(cut) in r.output
    recover_run_log(cut)
    run = read_run(cut)
    full = read_run(tj_log)
    assert 0 < len(run.records) < len(full.records)
    s = replay(run).summary()
    assert s["identical"] and s["cycles"] == len(run.records)


def test_a_bag_without_walker_records_replays_on_its_streams(tj_log, tmp_path):
    """A foreign ROS 2 bag: only the sensor topics (renamed) and the commands."""
    from rosbags.rosbag2 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "foreign"
    rename = {"/left_ft/wrench": "/l/wrench", "/right_ft/wrench": "/r/wrench",
              "/scan": "/front/scan", "/odom": "/wheel/odom", "/cmd_vel": "/cmd_vel"}
    with Reader(tj_log) as src, Writer(bag, version=8) as dst:
        store = get_typestore(Stores.ROS2_HUMBLE)
        conns = {c.topic: dst.add_connection(rename[c.topic], c.msgtype, typestore=store)
                 for c in src.connections if c.topic in rename}
        for c, t, raw in src.messages():
            if c.topic in conns:
                dst.write(conns[c.topic], t, raw)
    args = ["replay", str(bag), "--json", "--left-topic", "/l/wrench", "--right-topic",
            "/r/wrench", "--scan-topic", "/front/scan", "--odom-topic", "/wheel/odom",
            "--tare-s", "0.25"]  # the simulated user takes hold at 0.3 s
    d = _json(runner.invoke(app, args))
    assert not d["exact_replay"]
    assert d["cycles"] > 1000 and d["compared_cycles"] > 1000
    # Open loop on the same data, its own tare and cycle phase: close to what was sent.
    assert d["u_diff_mps"]["rms"] < 0.05 and d["omega_diff_radps"]["rms"] < 0.05
    assert [x["branch"] for x in d["decisions_replayed"]] == ["left"]


def test_bad_logs_get_one_line(tmp_path, tj_log):
    missing = runner.invoke(app, ["replay", str(tmp_path / "nope")])
    assert missing.exit_code == 2 and "no such run log or bag" in missing.output
    (tmp_path / "empty").mkdir()
    empty = runner.invoke(app, ["replay", str(tmp_path / "empty")])
    assert empty.exit_code == 2 and "empty" in empty.output
    wrong = runner.invoke(app, ["replay", str(tj_log), "--scan-topic", "/laser"])
    assert wrong.exit_code == 2
    assert "no topic /laser" in wrong.output and "/scan (sensor_msgs/msg/LaserScan)" in wrong.output
    out = runner.invoke(app, ["replay", str(tj_log), "--out", str(tj_log)])
    assert out.exit_code == 2 and "already exists" in out.output
    assert len(Path(tj_log).glob("*.mcap").__next__().read_bytes()) > 0
