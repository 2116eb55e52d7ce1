"""Safety metrics of a simulated run, as small pure functions over the trace arrays.

Every `walker sim` run and every battery row reports them (CONTRACTS.md, `walker sim --json`).
They come in two time bases: the control trace (100 Hz, one entry per control tick after the
hands-off tare, so nothing before the tare counts) and the ground-truth clearance series (20 Hz,
the distance between the robot's body and the nearest wall, searched out to
`clearance_search_m`; farther walls give `inf`). A boolean sample stands for the time until
the next sample (the last one for one nominal period), so a time sum is the sum of the
periods of the samples where the condition holds.

The JSON keys:

- `collisions`: contacts with a wall (rising edges of contact, counted at 100 Hz).
- `min_clearance_m`: the smallest ground-truth clearance; when no wall ever came within the
  search radius it is the radius itself, with `min_clearance_beyond_search: true`, so the value
  is always a number and a lower bound (`clearance_search_m` is the radius: 1 m, or the
  scenario's `success.min_clearance_m` if that is larger).
- `near_misses`: episodes with clearance below `NEAR_MISS_M` (0.15 m): an episode starts when
  the clearance drops below it and ends when it is back at or above it; starts are counted
  (a run that starts below counts one). `near_miss_time_s`: the time below.
- `shield_interventions`: episodes (rising edges) of the motion shield intervening (any reason
  but `clear` and `off`); `shield_time_s`: the time it intervened; `shield_reasons`: seconds
  per reason, every reason but `clear`, only those that occurred.
- `blind_time_s`: time the controller counted its lidar as blind, from its first planning
  cycle on. Before that it has looked at no scan and calls itself blind by construction (it
  starts so, and does not plan while the hands are off, so this lasts from the tare to the
  grip); that is not the lidar failing and does not count.
- `state_switches`: changes of the controller state between consecutive control ticks, from
  the first planning cycle on (before it the record's state is a placeholder, not a decision,
  and its first "switch" would be counted in every run); `state_switches_per_min`: per minute
  of that part of the run (0 if it is empty).
- `override_time_s`: time the controller overrode a user who insists: the user's torque is at
  least `OVERRIDE_TORQUE_FRACTION` (0.8) of `user.max_torque_nm` (the scenario's user spec,
  whatever a script actually applies) and the yaw-rate command does not follow it, i.e.
  `omega_cmd * sign(tau_user) < OVERRIDE_COMMAND_FRACTION * |omega_d|` (0.5; omega_d is the
  admittance's desired yaw rate): the command turns the other way or much less than asked.
- `max_speed_near_obstacle_mps`: the largest |true speed| at the clearance samples below
  `NEAR_OBSTACLE_M` (0.5 m), 0.0 if there were none; `near_obstacle_time_s`: the time there.

People and deadlock (SPEC 15, `PeopleMetrics`), in every run's JSON:

- `people`: people in the scene (0 without).
- `person_collisions`: contacts between the robot and a person (rising edges per person,
  100 Hz); wall collisions do not include them.
- `min_person_clearance_m`: the smallest ground-truth distance between the robot's body and a
  person over the controlled part of the run (20 Hz), searched as for walls; beyond the search
  radius it is the radius, with `min_person_clearance_beyond_search: true`.
  `person_near_misses`: episodes below `NEAR_MISS_M`.
- `max_stuck_s`: the longest time the user pushed forward (at least `STUCK_PUSH_N`, 5 N) while
  the rollator stood (|v| below `STUCK_SPEED_MPS`, 0.05 m/s, and |omega| below
  `STUCK_TURN_RADPS`, 0.1 rad/s); `stuck_time_s`: all such time. Both count until the robot
  first reached the scenario's `success.exit` region (the whole run without one): beyond its
  goal a user who walks on into the far wall is not held up. A standstill against a wall the
  user pushes into is stuck too: the metric says how long, the scenario whether a way was
  free.

No value is ever NaN or infinite, so the JSON stays strict.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

NEAR_MISS_M = 0.15
NEAR_OBSTACLE_M = 0.5
CLEARANCE_SEARCH_M = 1.0
OVERRIDE_TORQUE_FRACTION = 0.8
OVERRIDE_COMMAND_FRACTION = 0.5
STUCK_PUSH_N = 5.0
STUCK_SPEED_MPS = 0.05
STUCK_TURN_RADPS = 0.1


def sample_periods(t: ArrayLike, period_s: float) -> NDArray[np.float64]:
    """The time each sample stands for: up to the next one, the last for one nominal period."""
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        return t
    return np.diff(t, append=t[-1] + period_s)


def time_where(t: ArrayLike, mask: ArrayLike, period_s: float) -> float:
    """Seconds during which `mask` holds, on sample times `t`."""
    mask = np.asarray(mask, dtype=bool)
    return float(sample_periods(t, period_s)[mask].sum()) if mask.any() else 0.0


def rising_edges(mask: ArrayLike) -> int:
    """Number of episodes of `mask`: False -> True transitions, a True first sample included."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return 0
    return int(m[0]) + int(np.count_nonzero(m[1:] & ~m[:-1]))


def episodes_below(values: ArrayLike, threshold: float) -> int:
    """Episodes of `values < threshold` (inf, "nothing within reach", is never below)."""
    return rising_edges(np.asarray(values, dtype=np.float64) < threshold)


def from_first(mask: ArrayLike) -> NDArray[np.bool_]:
    """True from the first True of `mask` on (everything before it False)."""
    return np.logical_or.accumulate(np.asarray(mask, dtype=bool))


def changes(labels: ArrayLike) -> int:
    """Number of changes between consecutive entries (state switches)."""
    a = np.asarray(labels)
    return int(np.count_nonzero(a[1:] != a[:-1])) if a.size > 1 else 0


def per_minute(count: float, duration_s: float) -> float:
    """A count as a rate per minute; 0 when there is no duration to divide by."""
    return 60.0 * count / duration_s if duration_s > 0 else 0.0


def overridden(user_torque_nm: ArrayLike, omega_cmd: ArrayLike, omega_d: ArrayLike,
               max_torque_nm: float) -> NDArray[np.bool_]:
    """Per sample: the user twists hard and the yaw command does not follow (module doc)."""
    tau = np.asarray(user_torque_nm, dtype=np.float64)
    w_cmd = np.asarray(omega_cmd, dtype=np.float64)
    w_d = np.asarray(omega_d, dtype=np.float64)
    # tau != 0: with a zero reference a user who applies nothing is not "insisting".
    insisting = (np.abs(tau) >= OVERRIDE_TORQUE_FRACTION * max_torque_nm) & (tau != 0)
    return insisting & (w_cmd * np.sign(tau) < OVERRIDE_COMMAND_FRACTION * np.abs(w_d))


def longest_time_where(t: ArrayLike, mask: ArrayLike, period_s: float) -> float:
    """Seconds of the longest unbroken run of samples where `mask` holds."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return 0.0
    dt = sample_periods(t, period_s)
    # Cumulative time, restarted after every False sample.
    total = np.cumsum(np.where(m, dt, 0.0))
    restart = np.maximum.accumulate(np.where(m, 0.0, total))
    return float((total - restart).max())


def stuck(user_force_n: ArrayLike, v_true: ArrayLike, omega_true: ArrayLike) -> NDArray[np.bool_]:
    """Per sample: the user pushes forward and the rollator neither rolls nor turns."""
    return ((np.asarray(user_force_n, dtype=np.float64) >= STUCK_PUSH_N)
            & (np.abs(np.asarray(v_true, dtype=np.float64)) < STUCK_SPEED_MPS)
            & (np.abs(np.asarray(omega_true, dtype=np.float64)) < STUCK_TURN_RADPS))


def max_where(values: ArrayLike, mask: ArrayLike, default: float = 0.0) -> float:
    """Largest of `values` where `mask` holds, `default` if it never does."""
    v = np.asarray(values, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    return float(v[m].max()) if m.any() else default


def time_by_label(t: ArrayLike, labels: ArrayLike, names: Sequence[str], period_s: float,
                  exclude: Sequence[str] = ()) -> dict[str, float]:
    """Seconds per label (labels are indices into `names`; others, e.g. -1, are skipped).

    Only labels that occurred and are not excluded appear, in the order of `names`.
    """
    lab = np.asarray(labels)
    out = {}
    for i, name in enumerate(names):
        if name not in exclude:
            seconds = time_where(t, lab == i, period_s)
            if seconds > 0:
                out[name] = seconds
    return out


def strict_clearance(min_clearance_m: float, search_m: float) -> tuple[float, bool]:
    """(value, beyond_search) for JSON: "nothing within the search radius" becomes the radius."""
    if math.isfinite(min_clearance_m):
        return float(min_clearance_m), False
    return float(search_m), True


@dataclass(frozen=True)
class SafetyMetrics:
    """The safety metrics of one run (module doc); `min_clearance_m` is `inf` when beyond."""

    collisions: int
    min_clearance_m: float
    clearance_search_m: float
    near_misses: int
    near_miss_time_s: float
    shield_interventions: int
    shield_time_s: float
    shield_reasons: dict[str, float] = field(default_factory=dict)
    blind_time_s: float = 0.0
    state_switches: int = 0
    state_switches_per_min: float = 0.0
    override_time_s: float = 0.0
    max_speed_near_obstacle_mps: float = 0.0
    near_obstacle_time_s: float = 0.0

    @property
    def min_clearance_beyond_search(self) -> bool:
        return not math.isfinite(self.min_clearance_m)

    def to_json(self) -> dict[str, Any]:
        clearance, beyond = strict_clearance(self.min_clearance_m, self.clearance_search_m)
        return {
            "collisions": self.collisions,
            "min_clearance_m": clearance,
            "min_clearance_beyond_search": beyond,
            "clearance_search_m": self.clearance_search_m,
            "near_misses": self.near_misses,
            "near_miss_time_s": self.near_miss_time_s,
            "shield_interventions": self.shield_interventions,
            "shield_time_s": self.shield_time_s,
            "shield_reasons": dict(self.shield_reasons),
            "blind_time_s": self.blind_time_s,
            "state_switches": self.state_switches,
            "state_switches_per_min": self.state_switches_per_min,
            "override_time_s": self.override_time_s,
            "max_speed_near_obstacle_mps": self.max_speed_near_obstacle_mps,
            "near_obstacle_time_s": self.near_obstacle_time_s,
        }


def safety_metrics(
    trace: dict[str, NDArray[np.float64]],
    clearance: dict[str, NDArray[np.float64]],
    *,
    collisions: int,
    max_torque_nm: float,
    shield_reasons: Sequence[str],
    control_period_s: float,
    clearance_period_s: float,
    clearance_search_m: float = CLEARANCE_SEARCH_M,
) -> SafetyMetrics:
    """All metrics of a run.

    Args:
        trace: control-tick arrays `t`, `state`, `shield` (1 when intervening),
            `shield_reason` (index into `shield_reasons`, -1 for none), `blind`, `planned`
            (1 when the controller processed a scan that tick), `user_torque`, `omega_cmd`,
            `omega_d`.
        clearance: the clearance series `t`, `clearance_m` (inf beyond the search radius),
            `v_true` (true speed at the same instants).
        collisions: contact episodes counted by the harness.
        max_torque_nm: the user's torque reference for the override rule.
        shield_reasons: the reason names, in the order the trace indexes them.
    """
    t = trace["t"]
    tc, c = clearance["t"], clearance["clearance_m"]
    near = c < NEAR_OBSTACLE_M
    planning = from_first(trace["planned"] > 0.5)
    switches = changes(trace["state"][planning])
    planning_s = time_where(t, planning, control_period_s)
    override = overridden(trace["user_torque"], trace["omega_cmd"], trace["omega_d"],
                          max_torque_nm)
    return SafetyMetrics(
        collisions=collisions,
        min_clearance_m=float(c.min()) if c.size else math.inf,
        clearance_search_m=clearance_search_m,
        near_misses=episodes_below(c, NEAR_MISS_M),
        near_miss_time_s=time_where(tc, c < NEAR_MISS_M, clearance_period_s),
        shield_interventions=rising_edges(trace["shield"] > 0.5),
        shield_time_s=time_where(t, trace["shield"] > 0.5, control_period_s),
        shield_reasons=time_by_label(t, trace["shield_reason"], shield_reasons,
                                     control_period_s, exclude=("clear",)),
        blind_time_s=time_where(t, (trace["blind"] > 0.5) & planning, control_period_s),
        state_switches=switches,
        state_switches_per_min=per_minute(switches, planning_s),
        override_time_s=time_where(t, override, control_period_s),
        max_speed_near_obstacle_mps=max_where(np.abs(clearance["v_true"]), near),
        near_obstacle_time_s=time_where(tc, near, clearance_period_s),
    )


@dataclass(frozen=True)
class PeopleMetrics:
    """People and deadlock metrics of one run (module doc); clearance `inf` when beyond."""

    people: int = 0
    person_collisions: int = 0
    min_person_clearance_m: float = math.inf
    clearance_search_m: float = CLEARANCE_SEARCH_M
    person_near_misses: int = 0
    max_stuck_s: float = 0.0
    stuck_time_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        clearance, beyond = strict_clearance(self.min_person_clearance_m, self.clearance_search_m)
        return {
            "people": self.people,
            "person_collisions": self.person_collisions,
            "min_person_clearance_m": clearance,
            "min_person_clearance_beyond_search": beyond,
            "person_near_misses": self.person_near_misses,
            "max_stuck_s": self.max_stuck_s,
            "stuck_time_s": self.stuck_time_s,
        }


def people_metrics(
    trace: dict[str, NDArray[np.float64]],
    person_clearance: dict[str, NDArray[np.float64]] | None,
    *,
    people: int,
    person_collisions: int,
    control_period_s: float,
    clearance_search_m: float = CLEARANCE_SEARCH_M,
    until_s: float | None = None,
) -> PeopleMetrics:
    """The people and deadlock metrics of a run.

    Args:
        trace: control-tick arrays `t`, `user_force`, `v_true`, `omega_true`.
        person_clearance: the person clearance series `t`, `clearance_m` (inf beyond the
            search radius), or None without people.
        people: how many people were in the scene.
        person_collisions: robot-person contact episodes.
        until_s: count the stuck time before this time only (the exit was reached then).
    """
    c = (np.empty(0) if person_clearance is None
         else np.asarray(person_clearance["clearance_m"], dtype=np.float64))
    mask = stuck(trace["user_force"], trace["v_true"], trace["omega_true"])
    if until_s is not None:
        mask &= trace["t"] < until_s
    return PeopleMetrics(
        people=people,
        person_collisions=person_collisions,
        min_person_clearance_m=float(c.min()) if c.size else math.inf,
        clearance_search_m=clearance_search_m,
        person_near_misses=episodes_below(c, NEAR_MISS_M),
        max_stuck_s=longest_time_where(trace["t"], mask, control_period_s),
        stuck_time_s=time_where(trace["t"], mask, control_period_s),
    )
