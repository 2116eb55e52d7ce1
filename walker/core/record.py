"""What the controller decided in one step (SPEC 1): the facade's complete, plain record.

A table, a log or a plot reads these fields; none of them recomputes anything. All angles are
radians in the robot frame (x forward, y left), speeds m/s and rad/s, forces N, torques N·m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from walker.core.messages import Command

if TYPE_CHECKING:
    from walker.core.shield import ShieldResult

State = Literal["normal", "observing", "assistive", "idle"]
STATES: tuple[State, ...] = ("normal", "observing", "assistive", "idle")

Mode = Literal["planner", "free", "backward", "hands_off", "blind", "external"]
"""How the command was made: `planner` (SPEC 8-9 on a scan), `free` (no scan yet: admittance,
with no forward motion until a scan arrives), `backward` (u_d < 0: human controls omega, speed
limited), `hands_off` (zero), `blind` (the lidar is blind, SPEC 12.2: no forward motion),
`external` (a plugged controller's command, SPEC 16, after the same shield and limits)."""


@dataclass(frozen=True)
class Cluster:
    """A cluster of free paths at one level (SPEC 6, T-22).

    Attributes:
        level_radius_m: R of the level it belongs to.
        phi_rad: cluster angle phi_C = (phi_l + phi_k) / 2.
        span_m: W = 2 R sin((phi_k - phi_l) / 2).
        kappa: curvature of the cluster path (T-20 at phi_C), 1/m.
        kappa_min, kappa_max: curvatures of its lowest- and highest-angle boundary paths.
        first_index, last_index: path indices P_l and P_k in the level's bundle.
        track_id: identity kept between planning cycles (SPEC 8 tracking); -1 if untracked.
        votes: votes collected in the current Observing episode.
    """

    level_radius_m: float
    phi_rad: float
    span_m: float
    kappa: float
    kappa_min: float
    kappa_max: float
    first_index: int
    last_index: int
    track_id: int = -1
    votes: float = 0.0


@dataclass(frozen=True)
class LevelResult:
    """One level's planning result (SPEC 5-6).

    Attributes:
        radius_m: level radius R.
        phis_rad: angle of every path, shape (n_paths,).
        reach_m: arc length each path runs before its first collision, shape (n_paths,);
            equal to the path's full length when free.
        free: whether each path reaches the circle, shape (n_paths,), bool.
        clusters: accepted clusters (span above W_span), lowest angle first.
    """

    radius_m: float
    phis_rad: NDArray[np.float64] = field(repr=False)
    reach_m: NDArray[np.float64] = field(repr=False)
    free: NDArray[np.bool_] = field(repr=False)
    clusters: tuple[Cluster, ...] = ()

    @property
    def n_paths(self) -> int:
        return int(self.phis_rad.size)

    @property
    def n_free(self) -> int:
        return int(np.count_nonzero(self.free))


@dataclass(frozen=True)
class WrenchInputs:
    """Processed handle inputs (SPEC 2).

    Attributes:
        push_left_n, push_right_n: bias-corrected push force per handle, before the deadband.
        force_n, torque_nm: F_h and tau_h after the deadband.
        hands_on_left, hands_on_right: grip detection per handle.
        hands_on: the combined rule ("both" or "either").
        force_in_deadband, torque_in_deadband: True when the input was zeroed by the deadband.
    """

    push_left_n: float
    push_right_n: float
    force_n: float
    torque_nm: float
    hands_on_left: bool
    hands_on_right: bool
    hands_on: bool
    force_in_deadband: bool
    torque_in_deadband: bool


@dataclass(frozen=True)
class ControllerRecord:
    """Everything the controller decided in one step.

    Attributes:
        stamp_s: time of the step (from the odometry stamp).
        state: S1..S4 as `normal`, `observing`, `assistive`, `idle` (last planned state).
        mode: how the command was produced (see `Mode`).
        planned: True when this step processed a new scan.
        inputs: processed wrench inputs.
        u_d, omega_d: admittance (desired) velocities after this step.
        phi_h: human intention angle K_max * omega_d (T-23).
        levels: per-level results of the latest planning cycle.
        selected: the chosen (or provisional) cluster, or None.
        decided: True once voting has selected a cluster in this Observing episode.
        decision_time_s: seconds from entering Observing to the decision, if decided.
        alpha, beta: T-26/T-27 and T-30 weights used for the command (0 when not in S1).
        phi_shared, kappa_shared: T-25 shared angle and its curvature.
        damping_ns_per_m: linear damping set for the next admittance step (T-37, ramped as
            SPEC 13 says).
        command: the velocity command after the shield and the base limits.
        requested: the SPEC 9 command before the shield.
        shield: what the motion shield did (SPEC 12): reason, speed limit, distance to
            contact, clearance; None only in records built by hand.
        raw_state: the planner's own state this cycle, before the SPEC 13 hysteresis.
        blind: the lidar counted as blind (SPEC 12.2).
        tight: the tight-space level of the latest planning cycle, when it was consulted
            (SPEC 6.1: only when the levels saw no cluster); None otherwise.
        narrow: the robot follows a tight-space cluster (SPEC 6.1), at the tight speed cap.
    """

    stamp_s: float
    state: State
    mode: Mode
    planned: bool
    inputs: WrenchInputs
    u_d: float
    omega_d: float
    phi_h: float
    levels: tuple[LevelResult, ...]
    selected: Cluster | None
    decided: bool
    decision_time_s: float | None
    alpha: float
    beta: float
    phi_shared: float
    kappa_shared: float
    damping_ns_per_m: float
    command: Command
    requested: Command | None = None
    shield: ShieldResult | None = None
    raw_state: State = "normal"
    blind: bool = False
    tight: LevelResult | None = None
    narrow: bool = False

    @property
    def clusters(self) -> tuple[Cluster, ...]:
        """All clusters of all levels, near level first."""
        return tuple(c for level in self.levels for c in level.clusters)
