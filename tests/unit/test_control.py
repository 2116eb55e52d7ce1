"""Pluggable controllers (SPEC 16): loading, the safety wrapper, and the baselines."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from walker.control.baselines import PureAdmittance
from walker.control.dwa import DwaConfig, DynamicWindow, arc_poses
from walker.control.loading import controller_class, controller_name, make_controller
from walker.control.shielded import Shielded
from walker.core.config import WalkerConfig
from walker.core.controller import Controller
from walker.core.messages import Command, LaserScan, Odometry, Pose2D
from walker.errors import ConfigError, InputError


@dataclass
class Fixed:
    """A plugged controller that always commands the same, whatever it sees."""

    u: float = 1.0
    w: float = 0.0

    @dataclass(frozen=True)
    class Rec:
        command: Command
        state: str = "normal"

    def step(self, left, right, scan, odometry, dt):
        return self.Rec(Command(self.u, self.w))


def test_builtin_names_load_their_classes():
    assert controller_class("iwalk") is Controller
    assert controller_class("admittance") is PureAdmittance
    assert controller_class("dwa") is DynamicWindow
    assert controller_class("walker.control.dwa:DynamicWindow") is DynamicWindow
    assert controller_name("walker.control.dwa:DynamicWindow") == "DynamicWindow"
    assert controller_name("dwa") == "dwa"


@pytest.mark.parametrize(("spec", "says"), [
    ("nocolon", "package.module:Class"),
    ("no_such_pkg.mod:Cls", "cannot import module 'no_such_pkg.mod'"),
    ("walker.core.messages:Nope", "has no 'Nope'"),
    ("walker.core.messages:Command", "has no step("),
    ("walker.core.config:WALKER", "has no 'WALKER'"),
    ("walker.core.record:STATES", "not a class"),
])
def test_bad_specs_say_what_is_wrong(spec, says):
    with pytest.raises(ConfigError) as err:
        controller_class(spec)
    assert says in str(err.value) and repr(spec) in str(err.value)


def test_iwalk_runs_bare_and_others_behind_the_shield():
    cfg = WalkerConfig()
    assert type(make_controller("iwalk", cfg)) is Controller
    wrapped = make_controller("admittance", cfg)
    assert isinstance(wrapped, Shielded) and isinstance(wrapped.inner, PureAdmittance)


def _shielded(driver, occ_map, inner):
    cfg = WalkerConfig()
    return driver(occ_map, Pose2D(0.0, 0.0, 0.0), cfg,
                  controller=Shielded(inner, cfg, name="fixed"))


def test_a_plugged_controller_cannot_drive_into_a_wall(driver, make_box_map):
    # Wall face 0.4 m ahead of the lidar, i.e. 0.8 m ahead of the axle; the plugged controller
    # asks for full speed straight at it.
    d = _shielded(driver, make_box_map([(0.8, -5.0, 1.0, 5.0)]), Fixed(1.0, 0.0))
    d.grip()
    recs = d.push(20.0, seconds=1.0)
    assert all(r.mode == "external" for r in recs[5:])
    assert all(r.requested == Command(1.0, 0.0) for r in recs[5:])
    assert recs[-1].shield.intervened and recs[-1].command.u_mps == 0.0


def test_in_open_space_the_plugged_command_passes_after_the_limits(driver, make_box_map):
    d = _shielded(driver, make_box_map([]), Fixed(0.5, 0.2))
    d.grip()
    recs = d.push(20.0, seconds=2.0)
    # The limiter ramps up at accel_max (1.5 m/s^2), so 0.5 m/s is reached within 0.4 s.
    assert recs[-1].command == Command(0.5, 0.2) and recs[-1].shield.reason == "clear"
    ramp = [r.command.u_mps for r in recs[:10]]
    assert all(b - a <= 1.5 * 0.01 + 1e-12 for a, b in zip(ramp, ramp[1:], strict=False))


def test_hands_off_zeroes_a_plugged_command(driver, make_box_map):
    d = _shielded(driver, make_box_map([]), Fixed(0.5, 0.0))
    rec = d.step(grip=False)
    assert rec.mode == "hands_off" and rec.command == Command(0.0, 0.0)


def test_bad_plugged_output_is_named():
    cfg = WalkerConfig()
    rest = Odometry(0.0)

    class NoCommand:
        def step(self, *a):
            return (0.5, 0.0)

    class NotFinite:
        def step(self, *a):
            return Fixed.Rec(Command(math.nan, 0.0))

    from walker.core.messages import Wrench
    w = Wrench(0.0)
    with pytest.raises(ConfigError, match="returned tuple"):
        Shielded(NoCommand(), cfg, name="x").step(w, w, None, rest, 0.01)
    with pytest.raises(InputError, match="not finite"):
        Shielded(NotFinite(), cfg, name="x").step(w, w, None, rest, 0.01)


def test_pure_admittance_is_the_identified_admittance(driver, make_box_map):
    cfg = WalkerConfig()
    d = driver(make_box_map([]), Pose2D(0.0, 0.0, 0.0), cfg,
               controller=Shielded(PureAdmittance(cfg), cfg))
    d.grip()
    rec = d.push(20.0, seconds=0.01)[-1]
    # One ZOH step from rest under 20 N: 20/b (1 - exp(-b dt / m)) with the identified m, b.
    a = cfg.admittance
    b, m = a.linear_damping_ns_per_m, a.mass_kg
    assert rec.u_d == pytest.approx(20 / b * (1 - math.exp(-b * 0.01 / m)), rel=1e-9)


def test_arc_poses_are_exact_arcs():
    x, y, yaw = arc_poses(np.array([1.0]), np.array([0.0, 0.5]), np.array([1.0, math.pi]))
    assert (x[0, 0, 0], y[0, 0, 0], yaw[0, 0, 0]) == pytest.approx((1.0, 0.0, 0.0))  # straight
    # v = 1, w = 0.5: radius 2; after pi s the heading has turned pi/2: at (2, 2).
    assert (x[0, 1, 1], y[0, 1, 1], yaw[0, 1, 1]) == pytest.approx((2.0, 2.0, math.pi / 2))


def _scan_with_wall_ahead(distance_m: float, n: int = 1081) -> LaserScan:
    """A lidar 270 deg scan seeing a wall perpendicular to its axis at `distance_m`."""
    angles = np.linspace(-3 * math.pi / 4, 3 * math.pi / 4, n)
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(angles) > 0.05, distance_m / np.cos(angles), np.inf)
    r = np.where(r > 20.0, np.inf, r)
    return LaserScan(0.0, float(angles[0]), float(angles[1] - angles[0]), 0.05, 20.0, r)


def test_dwa_follows_the_user_in_open_space():
    dwa = DynamicWindow(WalkerConfig())
    empty = LaserScan(0.0, -2.356, 2 * 2.356 / 1080, 0.05, 20.0, np.full(1081, np.inf))
    dwa.update_scan(empty)
    cmd = dwa.choose(0.45, 0.3, 0.4, 0.3)
    assert cmd.u_mps == pytest.approx(0.45)  # between two grid speeds, as fast as asked
    assert cmd.omega_radps == pytest.approx(0.3)  # a grid turn rate


def test_dwa_refuses_arcs_into_a_wall_and_slows_or_turns():
    cfg = WalkerConfig()
    dwa = DynamicWindow(cfg, DwaConfig())
    # The wall is 0.5 m ahead of the lidar: every straight arc of 1.5 s at >= 0.1 m/s hits it.
    dwa.update_scan(_scan_with_wall_ahead(0.5))
    straight = int(np.argmin(np.abs(dwa.turn_rates)))
    assert not dwa._admissible[1:, straight].any()
    cmd = dwa.choose(0.8, 0.0, 0.5, 0.0)
    assert cmd.u_mps == 0.0 or abs(cmd.omega_radps) > 0.0
