"""SPEC 5 path geometry: T-20, T-21 and the sampled bundles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from walker.core.bundle import kappa_from_phi, make_bundle, path_length, path_points, phi_from_kappa


def test_t20_first_branch_by_hand():
    # phi = 0.3 rad, R = 2 m: kappa = 2 sin(0.3) / 2 = sin(0.3) = 0.29552020666
    assert float(kappa_from_phi(0.3, 2.0)) == pytest.approx(0.29552020666134, abs=1e-12)
    assert float(kappa_from_phi(-0.3, 2.0)) == pytest.approx(-0.29552020666134, abs=1e-12)


def test_t20_second_branch_by_hand():
    # phi = 1.0 rad, R = 4 m: kappa = 1 / (4 cos 1) = 1 / 2.16120922347 = 0.46270392942
    assert float(kappa_from_phi(1.0, 4.0)) == pytest.approx(0.4627039294202, abs=1e-8)
    assert float(kappa_from_phi(-1.0, 4.0)) == pytest.approx(-0.4627039294202, abs=1e-8)


def test_t20_branches_meet_at_quarter_pi():
    below = float(kappa_from_phi(math.pi / 4 - 1e-12, 2.0))
    at = float(kappa_from_phi(math.pi / 4, 2.0))
    assert at == pytest.approx(math.sqrt(2) / 2.0, abs=1e-12)
    assert below == pytest.approx(at, abs=1e-9)


def test_t21_inverse_on_both_branches_and_at_quarter_pi():
    # First branch: phi = asin(kappa R / 2); 0.29552 * 2 / 2 -> asin(0.29552) = 0.3
    assert float(phi_from_kappa(0.29552020666134, 2.0)) == pytest.approx(0.3, abs=1e-12)
    # Second branch with acos (SPEC 5 Resolution): acos(1 / (0.4627039294202 * 4)) = 1.0
    assert float(phi_from_kappa(0.4627039294202, 4.0)) == pytest.approx(1.0, abs=1e-8)
    assert float(phi_from_kappa(-0.4627039294202, 4.0)) == pytest.approx(-1.0, abs=1e-8)
    assert float(phi_from_kappa(math.sqrt(2) / 2.0, 2.0)) == pytest.approx(math.pi / 4, abs=1e-12)


@given(st.floats(-1.5, 1.5), st.sampled_from([1.0, 2.0, 4.0]))
def test_kappa_phi_round_trip(phi, radius):
    kappa = kappa_from_phi(phi, radius)
    assert float(phi_from_kappa(kappa, radius)) == pytest.approx(phi, abs=1e-9)
    assert float(kappa_from_phi(phi_from_kappa(kappa, radius), radius)) == pytest.approx(
        float(kappa), rel=1e-9, abs=1e-12
    )


@given(st.floats(-1.5, 1.5), st.sampled_from([2.0, 4.0]))
@example(4.4019536029004935e-09, 2.0)  # 1 - cos(k s) cancels to 0 for a tiny curvature
def test_every_path_ends_at_radius_in_direction_phi(phi, radius):
    end = path_points(phi, radius, [path_length(phi, radius)])[0]
    assert math.hypot(*end) == pytest.approx(radius, abs=1e-9)
    assert math.atan2(end[1], end[0]) == pytest.approx(phi, abs=1e-9)


def test_arc_line_is_quarter_arc_then_line():
    # phi = 1.0, R = 4: r = 4 cos 1 = 2.1612; the arc ends at (r, r), then y grows along x = r.
    r = 4.0 * math.cos(1.0)
    s_arc = math.pi / 2 * r
    corner, later = path_points(1.0, 4.0, [s_arc, s_arc + 0.5])
    assert corner == pytest.approx([r, r], abs=1e-12)
    assert later == pytest.approx([r, r + 0.5], abs=1e-12)
    assert path_length(1.0, 4.0) == pytest.approx(s_arc + 4.0 * math.sin(1.0) - r, abs=1e-12)


def test_bundle_sampling_spacing():
    b = make_bundle(4.0, 1.2, 0.1, 0.05)
    # 2 * 1.2 * 4 / 0.1 = 96 gaps -> 97 paths, symmetric, containing phi = 0.
    assert b.n_paths == 97
    assert b.phis_rad[48] == pytest.approx(0.0, abs=1e-15)
    spacing = 4.0 * np.diff(b.phis_rad)
    assert spacing == pytest.approx(np.full(96, 0.1))
    near = make_bundle(2.0, 1.2, 0.1, 0.05)
    assert near.n_paths == 49
    steps = np.diff(b.arclength_m[48, : b.n_samples[48]])
    assert steps.max() <= 0.05 + 1e-12


@given(st.floats(-1.5, 1.5), st.sampled_from([2.0, 4.0]))
def test_scalar_curvature_matches_t20(phi, radius):
    from walker.core.bundle import curvature

    assert curvature(phi, radius) == pytest.approx(float(kappa_from_phi(phi, radius)), rel=1e-12)
