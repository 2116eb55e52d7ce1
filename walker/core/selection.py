"""States S1-S4, cluster selection and voting with tracking (SPEC 8, thesis 4.5, T-24, T-38).

`classify` turns the clusters of all levels into a state and, outside Observing, the chosen
cluster. `ClusterVoter` holds the memory of one Observing episode: it re-identifies clusters
between planning cycles by angle (compensating the robot's own rotation), casts one vote per
level per planning cycle for the cluster nearest the human's intention phi_h, and decides by
the SPEC 8 stop rule (a leader with `min_votes` and `lead_ratio` times its runner-up, or the
timeout).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from walker.core.config import VotingConfig
from walker.core.record import Cluster, State

_TIE = 1e-9


def closest_cluster(clusters: list[Cluster] | tuple[Cluster, ...], phi: float) -> Cluster | None:
    """Cluster whose phi_C is nearest `phi`; ties go to the farther level (more look-ahead)."""
    if not clusters:
        return None
    return min(clusters, key=lambda c: (round(abs(c.phi_rad - phi) / _TIE), -c.level_radius_m))


def classify(
    groups: tuple[tuple[Cluster, ...], ...], phi_h: float, phi_assist_rad: float
) -> tuple[State, Cluster | None]:
    """State from the cluster groups, and the chosen cluster outside Observing (SPEC 8 table).

    Returns:
        (state, chosen): chosen is None in Observing (the voter chooses) and in Idle.
    """
    if any(len(g) > 1 for g in groups):
        return "observing", None
    candidates = [c for g in groups for c in g]
    chosen = closest_cluster(candidates, phi_h)
    if chosen is None:
        return "idle", None
    if abs(chosen.phi_rad) <= phi_assist_rad:
        return "normal", chosen
    return "assistive", chosen


def vote_value(phi_c: float, a: float, b: float) -> float:
    """T-24 vote of a cluster at angle phi_C: 1 below a, 3 from b, linear in between."""
    x = abs(phi_c)
    if x < a:
        return 1.0
    if x < b:
        return 1.0 + 2.0 * (x - a) / (b - a)
    return 3.0


@dataclass(frozen=True)
class VoteOutcome:
    """Result of one voting update.

    Attributes:
        groups: the clusters of each level with their track ids and votes.
        selected: decided cluster, else the vote leader, else the one nearest the heading.
        decided: True once the stop rule fired in this episode.
        decision_time_s: seconds from the start of the episode to the decision.
    """

    groups: tuple[tuple[Cluster, ...], ...]
    selected: Cluster | None
    decided: bool
    decision_time_s: float | None


class ClusterVoter:
    """Voting memory of one Observing episode (SPEC 8).

    Resolutions where SPEC 8 leaves room:

    * Tracks outlive a short disappearance: a cluster that drops below W_span for a few scans
      (a flickering opening at the edge of the lidar's view) keeps its votes for
      `track_hold_cycles` planning cycles and takes them back when it reappears within the
      angle tolerance. A held track is not selectable while unseen.
    * Only a group with more than one cluster votes (`vote_single_cluster_groups` = False):
      a single opening offers no choice, and letting it collect votes would let it win against
      the level that does see the alternatives.
    * The stop rule compares the leader with the runner-up over all groups (visible and held
      tracks), so a group cannot decide by outvoting only itself.
    """

    def __init__(self, config: VotingConfig, phi_max_rad: float) -> None:
        self._cfg = config
        self._a = config.a_frac * phi_max_rad
        self._b = config.b_frac * phi_max_rad
        self.reset()

    def reset(self) -> None:
        """Forget all tracks and votes (leaving Observing)."""
        self._held: dict[int, list[tuple[Cluster, int]]] = {}
        self._next_id = 0
        self._start_s: float | None = None
        self._decided_id: int | None = None
        self._decision_time: float | None = None

    @property
    def active(self) -> bool:
        return self._start_s is not None

    def _track(
        self, groups: tuple[tuple[Cluster, ...], ...], turned_rad: float
    ) -> list[list[Cluster]]:
        """Give each new cluster the id and votes of the track it continues (nearest by angle)."""
        tol = self._cfg.track_tolerance_rad
        tracked: list[list[Cluster]] = []
        for level, group in enumerate(groups):
            old = self._held.get(level, [])
            # The robot turned by `turned_rad` since the last cycle: clusters appear rotated back.
            pairs = sorted(
                (abs(c.phi_rad - (t.phi_rad - turned_rad)), i, j)
                for i, c in enumerate(group) for j, (t, _) in enumerate(old)
            )
            taken_new: dict[int, Cluster] = {}
            taken_old: set[int] = set()
            for dist, i, j in pairs:
                if dist > tol or i in taken_new or j in taken_old:
                    continue
                taken_new[i] = old[j][0]
                taken_old.add(j)
            out = []
            for i, c in enumerate(group):
                if i in taken_new:
                    t = taken_new[i]
                    out.append(dataclasses.replace(c, track_id=t.track_id, votes=t.votes))
                else:
                    out.append(dataclasses.replace(c, track_id=self._next_id, votes=0.0))
                    self._next_id += 1
            # Unseen tracks are kept (rotated with the robot) until they miss too many cycles.
            kept = [
                (dataclasses.replace(t, phi_rad=t.phi_rad - turned_rad), missed + 1)
                for j, (t, missed) in enumerate(old)
                if j not in taken_old and missed + 1 <= self._cfg.track_hold_cycles
            ]
            self._held[level] = kept
            tracked.append(out)
        return tracked

    def update(
        self,
        groups: tuple[tuple[Cluster, ...], ...],
        phi_h: float,
        now_s: float,
        turned_rad: float = 0.0,
        vote: bool = True,
    ) -> VoteOutcome:
        """One planning cycle in Observing.

        Args:
            groups: clusters per level from this cycle.
            phi_h: human intention angle (T-23), rad.
            now_s: time of the cycle, s.
            turned_rad: robot rotation since the previous cycle (odometry), rad.
            vote: False to track without voting (phi_h below the vote threshold).
        """
        if self._start_s is None:
            self._start_s = now_s
        tracked = self._track(groups, turned_rad)
        if vote and self._decided_id is None:
            min_clusters = 1 if self._cfg.vote_single_cluster_groups else 2
            for group in tracked:
                if len(group) < min_clusters:
                    continue
                i = min(range(len(group)), key=lambda k: abs(group[k].phi_rad - phi_h))
                c = group[i]
                group[i] = dataclasses.replace(
                    c, votes=c.votes + vote_value(c.phi_rad, self._a, self._b)
                )
        for level, group in enumerate(tracked):
            self._held[level] = [(c, 0) for c in group] + self._held.get(level, [])
        if self._decided_id is None:
            self._decide(tracked, phi_h, now_s)
        return VoteOutcome(
            groups=tuple(tuple(g) for g in tracked),
            selected=self._select(tracked, phi_h),
            decided=self._decided_id is not None,
            decision_time_s=self._decision_time,
        )

    def _all_votes(self) -> list[tuple[int, float]]:
        return [(c.track_id, c.votes) for tracks in self._held.values() for c, _ in tracks]

    @staticmethod
    def _leaders(tracked: list[list[Cluster]]) -> list[Cluster]:
        """The visible cluster with the most votes in each group that has votes."""
        return [max(g, key=lambda c: c.votes) for g in tracked if g and max(c.votes for c in g) > 0]

    def _decide(self, tracked: list[list[Cluster]], phi_h: float, now_s: float) -> None:
        cfg = self._cfg
        leaders = self._leaders(tracked)
        every = self._all_votes()
        qualified = []
        for c in leaders:
            runner = max((v for tid, v in every if tid != c.track_id), default=0.0)
            if c.votes >= cfg.min_votes and c.votes >= cfg.lead_ratio * runner:
                qualified.append(c)
        winner = closest_cluster(qualified, phi_h)
        assert self._start_s is not None
        if winner is None and now_s - self._start_s >= cfg.timeout_s:
            winner = closest_cluster(leaders, phi_h) or self._provisional(tracked)
        if winner is not None:
            self._decided_id = winner.track_id
            self._decision_time = now_s - self._start_s

    @staticmethod
    def _provisional(tracked: list[list[Cluster]]) -> Cluster | None:
        return closest_cluster([c for g in tracked for c in g], 0.0)

    def _select(self, tracked: list[list[Cluster]], phi_h: float) -> Cluster | None:
        every = [c for g in tracked for c in g]
        if self._decided_id is not None:
            for c in every:
                if c.track_id == self._decided_id:
                    return c
            # The decided opening left the view: follow what is nearest the intention.
            return closest_cluster(every, phi_h)
        leaders = self._leaders(tracked)
        if leaders:
            best = max(c.votes for c in leaders)
            return closest_cluster([c for c in leaders if c.votes == best], phi_h)
        return self._provisional(tracked)


def branch_of(phi_rad: float, straight_band_rad: float) -> str:
    """Name of the direction of a cluster: `left`, `right` or `straight`."""
    if phi_rad > straight_band_rad:
        return "left"
    if phi_rad < -straight_band_rad:
        return "right"
    return "straight"


__all__ = ["classify", "closest_cluster", "vote_value", "ClusterVoter", "VoteOutcome", "branch_of"]
