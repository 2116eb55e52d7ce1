"""SPEC 9: T-25..T-31 in every branch, T-37."""

from __future__ import annotations

import math

import pytest

from walker.core.bundle import kappa_from_phi
from walker.core.config import DampingConfig, SharedControlConfig
from walker.core.record import Cluster
from walker.core.shared_control import (
    alpha_from_span,
    angular_command,
    beta_from_span,
    damping_for,
    shared_angle,
)

CFG = SharedControlConfig()


def cluster(phi, span, radius=4.0, kmin=-0.6, kmax=0.6):
    return Cluster(radius, phi, span, float(kappa_from_phi(phi, radius)), kmin, kmax, 0, 10)


def test_t25_shared_angle():
    assert shared_angle(0.25, 0.4, 0.2) == pytest.approx(0.25 * 0.4 + 0.75 * 0.2)


def test_t27_alpha_every_branch():
    assert alpha_from_span(1.9) == 0.0
    assert alpha_from_span(2.0) == 0.0
    assert alpha_from_span(3.0) == pytest.approx(3.0 / 2 - 1)
    assert alpha_from_span(4.0) == pytest.approx(1.0)
    assert alpha_from_span(4.1) == 1.0


def test_t30_beta():
    assert beta_from_span(3.99) == 0.0
    assert beta_from_span(4.0) == 1.0


def test_t29_s1_inside_limits_beta_one_passes_human():
    c = cluster(0.0, 5.0)
    out = angular_command("normal", c, 0.5, 0.2, 1.2 * 0.2, CFG)
    # w_min/max = 0.5 * -/+0.6 = -/+0.3; -0.3 < 0.2 < 0.3; beta = 1 -> w = w_d
    assert out.branch == "shared" and out.beta == 1.0 and out.omega_radps == pytest.approx(0.2)


def test_t29_s1_inside_limits_beta_zero_follows_shared_path():
    c = cluster(0.05, 3.0, radius=4.0)
    out = angular_command("normal", c, 0.5, 0.1, 0.12, CFG)
    alpha = 0.5  # W = 3 -> 3/2 - 1
    phi_s = 0.5 * 0.12 + 0.5 * 0.05
    kappa_s = 2 * math.sin(phi_s) / 4.0
    assert out.alpha == pytest.approx(alpha) and out.beta == 0.0
    assert out.phi_shared == pytest.approx(phi_s)
    assert out.omega_radps == pytest.approx(0.5 * kappa_s)


def test_t29_s1_clamped_when_beta_one():
    c = cluster(0.0, 5.0)
    hi = angular_command("normal", c, 0.5, 0.8, 0.96, CFG)
    lo = angular_command("normal", c, 0.5, -0.8, -0.96, CFG)
    assert hi.branch == "clamp" and hi.omega_radps == pytest.approx(0.3)
    assert lo.branch == "clamp" and lo.omega_radps == pytest.approx(-0.3)


def test_t29_s1_outside_limits_beta_zero_uses_shared_path():
    c = cluster(0.0, 3.0)
    out = angular_command("normal", c, 0.5, 0.8, 0.96, CFG)
    phi_s = 0.5 * 0.96
    assert out.branch == "shared_path"
    assert out.omega_radps == pytest.approx(0.5 * 2 * math.sin(phi_s) / 4.0)


def test_t29_robot_control_in_s2_s3():
    c = cluster(0.5, 2.5)
    for state in ("observing", "assistive"):
        out = angular_command(state, c, 0.4, -0.3, -0.36, CFG)
        assert out.omega_radps == pytest.approx(0.4 * c.kappa) and out.alpha == 0.0


def test_t29_idle():
    out = angular_command("idle", None, 0.0, 0.5, 0.6, CFG)
    assert out.omega_radps == pytest.approx(0.3)  # 0.6 * w_d


def test_turn_in_place_resolution():
    c = cluster(0.0, 5.0)
    free = angular_command("normal", c, 0.0, 0.4, 0.48, CFG, turn_in_place_free=True)
    blocked = angular_command("normal", c, 0.0, 0.4, 0.48, CFG, turn_in_place_free=False)
    assert free.omega_radps == pytest.approx(0.4) and blocked.omega_radps == 0.0


def test_t37_damping():
    d = DampingConfig()
    assert damping_for("normal", d) == 26.33
    assert damping_for("assistive", d) == 26.33
    assert damping_for("observing", d) == 56.33
    assert damping_for("idle", d) == 1033.33
