"""SPEC 8: states, T-24 votes, the stop rule and tracking between cycles."""

from __future__ import annotations

import pytest

from walker.core.config import VotingConfig
from walker.core.record import Cluster
from walker.core.selection import ClusterVoter, branch_of, classify, vote_value

PHI_MAX = 1.2
A, B = 0.12, 0.96  # a = 0.1 phi_max, b = 0.8 phi_max


def cl(phi, radius=4.0, span=2.0):
    return Cluster(radius, phi, span, 0.0, -0.1, 0.1, 0, 1)


def test_t24_vote_branches_and_continuity():
    assert vote_value(0.05, A, B) == 1.0
    assert vote_value(-0.05, A, B) == 1.0
    assert vote_value(A, A, B) == pytest.approx(1.0)  # continuous at a
    # middle: 1 + 2 (0.54 - 0.12) / 0.84 = 2.0
    assert vote_value(0.54, A, B) == pytest.approx(2.0)
    assert vote_value(-0.54, A, B) == pytest.approx(2.0)
    assert vote_value(B - 1e-12, A, B) == pytest.approx(3.0)  # continuous at b
    assert vote_value(B, A, B) == 3.0
    assert vote_value(1.1, A, B) == 3.0


def test_states_table():
    phi_assist = 0.1 * PHI_MAX
    assert classify(((), ()), 0.0, phi_assist) == ("idle", None)
    state, chosen = classify(((cl(0.05, 2.0),), (cl(0.0),)), 0.0, phi_assist)
    assert state == "normal" and chosen.level_radius_m == 4.0  # tie -> far level
    state, chosen = classify(((cl(0.3, 2.0),), (cl(0.5),)), 0.0, phi_assist)
    assert state == "assistive" and chosen.phi_rad == 0.3  # nearest to phi_h = 0
    state, chosen = classify(((cl(0.3, 2.0),), (cl(0.5),)), 0.6, phi_assist)
    assert state == "assistive" and chosen.phi_rad == 0.5  # nearest to phi_h = 0.6
    assert classify(((cl(0.0, 2.0),), (cl(-0.8), cl(0.8))), 0.0, phi_assist)[0] == "observing"


def groups():
    return ((cl(0.0, 2.0),), (cl(-0.9), cl(0.9)))


def test_no_torque_no_vote_and_provisional_is_heading():
    v = ClusterVoter(VotingConfig(), PHI_MAX)
    out = v.update(groups(), 0.0, 0.0, vote=False)
    assert not out.decided
    assert out.selected.phi_rad == 0.0  # closest to the heading
    assert all(c.votes == 0 for g in out.groups for c in g)


def test_positive_torque_selects_left_after_min_votes():
    v = ClusterVoter(VotingConfig(), PHI_MAX)
    t, out = 0.0, None
    for k in range(10):  # noqa: B007 - k is read after the loop
        out = v.update(groups(), 0.6, t)
        t += 0.025
        if out.decided:
            break
    # Left far cluster at 0.9 rad gets 1 + 2 (0.9 - 0.12) / 0.84 = 2.857 votes per cycle:
    # 4 cycles give 11.4 >= 10 with no runner-up in its level -> decided on the 4th cycle.
    assert out.decided and k == 3
    assert out.selected.phi_rad == 0.9
    assert out.decision_time_s == pytest.approx(0.075)
    assert branch_of(out.selected.phi_rad, 0.2) == "left"


def test_negative_torque_selects_right():
    v = ClusterVoter(VotingConfig(), PHI_MAX)
    for k in range(20):
        out = v.update(groups(), -0.6, 0.025 * k)
        if out.decided:
            break
    assert out.selected.phi_rad == -0.9 and branch_of(out.selected.phi_rad, 0.2) == "right"


def test_lead_ratio_blocks_a_close_race():
    v = ClusterVoter(VotingConfig(min_votes=10, lead_ratio=1.5, timeout_s=100), PHI_MAX)
    g = ((), (cl(-0.9), cl(0.9)))
    # Alternate intentions: both clusters gain the same votes, nobody leads by 1.5x.
    for k in range(20):
        out = v.update(g, 0.6 if k % 2 else -0.6, 0.025 * k)
    assert not out.decided
    votes = sorted(c.votes for c in out.groups[1])
    assert votes[0] == pytest.approx(votes[1])


def test_timeout_selects_the_leader():
    v = ClusterVoter(VotingConfig(min_votes=1000, timeout_s=1.0), PHI_MAX)
    v.update(((), (cl(-0.9), cl(0.9))), 0.6, 0.0)
    out = v.update(((), (cl(-0.9), cl(0.9))), 0.6, 0.5)
    assert not out.decided
    out = v.update(((), (cl(-0.9), cl(0.9))), 0.0, 1.0, vote=False)
    assert out.decided and out.selected.phi_rad == 0.9 and out.decision_time_s == 1.0


def test_tracking_keeps_votes_while_the_robot_turns():
    v = ClusterVoter(VotingConfig(), PHI_MAX)
    v.update(((), (cl(-0.9), cl(0.9))), 0.6, 0.0)
    # Robot turned left by 0.1 rad: both clusters appear 0.1 rad further right.
    out = v.update(((), (cl(-1.0), cl(0.8))), 0.0, 0.025, turned_rad=0.1, vote=False)
    left = [c for c in out.groups[1] if c.phi_rad == 0.8][0]
    assert left.votes == pytest.approx(vote_value(0.9, A, B))
    # A jump beyond the tolerance makes a new cluster without votes.
    out = v.update(((), (cl(-1.0), cl(0.3))), 0.0, 0.05, vote=False)
    assert [c.votes for c in out.groups[1] if c.phi_rad == 0.3] == [0.0]


def test_reset_forgets():
    v = ClusterVoter(VotingConfig(), PHI_MAX)
    for k in range(5):
        v.update(groups(), 0.6, 0.025 * k)
    v.reset()
    out = v.update(groups(), 0.0, 1.0, vote=False)
    assert not out.decided and all(c.votes == 0 for g in out.groups for c in g)


def test_single_cluster_group_does_not_vote():
    v = ClusterVoter(VotingConfig(), PHI_MAX)
    out = v.update(groups(), 0.6, 0.0)
    near = out.groups[0][0]
    assert near.votes == 0.0  # the near level sees one opening only: no choice, no vote
    assert [c.votes for c in out.groups[1]] == [0.0, pytest.approx(vote_value(0.9, A, B))]


def test_flickering_cluster_keeps_its_votes():
    v = ClusterVoter(VotingConfig(track_hold_cycles=3, min_votes=100), PHI_MAX)
    three = ((), (cl(-0.9), cl(0.0), cl(0.9)))
    v.update(three, 0.6, 0.0)
    v.update(three, 0.6, 0.025)
    # The left opening drops out for two cycles, then comes back: it resumes with its votes.
    gone = ((), (cl(-0.9), cl(0.0)))
    v.update(gone, 0.0, 0.05, vote=False)
    v.update(gone, 0.0, 0.075, vote=False)
    out = v.update(three, 0.0, 0.1, vote=False)
    left = [c for c in out.groups[1] if c.phi_rad == 0.9][0]
    assert left.votes == pytest.approx(2 * vote_value(0.9, A, B))


def test_lead_is_measured_against_every_group():
    v = ClusterVoter(VotingConfig(min_votes=12, lead_ratio=1.5, timeout_s=100), PHI_MAX)
    near = (cl(-0.9, 2.0), cl(0.5, 2.0))
    # Four cycles voting near-right: 4 x 2.857 = 11.43 < min_votes 12.
    for k in range(4):
        assert not v.update((near, ()), -0.9, 0.025 * k).decided
    # Then far-left gets 2.857 a cycle. After 5 cycles it has 14.3 >= 12, but not 1.5 x the
    # near-right's 11.43 (= 17.14) in the other group: no decision; at 6 cycles (17.14) yes.
    outs = [v.update((near, (cl(-0.2), cl(0.9))), 0.9, 0.1 + 0.025 * k) for k in range(7)]
    assert not any(o.decided for o in outs[:5])
    assert outs[6].decided and outs[6].selected.phi_rad == 0.9
