"""`walker run` end to end: the CLI on the simulator, on in-process emulators, and as a separate
process driving this process' emulators (exit codes, SIGTERM, a killed process and the
device-side watchdog, the run log)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

pytest.importorskip("serial", reason="pyserial is not installed (walker[hardware])")
rosbags = pytest.importorskip("rosbags")

from loop_rig import GRIP_N, PUSH_N  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from walker.cli.app import app  # noqa: E402
from walker.io.runlog import recover_run_log  # noqa: E402
from walker.runtime.emulation import EmulatedRobot  # noqa: E402

pytestmark = pytest.mark.timeout(60)

WALKER = ("import sys; from walker.cli.app import main; sys.argv[0] = 'walker'; main()")
CMD_SET_SERIAL_TIMEOUT = 14


def read_topics(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def wait_for(predicate, timeout_s: float, what: str) -> float:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return time.monotonic()
        time.sleep(0.002)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def emu():
    robot = EmulatedRobot(lifetime_s=50.0).start()
    robot.set_hands(0.0, 0.0, 0.0)
    yield robot
    robot.stop()


def spawn(emu: EmulatedRobot, *args: str) -> subprocess.Popen:
    env = {**os.environ, **emu.environment()}
    env.pop("DISPLAY", None)
    return subprocess.Popen([sys.executable, "-c", WALKER, "run", "--hardware", "--robot",
                             "emulated.yaml", "--yes", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def armed(emu: EmulatedRobot) -> bool:
    """The loop sets the RoboClaw's serial timeout (watchdog) just before it enables."""
    return CMD_SET_SERIAL_TIMEOUT in emu.drive.packets


def push_and_wait_moving(emu: EmulatedRobot, proc: subprocess.Popen) -> None:
    wait_for(lambda: armed(emu) or proc.poll() is not None, 20.0, "the loop to arm")
    assert proc.poll() is None, proc.communicate()
    time.sleep(0.3)
    assert emu.drive.speeds == [0, 0]  # armed, hands off: standing still
    emu.set_hands(GRIP_N, 0.0, 0.0)
    time.sleep(0.3)
    assert emu.drive.speeds == [0, 0]  # gripped, no push
    emu.set_hands(GRIP_N, PUSH_N, PUSH_N)
    wait_for(lambda: min(emu.drive.speeds) > 500, 3.0, "the wheels to turn forward")


def test_sigterm_zero_disable_close_and_a_readable_log(emu, tmp_path):
    log = tmp_path / "run"
    proc = spawn(emu, "--duration", "30", "--json", "--log", str(log))
    try:
        push_and_wait_moving(emu, proc)
        time.sleep(2.5)  # a flush of the log, and > 100 frames even on a busy machine
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=15)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    data = json.loads(out)
    assert data["stop_reason"] == "stopped" and data["fault"] is None
    assert data["shutdown"] == ["zero", "disable", "close", "log"]
    assert data["max_u_cmd_mps"] > 0.3 and data["mode"] == "hardware"
    assert emu.drive.speeds == [0, 0] and emu.drive.watchdog_trips == 0  # stopped by command
    topics = read_topics(log)
    assert topics["/cmd_vel"][-1].linear.x == 0.0
    assert max(m.linear.x for m in topics["/cmd_vel"]) > 0.3
    assert len(topics["/left_ft/wrench"]) > 100 and len(topics["/odom"]) > 100
    assert topics["/walker/state"][-1].data == "normal"
    assert data["log_counts"]["/cmd_vel"] == len(topics["/cmd_vel"])


def test_killed_process_the_device_watchdog_stops_the_wheels(emu, tmp_path):
    log = tmp_path / "run"
    proc = spawn(emu, "--duration", "30", "--log", str(log))
    try:
        push_and_wait_moving(emu, proc)
        time.sleep(3.0)  # the log is flushed every second of run time: two flushes by now
        assert min(emu.drive.speeds) > 500
        proc.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        stopped = wait_for(lambda: emu.drive.speeds == [0, 0], 2.0, "the watchdog")
        proc.wait(timeout=5)
    finally:
        proc.kill()
    assert emu.drive.watchdog_trips == 1
    assert stopped - killed < 0.2 + 0.15  # watchdog_s of emulated.yaml, plus scheduling
    # The log is a complete bag as of its last flush before the kill, readable as it is;
    # recovery finds nothing to repair.
    assert (log / "metadata.yaml").exists()
    topics = read_topics(log)
    assert len(topics["/cmd_vel"]) >= 100
    assert recover_run_log(log).action == "complete"
    assert len(topics["/cmd_vel"]) >= 100
    assert max(m.linear.x for m in topics["/cmd_vel"]) > 0.3


def test_drive_fault_exits_3_with_the_summary(emu):
    proc = spawn(emu, "--duration", "30", "--json")
    try:
        push_and_wait_moving(emu, proc)
        emu.drive.set_status(0x0080)  # M2 driver fault
        out, err = proc.communicate(timeout=15)
    finally:
        proc.kill()
    assert proc.returncode == 3
    data = json.loads(out)
    assert data["stop_reason"] == "fault" and "M2 driver fault" in data["fault"]
    assert data["shutdown"][:3] == ["zero", "disable", "close"]
    assert "error:" in err and "M2 driver fault" in err
    assert emu.drive.speeds == [0, 0]


runner = CliRunner()


def test_run_on_the_simulator_headless(tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    monkeypatch.delenv("DISPLAY", raising=False)
    log = tmp_path / "sim"
    result = runner.invoke(app, ["run", "--duration", "2", "--json", "--log", str(log)])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["mode"] == "sim" and data["stop_reason"] == "duration"
    # 100 Hz for 2 s: an overrun skips deadlines, a phase correction can fit one more in.
    assert 150 <= data["cycles"] <= 202
    assert data["max_u_cmd_mps"] > 0.05  # the simulated user has started walking
    assert data["shutdown"] == ["zero", "disable", "close", "log"]
    assert data["sim"]["physics_rate"] > 0.5
    topics = read_topics(log)
    # 100 Hz poses sampled by a 100 Hz loop: a sample lands between two cycles now and then.
    assert len(topics["/ground_truth/odom"]) > 100
    assert topics["/ground_truth/odom"][-1].pose.pose.position.x > -6.0


def test_run_emulate_in_process_moves_the_emulated_wheels():
    result = runner.invoke(app, ["run", "--hardware", "--emulate", "--yes", "--duration", "2"])
    assert result.exit_code == 0, result.output
    out = result.stdout
    for row in ("walker run: emulated", "period p50 / p99 / max", "jitter p50 / p99 / max",
                "F/T frame -> command", "F/T stale events", "zero, disable, close"):
        assert row in out
    u_max = float(re.search(r"u_cmd min\.\.max\s*│\s*\S+\.\.\+([0-9.]+) m/s", out)[1])
    assert u_max > 0.1  # the scripted user of --emulate pushed


@pytest.mark.parametrize("args, message", [
    (["--hardware"], "--hardware needs --robot"),
    (["--emulate"], "--emulate needs --hardware"),
    (["--robot", "iwalk"], "--robot needs --hardware"),
    (["--duration", "-1"], "positive number of seconds"),
    (["--hardware", "--robot", "iwalk"], "pass --yes"),
    (["--hardware", "--robot", "nope.yaml", "--yes"], "no such robot profile"),
    (["--hardware", "--robot", "emulated", "--yes"], "WALKER_FT_LEFT_PORT is not set"),
])
def test_bad_input_exits_2(args, message, monkeypatch):
    for var in ("WALKER_FT_LEFT_PORT", "WALKER_FT_RIGHT_PORT", "WALKER_LIDAR_PORT",
                "WALKER_DRIVE_PORT"):
        monkeypatch.delenv(var, raising=False)
    result = runner.invoke(app, ["run", *args], input="")
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split())


def test_unknown_profile_key_is_refused_with_a_suggestion(tmp_path):
    profile = tmp_path / "robot.yaml"
    profile.write_text("name: r\nsafety:\n  ft_stale: 0.03\n")
    result = runner.invoke(app, ["run", "--hardware", "--robot", str(profile), "--yes"])
    assert result.exit_code == 2
    assert "unknown key 'ft_stale'; did you mean 'ft_stale_s'?" in result.output


def test_unreachable_device_at_start_up_exits_3(tmp_path):
    profile = tmp_path / "robot.yaml"
    profile.write_text("name: r\nft:\n  left: {port: /nonexistent/ttyA}\n"
                       "  right: {port: /nonexistent/ttyB}\n"
                       "drive:\n  backend: roboclaw\n  roboclaw: {port: /nonexistent/ttyC}\n")
    result = runner.invoke(app, ["run", "--hardware", "--robot", str(profile), "--yes"])
    assert result.exit_code == 3
    assert "RoboClaw at /nonexistent/ttyC" in result.output
