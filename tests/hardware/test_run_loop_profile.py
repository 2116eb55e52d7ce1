"""Robot profiles (walker.runtime.profile) and the handle axis mapping (runtime.hardware_io)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from walker.core.messages import Wrench
from walker.errors import ConfigError
from walker.runtime import emulation
from walker.runtime.hardware_io import axis_permutation, build_drive, canonical_wrench
from walker.runtime.profile import (
    HandleSensor,
    load_profile,
    profile_from_dict,
    shipped_profile_names,
    substitute_env,
)

pytestmark = pytest.mark.timeout(60)

EMULATED_ENV = {"WALKER_FT_LEFT_PORT": "/dev/pts/7", "WALKER_FT_RIGHT_PORT": "/dev/pts/8",
                "WALKER_LIDAR_PORT": "40123", "WALKER_DRIVE_PORT": "/dev/pts/9"}


def test_shipped_profiles_load():
    assert {"iwalk", "emulated"} <= set(shipped_profile_names())
    iwalk = load_profile("iwalk", env={})
    assert iwalk.drive.backend == "cia402" and iwalk.drive.cia402.channel == "can0"
    cia402 = iwalk.drive.cia402  # SPEC 11.1: quick-stop ramp, ramp before shutdown
    assert (cia402.quick_stop_option_code, cia402.shutdown_option_code) == (2, 1)
    assert iwalk.ft.left.port == "/dev/ttyUSB0"  # the ${VAR:-fallback}
    assert (iwalk.safety.ft_stale_s, iwalk.safety.lidar_stale_s) == (0.030, 0.150)
    emulated = load_profile("worlds/robots/emulated.yaml", env=EMULATED_ENV)
    assert emulated.lidar.port == 40123 and isinstance(emulated.lidar.port, int)
    assert emulated.lidar.host == "127.0.0.1"
    assert emulated.drive.roboclaw.port == "/dev/pts/9" and emulated.drive.roboclaw.address == 128


def test_the_profiles_option_codes_reach_the_drive():
    import dataclasses

    iwalk = load_profile("iwalk", env={})
    cia402 = dataclasses.replace(iwalk.drive.cia402, quick_stop_option_code=6,
                                 shutdown_option_code=0)
    profile = dataclasses.replace(iwalk, drive=dataclasses.replace(iwalk.drive, cia402=cia402))
    settings = build_drive(profile).settings  # not opened: no CAN bus is touched
    assert (settings.quick_stop_option_code, settings.shutdown_option_code) == (6, 0)


def test_controller_config_takes_geometry_mounting_and_limits():
    profile = profile_from_dict({"geometry": {"handle_offset_m": 0.3},
                                 "lidar": {"x_m": 0.5, "yaw_rad": 0.1},
                                 "limits": {"u_max_mps": 0.8, "accel_max_mps2": 1.0},
                                 "ft": {"left": {"port": "a", "push_axis": "fx",
                                                 "push_sign": -1}, "right": {"port": "b"}}})
    cfg = profile.controller_config()
    assert (cfg.wrench.push_axis, cfg.wrench.grip_axis, cfg.wrench.push_sign) == ("fz", "fy", 1)
    assert cfg.wrench.handle_offset_m == 0.3
    assert (cfg.grid.lidar_x_m, cfg.grid.lidar_yaw_rad) == (0.5, 0.1)
    assert (cfg.limits.u_max_mps, cfg.limits.accel_max_mps2) == (0.8, 1.0)


@pytest.mark.parametrize("data, message", [
    ({"safety": {"ft_stale": 0.03}}, r"unknown key 'ft_stale'; did you mean 'ft_stale_s'\?"),
    ({"drive": {"backend": "canopen"}}, r"drive.backend: expected one of 'cia402', 'roboclaw'"),
    ({"ft": {"left": {"port": "a", "push_axis": "fw"}, "right": {"port": "b"}}},
     "push_axis must be one of"),
    ({"ft": {"left": {"port": "a", "grip_axis": "fz"}, "right": {"port": "b"}}},
     "push_axis and grip_axis must differ"),
    ({"ft": {"backend": "bota"}}, "left.bota_config is required with backend 'bota'"),
    ({"safety": {"watchdog_s": 0}}, "safety.watchdog_s must be a positive number"),
    ({"geometry": {"track_m": "wide"}}, r"geometry.track_m: expected a finite number"),
    ({"lidar": {"port": "${NOPE}"}}, r"robot.yaml: lidar.port: environment variable NOPE"),
    ({"limits": {"u_max_mps": 50}}, r"limits.u_max_mps = 50 m/s is beyond the sanity bound "
                                    r"1.5 m/s; set 'unsafe: true'"),
    ({"safety": {"ft_stale_s": 100}}, r"safety.ft_stale_s = 100 s is beyond the sanity bound"),
    ({"limits": {"u_max_mps": 1e6}, "unsafe": "yes"}, r"unsafe: expected bool"),
    ({"drive": {"cia402": {"quick_stop_option_code": 0}}},
     r"drive.cia402: quick_stop_option_code must be 1..8 or null \(0 lets the wheels coast\)"),
    ({"drive": {"cia402": {"shutdown_option_code": 2}}}, "shutdown_option_code must be 0, 1"),
])
def test_bad_profiles_are_refused_naming_the_key(data, message):
    with pytest.raises(ConfigError, match=message):
        profile_from_dict(data, "robot.yaml:", env={})


def test_env_substitution():
    env = {"A": "12", "B": "x"}
    assert substitute_env({"p": "${A}", "q": "${B}/${A}", "r": "${C:-7.5}", "s": "${C:-}",
                           "t": ["${B}"], "u": 3}, env) == \
        {"p": 12, "q": "x/12", "r": 7.5, "s": "", "t": ["x"], "u": 3}
    with pytest.raises(ConfigError, match=r"f.yaml: a.b: environment variable C is not set"):
        substitute_env({"a": {"b": "${C}"}}, env, "f.yaml:")


def test_unknown_profile_name():
    with pytest.raises(ConfigError, match="no such robot profile file"):
        load_profile("nope")


@pytest.mark.parametrize("handle, raw, expected", [
    (HandleSensor(), ((1, 2, 3), (4, 5, 6)), ((1, 2, 3), (4, 5, 6))),  # identity
    # Mounted with push on -X and grip on +Z: push moves to fz, grip to fy, the rest in order.
    (HandleSensor(push_axis="fx", push_sign=-1, grip_axis="fz"),
     ((1, 2, 3), (4, 5, 6)), ((2, 3, -1), (4, 5, 6))),
    (HandleSensor(push_axis="tz", grip_axis="fy", grip_sign=-1),
     ((1, 2, 3), (4, 5, 6)), ((1, -2, 6), (3, 4, 5))),
])
def test_canonical_wrench_moves_push_to_fz_and_grip_to_fy(handle, raw, expected):
    w = canonical_wrench(Wrench(1.5, *raw), axis_permutation(handle))
    assert (w.stamp_s, w.force_n, w.torque_nm) == (1.5, *expected)


def test_emulation_uses_the_packaged_emulators():
    """`walker run --emulate` works from a wheel: the emulators are part of the package."""
    import walker

    package_dir = Path(walker.__file__).resolve().parent
    for module in (emulation.sensone, emulation.scip, emulation.roboclaw):
        assert module.__name__.startswith("walker.hardware.emulators.")
        assert Path(module.__file__).resolve().is_relative_to(package_dir / "hardware")


def test_runtime_imports_no_device_ui_or_physics_library():
    code = (
        "import sys\n"
        "import walker.runtime, walker.runtime.loop, walker.runtime.profile\n"
        "import walker.runtime.robot_io, walker.runtime.hardware_io\n"
        "import walker.runtime.emulation, walker.io.runlog\n"
        "bad = ('serial', 'can', 'canopen', 'bota_driver', 'rclpy', 'pybullet', 'rich',\n"
        "       'typer', 'rosbags', 'tests', 'emulators')\n"
        "print(sorted(m for m in bad if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=50, check=True)
    assert out.stdout.strip() == "[]"


def test_unsafe_true_allows_settings_beyond_the_sanity_bounds():
    profile = profile_from_dict({"unsafe": True, "limits": {"u_max_mps": 3.0},
                                 "safety": {"lidar_stale_s": 2.0}}, "robot.yaml:", env={})
    assert profile.limits.u_max_mps == 3.0 and profile.safety.lidar_stale_s == 2.0
