"""Admittance model (SPEC 3): ZOH and Euler steps (T-9..T-12), stability, saturation."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from walker.core.admittance import Admittance, AdmittanceState, admittance_step
from walker.core.config import AdmittanceConfig
from walker.errors import ConfigError, InputError

M = 24.03  # kg (T-35)
B_NORMAL = 26.33  # N·s/m (thesis 6.1.2)
B_IDLE = 1033.33  # N·s/m (T-37, Idle)


# -- single steps by hand ------------------------------------------------------------------


def test_zoh_single_step_halves_the_gap() -> None:
    # m = 2, b = 4, F = 8: F/b = 2; dt = ln(2)/2 gives exp(-b dt/m) = exp(-ln 2) = 1/2,
    # so from v = 0 the step ends at 2 + (0 - 2)/2 = 1.
    v = admittance_step(0.0, 8.0, 2.0, 4.0, math.log(2.0) / 2.0)
    assert v == pytest.approx(1.0, rel=1e-12)


def test_zoh_single_step_with_thesis_values() -> None:
    # b dt / m = 0.2633 / 24.03 = 0.01095714; exp(-0.01095714) = 0.98910267;
    # v = 10/26.33 * (1 - 0.98910267) = 0.37979491 * 0.01089733 = 0.00413875 m/s.
    v = admittance_step(0.0, 10.0, M, B_NORMAL, 0.01)
    assert v == pytest.approx(0.00413875, rel=1e-5)


def test_euler_single_step() -> None:
    # T-11/T-12: 1 + 0.1 * (8 - 4 * 1) / 2 = 1.2
    assert admittance_step(1.0, 8.0, 2.0, 4.0, 0.1, method="euler") == pytest.approx(1.2)
    # 0.2 + 0.01 * (10 - 26.33 * 0.2) / 24.03 = 0.2 + 0.01 * 4.734 / 24.03 = 0.20197004
    v = admittance_step(0.2, 10.0, M, B_NORMAL, 0.01, method="euler")
    assert v == pytest.approx(0.20197004, rel=1e-7)


def test_zoh_is_exact_over_split_steps() -> None:
    # The exact solution composes: two steps of dt equal one step of 2 dt (Euler does not).
    one = admittance_step(0.3, 10.0, M, B_NORMAL, 0.2)
    two = admittance_step(admittance_step(0.3, 10.0, M, B_NORMAL, 0.1), 10.0, M, B_NORMAL, 0.1)
    assert one == pytest.approx(two, rel=1e-12)


@pytest.mark.parametrize("method", ["zoh", "euler"])
def test_steady_state_is_force_over_damping(method: str) -> None:
    v = 0.0
    for _ in range(10_000):  # 100 s, about 110 time constants m/b
        v = admittance_step(v, 10.0, M, B_NORMAL, 0.01, method=method)  # type: ignore[arg-type]
    assert v == pytest.approx(10.0 / B_NORMAL, rel=1e-9)  # 0.379795 m/s


def test_zoh_and_euler_agree_at_1_ms() -> None:
    # From rest under 10 N for 2 s; Euler's relative error is about b dt / (2 m) = 5.5e-4.
    v_zoh = v_euler = 0.0
    worst = 0.0
    for _ in range(2000):
        v_zoh = admittance_step(v_zoh, 10.0, M, B_NORMAL, 0.001)
        v_euler = admittance_step(v_euler, 10.0, M, B_NORMAL, 0.001, method="euler")
        worst = max(worst, abs(v_euler - v_zoh) / abs(v_zoh))
    assert worst < 1e-3
    assert worst > 1e-4  # the two methods really are different


def test_idle_damping_slow_loop_euler_diverges_zoh_converges() -> None:
    # b dt / m = 1033.33 * 0.05 / 24.03 = 2.15 > 2: the Euler error is multiplied by -1.15 each
    # step; the ZOH error by exp(-2.15) = 0.116.
    v_euler = v_zoh = 0.5
    steady = 10.0 / B_IDLE  # 0.00967745 m/s
    gaps = []
    for _ in range(40):
        v_euler = admittance_step(v_euler, 10.0, M, B_IDLE, 0.05, method="euler")
        v_zoh = admittance_step(v_zoh, 10.0, M, B_IDLE, 0.05)
        gaps.append(abs(v_euler - steady))
        assert abs(v_zoh) <= 0.5
    assert all(b > a for a, b in zip(gaps[:-1], gaps[1:], strict=True))
    assert abs(v_euler) > 100.0  # 0.49 * 1.15^40 = 131
    assert v_zoh == pytest.approx(steady, rel=1e-9)


@given(
    v=st.floats(-5.0, 5.0),
    force=st.floats(-500.0, 500.0),
    mass=st.floats(0.1, 200.0),
    damping=st.floats(0.1, 5000.0),
    dt=st.floats(1e-5, 2.0),
)
def test_zoh_lies_between_v_and_steady_state(
    v: float, force: float, mass: float, damping: float, dt: float
) -> None:
    steady = force / damping
    out = admittance_step(v, force, mass, damping, dt)
    slack = 1e-12 * (abs(v) + abs(steady)) + 1e-300
    assert min(v, steady) - slack <= out <= max(v, steady) + slack


# -- argument checks -------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf])
def test_bad_dt_is_an_input_error(dt: float) -> None:
    with pytest.raises(InputError, match="dt"):
        admittance_step(0.0, 1.0, M, B_NORMAL, dt)


@pytest.mark.parametrize(("v", "f"), [(math.nan, 1.0), (0.0, math.inf), (0.0, math.nan)])
def test_non_finite_state_or_force_is_an_input_error(v: float, f: float) -> None:
    with pytest.raises(InputError, match="non-finite"):
        admittance_step(v, f, M, B_NORMAL, 0.01)


@pytest.mark.parametrize(
    ("mass", "damping", "word"),
    [(0.0, 1.0, "mass"), (-1.0, 1.0, "mass"), (1.0, 0.0, "damping"), (1.0, math.nan, "damping")],
)
def test_non_positive_parameters_are_config_errors(mass: float, damping: float, word: str) -> None:
    with pytest.raises(ConfigError, match=word):
        admittance_step(0.0, 1.0, mass, damping, 0.01)


def test_unknown_method() -> None:
    with pytest.raises(ConfigError, match="rk4"):
        admittance_step(0.0, 1.0, M, B_NORMAL, 0.01, method="rk4")  # type: ignore[arg-type]


# -- the two-axis model ----------------------------------------------------------------------


def test_admittance_step_uses_config_and_given_damping() -> None:
    adm = Admittance(AdmittanceConfig())
    out = adm.step(10.0, 2.0, B_NORMAL, 0.01)
    assert isinstance(out, AdmittanceState)
    assert out.u_d == pytest.approx(0.00413875, rel=1e-5)  # as the single ZOH step above
    # J = 4.15, b_a = 9.34: x = 0.0934 / 4.15 = 0.02250602, 1 - exp(-x) = 0.02225465,
    # omega = 2 / 9.34 * 0.02225465 = 0.00476545 rad/s.
    assert out.omega_d == pytest.approx(0.00476545, rel=1e-5)
    assert adm.state == out


def test_linear_damping_is_set_per_step() -> None:
    normal, idle = Admittance(), Admittance()
    normal.set_state(0.5, 0.0)
    idle.set_state(0.5, 0.0)
    u_normal = normal.step(0.0, 0.0, B_NORMAL, 0.05).u_d
    u_idle = idle.step(0.0, 0.0, B_IDLE, 0.05).u_d
    assert u_normal == pytest.approx(0.5 * math.exp(-B_NORMAL * 0.05 / M))  # 0.47314
    assert u_idle == pytest.approx(0.5 * math.exp(-B_IDLE * 0.05 / M))  # 0.05824


def test_none_damping_uses_the_identified_value() -> None:
    cfg = AdmittanceConfig()
    a, b = Admittance(cfg), Admittance(cfg)
    assert a.step(10.0, 0.0, None, 0.01) == b.step(10.0, 0.0, cfg.linear_damping_ns_per_m, 0.01)


def test_euler_from_config() -> None:
    adm = Admittance(AdmittanceConfig(integrator="euler"))
    assert adm.step(10.0, 0.0, B_NORMAL, 0.01).u_d == pytest.approx(0.01 * 10.0 / M)


def test_saturation_forward_backward_and_yaw() -> None:
    adm = Admittance()
    for _ in range(500):
        out = adm.step(1000.0, 100.0, B_NORMAL, 0.01)
    assert out == AdmittanceState(1.0, 1.0)
    # No wind-up: once the push stops, the speed falls from the limit at the first step.
    out = adm.step(0.0, 0.0, B_NORMAL, 0.01)
    assert out.u_d == pytest.approx(math.exp(-B_NORMAL * 0.01 / M))  # 0.98910
    for _ in range(500):
        out = adm.step(-1000.0, -100.0, B_NORMAL, 0.01)
    assert out == AdmittanceState(-0.5, -1.0)


def test_custom_limits() -> None:
    adm = Admittance(
        AdmittanceConfig(v_max_forward_mps=0.4, v_max_backward_mps=0.2, omega_max_radps=0.3)
    )
    assert adm.set_state(2.0, -2.0) == AdmittanceState(0.4, -0.3)
    assert adm.set_state(-2.0, 2.0) == AdmittanceState(-0.2, 0.3)


def test_reset_and_set_state() -> None:
    adm = Admittance()
    adm.set_state(0.3, -0.2)
    assert adm.state == AdmittanceState(0.3, -0.2)
    assert (adm.u_d, adm.omega_d) == (0.3, -0.2)
    adm.reset()
    assert adm.state == AdmittanceState(0.0, 0.0)
    with pytest.raises(InputError):
        adm.set_state(math.nan, 0.0)


def test_bad_linear_damping_names_the_field() -> None:
    with pytest.raises(ConfigError, match="linear_damping_ns_per_m"):
        Admittance().step(1.0, 0.0, 0.0, 0.01)
