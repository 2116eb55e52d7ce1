"""SPEC 6 clustering: C_sep grouping, T-22 span, rejection below W_span."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from walker.core.clustering import cluster_span, find_clusters, group_free_paths


def test_t22_span_by_hand():
    # R = 4, phi from -0.2 to 0.4: W = 2 * 4 * sin(0.3) = 2.36416
    assert cluster_span(-0.2, 0.4, 4.0) == pytest.approx(2.3641616533, abs=1e-9)


def test_single_blocked_path_does_not_split_but_two_do():
    free = np.array([1, 1, 0, 1, 1, 0, 0, 1, 1], dtype=bool)
    assert group_free_paths(free, 2) == [(0, 4), (7, 8)]
    assert group_free_paths(free, 1) == [(0, 1), (3, 4), (7, 8)]


def test_cluster_fields_and_rejection():
    phis = np.linspace(-1.2, 1.2, 49)
    free = np.zeros(49, dtype=bool)
    free[10:20] = True  # wide enough at R = 2
    free[30:32] = True  # 2 paths: span 2*2*sin(0.05/2 ... ) < 0.8 -> rejected
    clusters = find_clusters(free, phis, 2.0, 2, 0.8)
    assert len(clusters) == 1
    c = clusters[0]
    phi_l, phi_k = phis[10], phis[19]
    assert c.phi_rad == pytest.approx((phi_l + phi_k) / 2)
    assert c.span_m == pytest.approx(4.0 * math.sin((phi_k - phi_l) / 2))
    assert c.kappa == pytest.approx(2 * math.sin(c.phi_rad) / 2.0)
    assert c.kappa_min < c.kappa < c.kappa_max
    assert (c.first_index, c.last_index) == (10, 19)


@given(st.lists(st.booleans(), min_size=1, max_size=97), st.integers(1, 4))
def test_groups_partition_the_free_paths(bits, c_sep):
    free = np.array(bits, dtype=bool)
    groups = group_free_paths(free, c_sep)
    covered = []
    for first, last in groups:
        members = [i for i in range(first, last + 1) if free[i]]
        assert free[first] and free[last]
        covered.extend(members)
        # inside a group no gap between consecutive free paths exceeds c_sep
        assert all(b - a <= c_sep for a, b in zip(members, members[1:], strict=False))
    assert covered == list(np.flatnonzero(free))
    # consecutive groups are separated by more than c_sep
    assert all(g2[0] - g1[1] > c_sep for g1, g2 in zip(groups, groups[1:], strict=False))


@given(st.lists(st.booleans(), min_size=1, max_size=97), st.sampled_from([2.0, 4.0]))
def test_spans_positive_and_below_diameter(bits, radius):
    phis = np.linspace(-1.2, 1.2, len(bits))
    for c in find_clusters(np.array(bits, dtype=bool), phis, radius, 2, 0.0):
        assert 0 < c.span_m < 2 * radius
