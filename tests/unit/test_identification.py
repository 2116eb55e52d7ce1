"""SPEC 4 identification: least squares T-13..T-19, pre-processing, validation."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from walker.core.config import AdmittanceConfig, WalkerConfig, apply_params
from walker.errors import ConfigError, IdentificationError, InputError, RecordingError
from walker.learn.identification import (
    ANGULAR_MOVEMENTS,
    LINEAR_MOVEMENTS,
    IdentifyOptions,
    equalize_lengths,
    fit_first_order,
    fit_metrics,
    identify,
    prepare_recording,
    simulate_first_order,
    write_params,
)
from walker.learn.recordings import Recording
from walker.learn.synthetic_recordings import (
    NO_NOISE,
    SensorNoise,
    first_order_hold_response,
    synthesize_recording,
    synthesize_set,
)

TRUE = AdmittanceConfig(mass_kg=24.03, linear_damping_ns_per_m=33.33, inertia_kgm2=4.15,
                        angular_damping_nms=9.34)
TRAINING = LINEAR_MOVEMENTS + ANGULAR_MOVEMENTS
# Realistic sensors: 0.3 N per handle, 5 mm/s, 5 mrad/s, and a grip bias on each handle.
NOISE = SensorNoise(force_n=0.3, speed_mps=0.005, rate_radps=0.005, left_bias_n=1.7,
                    right_bias_n=-0.9)


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


@pytest.fixture(scope="module")
def noisy_set() -> list[Recording]:
    return synthesize_set(TRAINING, np.random.default_rng(20210), params=TRUE, noise=NOISE)


@pytest.mark.parametrize("equalize", ["interpolate", "sample"])
def test_recovers_known_parameters_within_2_percent(noisy_set, equalize):
    result = identify(noisy_set, IdentifyOptions(equalize=equalize))
    assert result.linear is not None and result.angular is not None
    assert result.linear.equalize == equalize
    assert rel(result.linear.mass_or_inertia, TRUE.mass_kg) < 0.02
    assert rel(result.linear.damping, TRUE.linear_damping_ns_per_m) < 0.02
    assert rel(result.angular.mass_or_inertia, TRUE.inertia_kgm2) < 0.02
    assert rel(result.angular.damping, TRUE.angular_damping_nms) < 0.02
    # Thesis tables 1-3: every movement, both equalisation modes.
    assert len(result.per_movement) == 2 * len(TRAINING)
    for fit in result.per_movement:
        inertia, damping = ((TRUE.mass_kg, TRUE.linear_damping_ns_per_m) if fit.model == "linear"
                            else (TRUE.inertia_kgm2, TRUE.angular_damping_nms))
        assert rel(fit.mass_or_inertia, inertia) < 0.02, fit
        assert rel(fit.damping, damping) < 0.02, fit
        assert fit.n_recordings == 3
        assert 0 < fit.stderr_mass_or_inertia < 0.05 * fit.mass_or_inertia
        assert 1 <= fit.condition_number < 10


def test_bias_is_removed_when_the_recording_starts_at_rest(noisy_set):
    p = prepare_recording(noisy_set[0])
    assert p.left_bias_n == pytest.approx(NOISE.left_bias_n, abs=0.1)
    assert p.right_bias_n == pytest.approx(NOISE.right_bias_n, abs=0.1)
    # Without the bias removal the same data give clearly wrong dampings: the torque bias
    # (F_R - F_L) d = -0.63 N·m slows left turns and speeds up right turns.
    no_bias = dataclasses.replace(IdentifyOptions(), bias_min_samples=10_000)
    biased = {f.movement: f for f in identify(noisy_set, no_bias).per_movement}
    assert rel(biased["turn360_left"].damping, TRUE.angular_damping_nms) > 0.1
    assert rel(biased["turn360_right"].damping, TRUE.angular_damping_nms) > 0.1
    assert rel(biased["forward"].damping, TRUE.linear_damping_ns_per_m) > 0.03


@pytest.mark.parametrize("movement", ["forward", "turn360_left"])
def test_bias_excludes_the_start_of_the_push(movement):
    # No bias at all: the estimate must stay at zero although the push ramps up while the
    # speed is still under its rest threshold.
    rec = synthesize_recording(movement, "slow", np.random.default_rng(6), params=TRUE,
                               noise=NO_NOISE)
    p = prepare_recording(rec)
    assert p.rest_samples >= 80
    assert abs(p.left_bias_n) < 0.01 and abs(p.right_bias_n) < 0.01


def test_no_bias_estimate_when_the_recording_starts_in_motion():
    rec = synthesize_recording("forward", "medium", np.random.default_rng(1), params=TRUE,
                               noise=NOISE, rest_s=1.0)
    cut = rec.t >= 3.0  # mid-push: never at rest
    moving = Recording(rec.path, rec.movement, rec.speed, t=rec.t[cut], left_fz=rec.left_fz[cut],
                       right_fz=rec.right_fz[cut], v=rec.v[cut], omega=rec.omega[cut])
    p = prepare_recording(moving)
    assert p.rest_samples == 0
    assert p.left_bias_n == 0.0 and p.right_bias_n == 0.0


def test_hand_computed_three_sample_least_squares():
    # A = [F, -du] = [[1, 0], [0, -1], [1, -1]], u = [0.5, -0.1, 0.2]
    # A^T A = [[2, -1], [-1, 2]], A^T u = [0.7, -0.1], theta = [13/30, 1/6]
    fit = fit_first_order(np.array([0.5, -0.1, 0.2]), np.array([0.0, 1.0, 1.0]),
                          np.array([1.0, 0.0, 1.0]), max_relative_stderr=math.inf)
    assert fit.theta1 == pytest.approx(13 / 30, rel=1e-12)
    assert fit.theta2 == pytest.approx(1 / 6, rel=1e-12)
    assert fit.damping == pytest.approx(30 / 13, rel=1e-12)
    assert fit.mass_or_inertia == pytest.approx(5 / 13, rel=1e-12)
    # residuals [1/15, 1/15, -1/15]; sigma^2 = (3/225) / (3 - 2)
    assert fit.residual_rms == pytest.approx(1 / 15, rel=1e-12)
    assert fit.covariance[0][0] == pytest.approx(2 / 225, rel=1e-12)
    assert fit.covariance[0][1] == pytest.approx(1 / 225, rel=1e-12)
    # delta method: se_b = (1/theta1^2) sqrt(2/225); se_m = sqrt(1032) / 169
    assert fit.stderr_damping == pytest.approx(60 * math.sqrt(2) / 169, rel=1e-12)
    assert fit.stderr_mass_or_inertia == pytest.approx(math.sqrt(1032) / 169, rel=1e-12)
    # unit-norm columns have cosine -1/2: eigenvalues 3/2 and 1/2
    assert fit.condition_number == pytest.approx(math.sqrt(3), rel=1e-12)
    assert fit.n_samples == 3


def test_ls_is_the_stationary_point_of_t15_t16():
    rng = np.random.default_rng(5)
    e, du = rng.normal(0, 10, 200), rng.normal(0, 0.5, 200)
    u = (e - 20.0 * du) / 30.0 + rng.normal(0, 0.01, 200)
    fit = fit_first_order(u, du, e)
    m, b = fit.mass_or_inertia, fit.damping
    # T-15: b = (sum F du - m sum du^2) / sum u du ; T-16: b = sum (F - m du)^2 / sum u (F - m du)
    assert b == pytest.approx((e @ du - m * du @ du) / (u @ du), rel=1e-9)
    assert b == pytest.approx(np.sum((e - m * du) ** 2) / (u @ (e - m * du)), rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(mass=st.floats(0.5, 60.0), damping=st.floats(0.5, 80.0), n=st.integers(4, 400),
       seed=st.integers(0, 2**32 - 1))
def test_ls_recovers_exact_parameters_without_noise(mass, damping, n, seed):
    rng = np.random.default_rng(seed)
    e, du = rng.normal(0, 10, n), rng.normal(0, 1, n)
    u = (e - mass * du) / damping
    fit = fit_first_order(u, du, e, max_condition=1e6, max_relative_stderr=math.inf)
    assert fit.mass_or_inertia == pytest.approx(mass, rel=1e-7)
    assert fit.damping == pytest.approx(damping, rel=1e-7)


def test_rank_deficient_zero_force_is_refused():
    u = np.linspace(0, 1, 50)
    with pytest.raises(IdentificationError, match="rank-deficient.*force/torque is zero"):
        fit_first_order(u, np.ones(50), np.zeros(50))


def test_proportional_force_and_acceleration_is_badly_conditioned():
    x = np.sin(np.linspace(0, 6, 100))
    with pytest.raises(IdentificationError, match="badly conditioned"):
        fit_first_order(np.cos(np.linspace(0, 6, 100)), 2 * x, 5 * x)


def test_recordings_without_push_are_refused_naming_movement_and_file():
    t = np.arange(300) * 0.01
    zeros = np.zeros_like(t)
    recs = [Recording(f"forward_slow_{i}.csv", "forward", "slow", t=t, left_fz=zeros,
                      right_fz=zeros, v=zeros, omega=zeros) for i in (1, 2)]
    with pytest.raises(IdentificationError) as info:
        identify(recs)
    message = str(info.value)
    assert "rank-deficient" in message
    assert "forward" in message and "forward_slow_1.csv" in message


def test_negative_damping_is_refused():
    # An encoder wired backwards: the velocity falls where the push rises.
    rng = np.random.default_rng(3)
    recs = []
    for rec in synthesize_set(("forward",), rng, params=TRUE, noise=NOISE):
        recs.append(dataclasses.replace(rec, v=-rec.v))
    with pytest.raises(IdentificationError, match=r"damping b = .* <= 0") as info:
        identify(recs)
    assert "forward_slow_1.csv" in str(info.value)


def test_negative_mass_is_refused():
    rng = np.random.default_rng(4)
    e, du = rng.normal(0, 10, 300), rng.normal(0, 1, 300)
    with pytest.raises(IdentificationError, match="mass/inertia m = .* <= 0"):
        fit_first_order((e + 5.0 * du) / 30.0, du, e)


def test_validation_r2_near_one_on_the_clean_model():
    rng = np.random.default_rng(11)
    moves = TRAINING + ("l_curve_left", "s_curve_right")
    recs = synthesize_set(moves, rng, speeds=("medium",), params=TRUE, noise=NO_NOISE)
    result = identify(recs)
    assert len(result.validation) == len(moves)
    for row in result.validation:
        if row.movement in LINEAR_MOVEMENTS or "curve" in row.movement:
            assert row.r2_v > 0.999, row
            assert row.nrmse_v < 0.01
        if row.movement in ANGULAR_MOVEMENTS or "curve" in row.movement:
            assert row.r2_omega > 0.999, row
            assert row.nrmse_omega < 0.01
        assert row.v_model is not None and row.v_model.shape == row.t.shape


def test_validation_flags_a_wrong_model():
    rng = np.random.default_rng(12)
    recs = synthesize_set(TRAINING, rng, speeds=("medium",), params=TRUE, noise=NO_NOISE)
    # Same pushes, a rollator twice as heavy and half as damped: its velocity differs.
    other = AdmittanceConfig(mass_kg=48.0, linear_damping_ns_per_m=16.0, inertia_kgm2=4.15,
                             angular_damping_nms=9.34)
    p = prepare_recording(recs[0])
    v = simulate_first_order(p.force_n, p.dt_s, other.mass_kg, other.linear_damping_ns_per_m, 0.0)
    _, _, r2 = fit_metrics(p.v_recorded, v)
    assert r2 < 0.5


def test_zoh_simulation_matches_the_step_response():
    dt, m, b, f = 0.01, 24.03, 33.33, 20.0
    x = simulate_first_order(np.full(500, f), dt, m, b, 0.0)
    t = np.arange(500) * dt
    np.testing.assert_allclose(x, f / b * (1 - np.exp(-b * t / m)), rtol=1e-12, atol=1e-15)
    decay = simulate_first_order(np.zeros(10), dt, m, b, 0.7)
    np.testing.assert_allclose(decay, 0.7 * np.exp(-b * np.arange(10) * dt / m), rtol=1e-12)


def test_first_order_hold_generator_is_exact_for_a_ramp():
    dt, m, b = 0.01, 4.15, 9.34
    t = np.arange(300) * dt
    x = first_order_hold_response(2.0 * t, dt, m, b)
    # ramp e = s t from rest: x = s/b (t - m/b (1 - exp(-b t / m)))
    expected = 2.0 / b * (t - m / b * (1 - np.exp(-b * t / m)))
    np.testing.assert_allclose(x, expected, rtol=1e-9, atol=1e-13)


def test_equalize_lengths_by_interpolation_and_sampling():
    short = np.arange(3.0)[:, None]
    long = np.arange(5.0)[:, None] * 10
    up = equalize_lengths([short, long], "interpolate")
    np.testing.assert_allclose(up[0][:, 0], [0, 0.5, 1, 1.5, 2])
    np.testing.assert_allclose(up[1][:, 0], [0, 10, 20, 30, 40])
    down = equalize_lengths([short, long], "sample")
    np.testing.assert_allclose(down[0][:, 0], [0, 1, 2])
    np.testing.assert_allclose(down[1][:, 0], [0, 20, 40])


def test_irregular_stamps_are_resampled():
    rec = synthesize_recording("forward", "medium", np.random.default_rng(8), params=TRUE,
                               noise=NO_NOISE, rate_hz=200.0)
    keep = np.arange(rec.n_samples) % 4 != 3  # periods 5, 5, 10 ms: median 5 ms
    irregular = Recording(rec.path, "forward", "medium", t=rec.t[keep], left_fz=rec.left_fz[keep],
                          right_fz=rec.right_fz[keep], v=rec.v[keep], omega=rec.omega[keep])
    p = prepare_recording(irregular)
    np.testing.assert_allclose(np.diff(p.t), 0.005, rtol=1e-9)
    result = identify([irregular], IdentifyOptions(window=101))
    assert rel(result.linear.mass_or_inertia, TRUE.mass_kg) < 0.02
    assert rel(result.linear.damping, TRUE.linear_damping_ns_per_m) < 0.02


def test_linear_only_fits_what_is_there(tmp_path):
    recs = synthesize_set(LINEAR_MOVEMENTS, np.random.default_rng(2), speeds=("medium",),
                          params=TRUE, noise=NOISE)
    result = identify(recs)
    assert result.angular is None
    assert any("angular model is missing" in n for n in result.notes)
    data = result.to_json()
    assert data["angular"] is None
    assert all(row["rmse_omega"] is None for row in data["validation"])
    path = write_params(result, tmp_path / "params.yaml")
    cfg = apply_params(WalkerConfig(), path)
    assert cfg.admittance.mass_kg == pytest.approx(result.linear.mass_or_inertia, rel=1e-12)
    assert cfg.admittance.inertia_kgm2 == AdmittanceConfig().inertia_kgm2  # untouched


def test_only_validation_movements_is_an_error():
    recs = synthesize_set(("l_curve_left",), np.random.default_rng(2), speeds=("fast",))
    with pytest.raises(IdentificationError, match="none of the recordings is a training movement"):
        identify(recs)


def test_too_short_for_the_window_names_the_file():
    rec = synthesize_recording("forward", "fast", np.random.default_rng(0), duration_s=2.5,
                               rest_s=1.0)
    with pytest.raises(RecordingError, match=r"forward_fast_1\.csv: 251 samples is too short"):
        identify([rec], IdentifyOptions(window=301))


def test_json_has_the_contract_keys(noisy_set):
    data = identify(noisy_set).to_json()
    assert {"mass_kg", "damping_ns_per_m", "n_samples", "rmse"} <= set(data["linear"])
    assert {"inertia_kgm2", "damping_nms", "n_samples", "rmse"} <= set(data["angular"])
    for row in data["per_movement"]:
        assert {"movement", "model", "equalize", "mass_or_inertia", "damping"} <= set(row)
    assert {(r["movement"], r["equalize"]) for r in data["per_movement"]} == {
        (m, e) for m in TRAINING for e in ("interpolate", "sample")}
    for row in data["validation"]:
        assert {"file", "movement", "speed", "rmse_v", "rmse_omega"} <= set(row)
    assert len(data["validation"]) == len(noisy_set)


def test_params_file_round_trip(noisy_set, tmp_path):
    result = identify(noisy_set)
    path = write_params(result, tmp_path / "params.yaml")
    text = path.read_text()
    assert "admittance:" in text
    cfg = apply_params(WalkerConfig(), path).admittance
    assert cfg.mass_kg == pytest.approx(result.linear.mass_or_inertia, rel=1e-12)
    assert cfg.linear_damping_ns_per_m == pytest.approx(result.linear.damping, rel=1e-12)
    assert cfg.inertia_kgm2 == pytest.approx(result.angular.mass_or_inertia, rel=1e-12)
    assert cfg.angular_damping_nms == pytest.approx(result.angular.damping, rel=1e-12)


# Time gaps (hostile-tester report, item 2)


def with_gap(rec: Recording, at_s: float, gap_s: float) -> Recording:
    """The same samples with the clock jumping `gap_s` forward after `at_s` (logging paused)."""
    t = rec.t + np.where(rec.t > at_s, gap_s, 0.0)
    return dataclasses.replace(rec, t=t)


def test_a_100_s_gap_gives_the_same_fit_as_without_it():
    recs = synthesize_set(LINEAR_MOVEMENTS, np.random.default_rng(1), speeds=("medium",),
                          params=TRUE, noise=NOISE)
    whole = identify(recs)
    gapped = identify([with_gap(r, r.duration_s / 2, 100.0) for r in recs])
    # Only the half window either side of each gap is lost: the same fit within 0.1 %
    # (filtering across the gap used to bias the damping by 20 %).
    assert rel(gapped.linear.mass_or_inertia, whole.linear.mass_or_inertia) < 1e-3
    assert rel(gapped.linear.damping, whole.linear.damping) < 1e-3
    assert sum("1 time gap(s) (longest 100.01 s" in note for note in gapped.notes) == 3


def test_nothing_is_filtered_or_differentiated_across_a_gap():
    rec = synthesize_recording("forward", "medium", np.random.default_rng(2), params=TRUE,
                               noise=NO_NOISE)
    p = prepare_recording(with_gap(rec, 9.0, 100.0))
    n = rec.n_samples
    k = int(np.count_nonzero(rec.t <= 9.0))  # samples before the gap
    assert p.segments == (slice(0, k), slice(k, n))
    assert p.fit_slices == (slice(25, k - 25), slice(k + 25, n - 25))
    assert p.design("linear").shape == (n - 4 * 25, 3)
    # Each stretch is filtered on its own: its values are those of filtering that stretch alone.
    alone = prepare_recording(dataclasses.replace(
        rec, t=rec.t[k:], left_fz=rec.left_fz[k:], right_fz=rec.right_fz[k:], v=rec.v[k:],
        omega=rec.omega[k:]))
    np.testing.assert_allclose(p.dv[k:], alone.dv, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.v[k:], alone.v, rtol=0, atol=1e-12)
    # Validation restarts at each stretch and stays exact on the clean model.
    row = identify([with_gap(rec, 9.0, 100.0)]).validation[0]
    assert row.r2_v > 0.999


def test_a_stretch_shorter_than_the_window_is_left_out_with_a_note():
    rec = synthesize_recording("forward", "medium", np.random.default_rng(3), params=TRUE,
                               noise=NOISE)
    # Gaps after 8.0 s and after 8.3 s: 30 samples in between, fewer than the 51 of the window.
    gapped = with_gap(with_gap(rec, 8.0, 50.0), 58.3, 50.0)
    p = prepare_recording(gapped)
    assert len(p.segments) == 2
    assert p.t.size == rec.n_samples - 30
    assert any("30 samples between time gaps (t=58.01..58.3 s) are fewer than the filter "
               "window of 51: left out" in note for note in p.notes)
    result = identify([gapped])
    assert any("left out" in note for note in result.notes)


def test_only_too_short_stretches_is_an_error_naming_the_file():
    t = np.concatenate([np.arange(30) * 0.01, 100 + np.arange(40) * 0.01])
    z = np.zeros_like(t)
    rec = Recording("forward_slow_1.csv", "forward", "slow", t=t, left_fz=z, right_fz=z, v=z,
                    omega=z)
    with pytest.raises(RecordingError, match=r"forward_slow_1\.csv: no stretch between its 1 time "
                       r"gap\(s\) is as long as the filter window of 51 samples \(longest: 40\)"):
        prepare_recording(rec)


# params.yaml is never replaced silently, nor left half-written (report item 3)


def test_write_params_refuses_an_existing_file_unless_told(noisy_set, tmp_path):
    result = identify(noisy_set)
    path = tmp_path / "params.yaml"
    path.write_text("admittance: {mass_kg: 30.0}\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"params\.yaml: already exists; pass --force"):
        write_params(result, path)
    assert path.read_text(encoding="utf-8") == "admittance: {mass_kg: 30.0}\n"
    write_params(result, path, overwrite=True)
    assert apply_params(WalkerConfig(), path).admittance.mass_kg == pytest.approx(
        result.linear.mass_or_inertia, rel=1e-12)
    assert [p.name for p in tmp_path.iterdir()] == ["params.yaml"]  # no temporary file left


def test_a_failed_write_keeps_the_old_file_whole(noisy_set, tmp_path, monkeypatch):
    result = identify(noisy_set)
    path = tmp_path / "params.yaml"
    path.write_text("admittance: {mass_kg: 30.0}\n", encoding="utf-8")

    def disk_full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", disk_full)
    with pytest.raises(ConfigError, match=r"params\.yaml: cannot write \(No space left"):
        write_params(result, path, overwrite=True)
    assert path.read_text(encoding="utf-8") == "admittance: {mass_kg: 30.0}\n"
    assert [p.name for p in tmp_path.iterdir()] == ["params.yaml"]


@pytest.mark.parametrize("kwargs, field", [
    ({"window": 50}, "identify.window"),
    ({"polyorder": 51}, "identify.polyorder"),
    ({"equalize": "stretch"}, "identify.equalize"),
    ({"handle_offset_m": 0.0}, "identify.handle_offset_m"),
    ({"gap_periods": 1.0}, "identify.gap_periods"),
])
def test_options_are_validated(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        IdentifyOptions(**kwargs)


def test_core_modules_import_only_numpy_and_scipy():
    code = (
        "import sys; import walker.learn.identification, walker.learn.recordings, "
        "walker.learn.synthetic_recordings, walker.viz.plotting_identify; "
        "bad = [m for m in ('matplotlib', 'rosbags', 'rich', 'typer', 'pybullet') "
        "if m in sys.modules]; print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
