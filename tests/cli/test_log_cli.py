"""`walker log recover` through the CLI (exit codes, --json, a repaired bag)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.core.messages import Command

pytest.importorskip("rosbags")
pytest.importorskip("mcap")
from rosbags.highlevel import AnyReader  # noqa: E402

from walker.io.runlog import RunLog  # noqa: E402

runner = CliRunner()


def unsealed_log(tmp_path):
    """A run log as a kill in the middle of a flush leaves it: 10 messages flushed, then the
    file's end unsealed."""
    bag = tmp_path / "run"
    log = RunLog(bag, flush_interval_s=None)
    for k in range(10):
        log.command(1.0 + 0.01 * k, Command(0.1 * k, 0.0))
    log.flush()
    data = bytearray(log.mcap_path.read_bytes())
    data[-8:] = bytes(8)
    log.mcap_path.write_bytes(bytes(data))
    return bag


def test_recover_repairs_a_log_and_says_what_it_did(tmp_path):
    bag = unsealed_log(tmp_path)
    r = runner.invoke(app, ["log", "recover", str(bag)])
    assert r.exit_code == 0, r.output
    assert "rebuilt" in r.stderr and "10 messages" in r.stderr
    with AnyReader([bag]) as reader:
        assert reader.message_count == 10
    r = runner.invoke(app, ["log", "recover", str(bag), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["action"] == "complete" and out["message_count"] == 10
    assert out["topics"] == {"/cmd_vel": 10} and out["path"] == str(bag)


def test_recover_json_of_a_rebuild(tmp_path):
    bag = unsealed_log(tmp_path)
    r = runner.invoke(app, ["log", "recover", str(bag), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["action"] == "rebuilt" and out["bytes_dropped"] > 0


def test_recover_a_folder_that_is_not_a_log_is_one_line_and_exit_2(tmp_path):
    r = runner.invoke(app, ["log", "recover", str(tmp_path)])
    assert r.exit_code == 2
    assert r.stderr.startswith("error:") and "no .mcap file" in r.stderr
    assert "Traceback" not in r.output


def test_log_help_lists_recover():
    r = runner.invoke(app, ["log", "--help"])
    assert r.exit_code == 0 and "recover" in r.stdout
