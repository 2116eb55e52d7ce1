"""The simulated user: who holds the handles and how they push (SPEC 10 experiments).

A user produces, at every control tick, the force each hand applies to its handle in the robot
frame: a push along +x (what the F/T sensor reads on Z), a downward grip load (sensor Y, the
hands-on signal), and the small disturbances of a real walker (tremor, gait ripple), all from a
seeded `numpy.random.Generator` so the same seed gives the same trace.

Two behaviours:

* `ScriptedUser`: open-loop total force and torque segments ("push 15 N with no torque",
  torque pulses), as the thesis experiments were run.
* `IntentUser`: a closed-loop walker with an intent: a target speed and a list of waypoints
  (a goal, or the branch to take). It feeds forward the push that the admittance needs for the
  target speed, corrects the speed error it feels, and turns by pushing one handle harder in
  proportion to the heading error to the next waypoint (it sees the world; the controller does
  not).

Total force F and torque tau become per-hand pushes by inverting T-5/T-6:
F_R - F_L = tau / d, F_L + F_R = F.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from walker.sim.scenario import ForceSegment, UserSpec


@dataclass(frozen=True)
class HandForces:
    """Forces of both hands on their handles, robot frame (x forward, y left, z up), N."""

    left: tuple[float, float, float]
    right: tuple[float, float, float]
    force_n: float
    torque_nm: float
    hands_on: bool


def split_handles(force_n: float, torque_nm: float, handle_offset_m: float) -> tuple[float, float]:
    """Per-hand push (F_L, F_R) for a total force and torque (inverse of T-5/T-6)."""
    diff = torque_nm / handle_offset_m
    return 0.5 * (force_n - diff), 0.5 * (force_n + diff)


def segment_value(segments: tuple[ForceSegment, ...], t_s: float) -> tuple[float, float]:
    """Total (force N, torque N·m) of a script at time t.

    Each segment acts on [start_s, end_s] with linear ramps of `ramp_s` inside both ends (a
    person does not apply a step); overlapping segments add.
    """
    force = torque = 0.0
    for seg in segments:
        if not (seg.start_s <= t_s <= seg.end_s):
            continue
        w = 1.0
        if seg.ramp_s > 0:
            w = min(1.0, (t_s - seg.start_s) / seg.ramp_s, (seg.end_s - t_s) / seg.ramp_s)
        force += w * seg.force_n
        torque += w * seg.torque_nm
    return force, torque


class SimUser:
    """Common part of both behaviours: grip, disturbances, hands on/off, force to hands.

    Args:
        spec: the user's description from the scenario.
        handle_offset_m: d of T-6.
        rng: generator for tremor phase and gait ripple (seeded by the run).
    """

    def __init__(self, spec: UserSpec, handle_offset_m: float, rng: np.random.Generator) -> None:
        self.spec = spec
        self.d = handle_offset_m
        self._tremor_phase = tuple(float(v) for v in rng.uniform(0, 2 * math.pi, size=2))
        self._gait_phase = rng.uniform(0, 2 * math.pi)
        self._rng = rng

    def hands_on(self, t_s: float) -> bool:
        s = self.spec
        return t_s >= s.grip_at_s and (s.release_at_s is None or t_s < s.release_at_s)

    def intent(
        self, t_s: float, pose: tuple[float, float, float], speed_mps: float
    ) -> tuple[float, float]:
        """Total (force, torque) the user wants to apply; overridden by the behaviours."""
        raise NotImplementedError

    def forces(self, t_s: float, pose: tuple[float, float, float], speed_mps: float) -> HandForces:
        """Hand forces at time t for the robot's true pose (x, y, yaw) and speed."""
        if not self.hands_on(t_s):
            return HandForces((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, False)
        s = self.spec
        force, torque = (0.0, 0.0)
        if t_s >= s.grip_at_s + s.hold_s:
            force, torque = self.intent(t_s - s.grip_at_s - s.hold_s, pose, speed_mps)
        f_l, f_r = split_handles(force, torque, self.d)
        gait = s.gait_ripple_n * math.sin(2 * math.pi * s.gait_hz * t_s + self._gait_phase)
        # Scalar math, not numpy: this runs at the physics rate, and numpy's call overhead on
        # two elements is most of the user's cost (math.sin gives the same values).
        arg = 2 * math.pi * s.tremor_hz * t_s
        pushing = abs(force) > 0.5
        f_l += s.tremor_n * math.sin(arg + self._tremor_phase[0]) + (0.5 * gait if pushing else 0.0)
        f_r += s.tremor_n * math.sin(arg + self._tremor_phase[1]) + (0.5 * gait if pushing else 0.0)
        grip = -s.grip_n  # pressing down on the grip (robot -z)
        return HandForces((f_l, 0.0, grip), (f_r, 0.0, grip), force, torque, True)


class ScriptedUser(SimUser):
    """Open-loop force/torque script (thesis experiments)."""

    def intent(self, t_s, pose, speed_mps):
        force, torque = segment_value(self.spec.script, t_s)
        return force - self.spec.speed_hold_gain_ns_per_m * speed_mps, torque


class IntentUser(SimUser):
    """A walker who wants to go somewhere at a speed, steering by handle force difference."""

    def __init__(self, spec: UserSpec, handle_offset_m: float, rng: np.random.Generator) -> None:
        super().__init__(spec, handle_offset_m, rng)
        self._waypoint = 0

    @property
    def waypoint_index(self) -> int:
        return self._waypoint

    def intent(self, t_s, pose, speed_mps):
        s = self.spec
        x, y, yaw = pose
        while self._waypoint < len(s.waypoints) - 1:
            wx, wy = s.waypoints[self._waypoint]
            if math.hypot(wx - x, wy - y) > s.waypoint_radius_m:
                break
            self._waypoint += 1
        heading_error = 0.0
        if s.waypoints:
            wx, wy = s.waypoints[self._waypoint]
            heading_error = math.atan2(wy - y, wx - x) - yaw
            heading_error = (heading_error + math.pi) % (2 * math.pi) - math.pi
        ramp = min(1.0, t_s / s.ramp_s) if s.ramp_s > 0 else 1.0
        target = s.speed_mps * ramp
        force = s.feedforward_ns_per_m * target + s.speed_gain_ns_per_m * (target - speed_mps)
        torque = s.heading_gain_nm_per_rad * heading_error if t_s >= s.turn_after_s else 0.0
        force = max(-s.max_force_n, min(s.max_force_n, force))
        torque = max(-s.max_torque_nm, min(s.max_torque_nm, torque))
        return force, torque


def make_user(spec: UserSpec, handle_offset_m: float, rng: np.random.Generator) -> SimUser:
    """The behaviour a scenario asks for."""
    if spec.kind == "script":
        return ScriptedUser(spec, handle_offset_m, rng)
    return IntentUser(spec, handle_offset_m, rng)
