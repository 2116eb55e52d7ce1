"""Handle wrench processing (SPEC 2): T-5, T-6, deadbands, two-step bias, hands-on."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from walker.core.config import WrenchConfig
from walker.core.messages import Wrench
from walker.core.wrench import ChannelBias, HandleProcessor, WrenchProcessor, combine_handles
from walker.errors import InputError

D = 0.243  # handle offset d, m (SPEC 2)
NOISE_N = 0.05  # rest noise of the synthetic sensor, N


def reading(fz: float, fy: float, rng: np.random.Generator | None = None) -> Wrench:
    """A raw reading with push on fz and grip on fy (the default axis mapping), plus noise."""
    if rng is not None:
        fz += float(rng.normal(0.0, NOISE_N))
        fy += float(rng.normal(0.0, NOISE_N))
    return Wrench(0.0, (0.0, fy, fz), (0.0, 0.0, 0.0))


# -- T-5, T-6 and the deadbands (pure combination) ------------------------------------------


def test_t5_t6_sum_and_difference_times_offset() -> None:
    out = combine_handles(4.0, 20.0, True, True)
    assert out.force_n == pytest.approx(24.0)  # T-5: 4 + 20
    assert out.torque_nm == pytest.approx(3.888)  # T-6: (20 - 4) * 0.243
    assert not out.force_in_deadband and not out.torque_in_deadband
    assert (out.push_left_n, out.push_right_n) == (4.0, 20.0)


def test_stronger_left_push_turns_right() -> None:
    out = combine_handles(20.0, 4.0, True, True)
    assert out.torque_nm == pytest.approx(-3.888)


def test_backward_pull_gives_negative_force() -> None:
    out = combine_handles(-4.0, -4.0, True, True)
    assert out.force_n == pytest.approx(-8.0)
    assert out.torque_nm == 0.0 and out.torque_in_deadband


def test_per_handle_deadband_zeroes_that_handle_before_combining() -> None:
    # 1.0 N < 1.25 N on the left counts as 0, so F_h = 5 (not 6), tau_h = 5 * 0.243 = 1.215.
    out = combine_handles(1.0, 5.0, True, True)
    assert out.force_n == pytest.approx(5.0)
    assert out.torque_nm == 0.0 and out.torque_in_deadband  # 1.215 < 2.5
    assert out.push_left_n == 1.0  # reported before the deadband


def test_per_handle_deadband_threshold_itself_passes() -> None:
    out = combine_handles(1.25, 1.25, True, True)
    assert out.force_n == pytest.approx(2.5)
    assert not out.force_in_deadband


def test_total_force_deadband() -> None:
    # Right 0.9 N is zeroed per handle; the left 1.5 N alone is under the 2.5 N total threshold.
    out = combine_handles(1.5, 0.9, True, True)
    assert out.force_n == 0.0 and out.force_in_deadband
    assert out.torque_nm == 0.0 and out.torque_in_deadband  # |-1.5 * 0.243| = 0.3645


def test_opposite_pushes_turn_in_place() -> None:
    out = combine_handles(-6.0, 6.0, True, True)
    assert out.force_n == 0.0 and out.force_in_deadband
    assert out.torque_nm == pytest.approx(2.916)  # 12 * 0.243 > 2.5
    assert not out.torque_in_deadband


def test_torque_deadband() -> None:
    out = combine_handles(5.0, 10.0, True, True)
    assert out.force_n == pytest.approx(15.0)
    assert out.torque_nm == 0.0 and out.torque_in_deadband  # 5 * 0.243 = 1.215 < 2.5


def test_zero_deadbands_pass_everything() -> None:
    cfg = WrenchConfig(deadband_handle_n=0.0, deadband_force_n=0.0, deadband_torque_nm=0.0)
    out = combine_handles(0.1, 0.3, True, True, cfg)
    assert out.force_n == pytest.approx(0.4)
    assert out.torque_nm == pytest.approx(0.2 * D)
    assert not out.force_in_deadband and not out.torque_in_deadband


@pytest.mark.parametrize(
    ("mode", "left", "right", "expected"),
    [
        ("both", True, True, True),
        ("both", True, False, False),
        ("both", False, True, False),
        ("both", False, False, False),
        ("either", True, True, True),
        ("either", True, False, True),
        ("either", False, True, True),
        ("either", False, False, False),
    ],
)
def test_hands_on_modes(mode: str, left: bool, right: bool, expected: bool) -> None:
    cfg = WrenchConfig(hands_on_mode=mode)  # type: ignore[arg-type]
    out = combine_handles(0.0, 0.0, left, right, cfg)
    assert out.hands_on is expected
    assert (out.hands_on_left, out.hands_on_right) == (left, right)


# -- static bias and thresholds (T-32) -------------------------------------------------------


def test_thresholds_before_tare_use_the_floor() -> None:
    ch = ChannelBias(WrenchConfig())
    assert ch.static_bias == 0.0 and ch.sigma is None
    assert ch.mean_tolerance_n == pytest.approx(0.3)
    assert ch.deviation_tolerance_n2 == pytest.approx(0.09)


def test_thresholds_learned_from_rest_noise() -> None:
    ch = ChannelBias(WrenchConfig())
    ch.tare([0.0, 2.0])  # mean 1, sample std sqrt(2)
    assert ch.static_bias == pytest.approx(1.0)
    assert ch.sigma == pytest.approx(math.sqrt(2.0))
    assert ch.mean_tolerance_n == pytest.approx(1.8973665961)  # 6 sqrt(2) / sqrt(20)
    assert ch.deviation_tolerance_n2 == pytest.approx(50.0)  # (5 sqrt(2))^2


def test_quiet_sensor_keeps_the_floor() -> None:
    ch = ChannelBias(WrenchConfig())
    ch.tare([2.0, 2.0, 2.0])
    assert ch.sigma == 0.0
    assert ch.mean_tolerance_n == pytest.approx(0.3)
    assert ch.deviation_tolerance_n2 == pytest.approx(0.09)


def test_tare_rejects_short_or_bad_windows() -> None:
    ch = ChannelBias(WrenchConfig(), "left fz")
    with pytest.raises(InputError, match="left fz"):
        ch.tare([1.0])
    with pytest.raises(InputError, match="non-finite"):
        ch.tare([1.0, math.nan])


def test_tare_gives_zero_at_rest() -> None:
    rng = np.random.default_rng(3)
    wp = WrenchProcessor()
    wp.tare(
        [reading(3.7, -1.2, rng) for _ in range(200)], [reading(-2.0, 0.5, rng) for _ in range(200)]
    )
    outs = [wp.process(reading(3.7, -1.2, rng), reading(-2.0, 0.5, rng)) for _ in range(300)]
    assert max(abs(o.push_left_n) for o in outs) < 0.25
    assert max(abs(o.push_right_n) for o in outs) < 0.25
    assert all(o.force_n == 0.0 and o.torque_nm == 0.0 for o in outs)
    assert not any(o.hands_on_left or o.hands_on_right for o in outs)


def test_before_tare_static_bias_is_zero() -> None:
    # Static bias 0 N and the 0.3 N floor: 0.2 N stays at rest and is read as it is.
    hp = HandleProcessor(WrenchConfig(), "left")
    outs = [hp.update(reading(0.2, 0.1)) for _ in range(100)]
    assert hp.push_channel.static_bias == 0.0
    assert all(not o.hands_on and o.push_n == pytest.approx(0.2) for o in outs)
    assert hp.update(reading(0.2, 0.5)).hands_on  # 0.5 N > 0.3 N floor departs


# -- rest detector (T-33, T-34) --------------------------------------------------------------


def test_rest_steady_and_departure() -> None:
    rng = np.random.default_rng(5)
    ch = ChannelBias(WrenchConfig())
    ch.tare(rng.normal(1.0, NOISE_N, 200))
    for x in rng.normal(1.0, NOISE_N, 100):
        ch.update(float(x))
    assert ch.at_rest and ch.steady
    ch.update(1.0 + 2.0)  # one sample 2 N off: departs at once, without waiting for the window
    assert not ch.at_rest and not ch.steady
    for x in rng.normal(3.0, NOISE_N, 100):  # a constant load: steady again, but not at rest
        ch.update(float(x))
    assert ch.steady and not ch.at_rest
    assert ch.x_mu == pytest.approx(3.0, abs=0.05)
    for x in rng.normal(1.0, NOISE_N, 100):  # unloaded again
        ch.update(float(x))
    assert ch.at_rest


def test_a_spike_stays_in_the_deviation_buffer_for_n_deviations_samples() -> None:
    # Noise-free: 1 N spikes at samples 105 and 135 (mid-window, so window closes re-judge
    # them). Each moves its window mean by only 0.05 N, but its squared deviation stays over
    # 0.09 N² for as long as it is among the last 80 samples: not steady until sample 215.
    ch = ChannelBias(WrenchConfig())
    ch.tare([0.0, 0.0])
    steady = []
    for i in range(300):
        ch.update(1.0 if i in (105, 135) else 0.0)
        steady.append(ch.steady)
    assert all(steady[:105])
    assert not any(steady[105:215])
    assert all(steady[215:])


def test_slow_drift_is_caught_by_the_window_means() -> None:
    # 0.12 N per window: every sample stays within 0.3 N of the X_mu it is compared with, but
    # after four windows the means spread 0.36 N > 0.3 N, so the channel is no longer steady.
    ch = ChannelBias(WrenchConfig())
    ch.tare([0.0, 0.0])
    for i in range(60):
        ch.update(0.006 * i)
    assert ch.steady  # three means, spread 0.24 N
    for i in range(60, 80):
        ch.update(0.006 * i)
    assert not ch.steady and not ch.at_rest


# -- online grip bias and the handle state machine (T-33, T-34) -----------------------------


def _tared(rng: np.random.Generator) -> WrenchProcessor:
    wp = WrenchProcessor()
    wp.tare(
        [reading(3.7, -1.2, rng) for _ in range(200)], [reading(-2.0, 0.5, rng) for _ in range(200)]
    )
    for _ in range(100):
        wp.process(reading(3.7, -1.2, rng), reading(-2.0, 0.5, rng))
    return wp


def test_grip_offset_is_removed_and_push_reads_true() -> None:
    rng = np.random.default_rng(11)
    wp = _tared(rng)
    # Gripping adds 2.0 N / 1.0 N on the push axis and squeezes the grip axis by 4 N.
    grip_l, grip_r = (3.7 + 2.0, -1.2 + 4.0), (-2.0 + 1.0, 0.5 + 4.0)
    held = [wp.process(reading(*grip_l, rng), reading(*grip_r, rng)) for _ in range(100)]
    assert all(o.hands_on for o in held)
    assert max(abs(o.push_left_n) for o in held) < 0.25  # not 2.0 N
    assert max(abs(o.push_right_n) for o in held) < 0.25  # not 1.0 N
    assert all(o.force_n == 0.0 for o in held)
    assert wp.left.push_channel.bias == pytest.approx(5.7, abs=0.05)
    pushed = [
        wp.process(
            reading(grip_l[0] + 10.0, grip_l[1], rng), reading(grip_r[0] + 10.0, grip_r[1], rng)
        )
        for _ in range(100)
    ]
    assert all(o.hands_on for o in pushed)
    for o in pushed:
        assert o.push_left_n == pytest.approx(10.0, abs=0.25)
        assert o.push_right_n == pytest.approx(10.0, abs=0.25)
        assert o.force_n == pytest.approx(20.0, abs=0.5)


def test_release_restores_static_bias_and_hands_off() -> None:
    rng = np.random.default_rng(12)
    wp = _tared(rng)
    for _ in range(100):
        wp.process(reading(5.7, 2.8, rng), reading(-1.0, 4.5, rng))
    assert wp.left.push_channel.bias_fixed
    outs = [wp.process(reading(3.7, -1.2, rng), reading(-2.0, 0.5, rng)) for _ in range(150)]
    # Release needs a full deviation buffer (80 samples) of rest.
    assert outs[40].hands_on_left
    assert not outs[-1].hands_on_left and not outs[-1].hands_on_right and not outs[-1].hands_on
    assert wp.left.state == "at_rest" and wp.right.state == "at_rest"
    assert wp.left.push_channel.bias == wp.left.push_channel.static_bias
    assert not wp.left.push_channel.bias_fixed
    assert max(abs(o.push_left_n) for o in outs[-40:]) < 0.25


def test_capture_window_reads_zero_then_the_new_bias() -> None:
    # Noise-free, so the sample count is exact: the grip at sample 0 departs at once and the
    # online bias is the mean of samples 0..19.
    cfg = WrenchConfig()
    hp = HandleProcessor(cfg, "left")
    hp.tare([reading(1.0, 0.0)] * 50)
    for _ in range(100):
        assert not hp.update(reading(1.0, 0.0)).hands_on
    outs = [hp.update(reading(3.0, 2.0)) for _ in range(cfg.window_samples)]
    assert all(o.hands_on for o in outs)
    assert all(o.capturing and o.push_n == 0.0 for o in outs[:-1])
    assert not outs[-1].capturing
    assert hp.push_channel.bias == pytest.approx(3.0)
    assert hp.grip_channel.bias == pytest.approx(2.0)
    assert hp.update(reading(8.0, 2.0)).push_n == pytest.approx(5.0)


def test_capture_window_closes_on_sensor_time_when_frames_are_missed() -> None:
    # A late runner sees every third 100 Hz frame (stamps 30 ms apart). The grip starts at
    # t = 1.00 s, the first gripped frame seen is 1.02 s, and a push of 4 N begins at 1.30 s.
    # Counted in samples, the window would run to the 20th gripped frame seen (1.59 s) and take
    # the push into the bias; in sensor time it closes on the first frame at or past
    # 1.02 + 0.195 s, i.e. 1.23 s, after 8 gripped samples.
    cfg = WrenchConfig()
    hp = HandleProcessor(cfg, "left")
    hp.tare([reading(1.0, 0.0)] * 50)

    def frame(k: int) -> Wrench:  # k: 100 Hz frame index
        t = k / 100.0
        grip = 2.0 if t >= 1.0 else 0.0
        push = 1.0 + (4.0 if t >= 1.3 else 0.0)
        return dataclasses.replace(reading(push, grip), stamp_s=t)

    outs = {k / 100.0: hp.update(frame(k)) for k in range(0, 200, 3)}
    assert outs[1.02].hands_on and outs[1.02].capturing  # the first gripped frame seen
    assert outs[1.2].capturing and not outs[1.23].capturing
    assert hp.push_channel.bias == pytest.approx(1.0)  # the static level: no push in it
    assert hp.grip_channel.bias == pytest.approx(2.0)
    assert outs[1.32].push_n == pytest.approx(4.0)
    assert outs[1.98].push_n == pytest.approx(4.0)


def test_push_sign_flips_the_push() -> None:
    cfg = WrenchConfig(push_sign=-1.0)
    hp = HandleProcessor(cfg, "left")
    hp.tare([reading(0.0, 0.0)] * 10)
    for _ in range(100):
        hp.update(reading(0.0, 0.0))
    # A push without grip does not engage the handle: hands-on comes from the grip axis.
    for _ in range(cfg.window_samples):
        assert not hp.update(reading(-6.0, 0.0)).hands_on
    for _ in range(cfg.window_samples):
        hp.update(reading(-1.0, 2.0))
    assert hp.hands_on
    assert hp.update(reading(-6.0, 2.0)).push_n == pytest.approx(5.0)


def test_axis_mapping_is_configuration() -> None:
    cfg = WrenchConfig(push_axis="fx", grip_axis="tz")
    hp = HandleProcessor(cfg, "left")
    r = hp.update(Wrench(0.0, (0.2, 9.0, 9.0), (9.0, 9.0, -0.1)))
    assert r.push_n == pytest.approx(0.2)  # fy/fz changes are ignored, fx is the push
    assert r.grip_n == pytest.approx(-0.1)


def test_reset_keeps_the_tare() -> None:
    rng = np.random.default_rng(13)
    wp = _tared(rng)
    static = wp.left.push_channel.static_bias
    for _ in range(50):
        wp.process(reading(5.7, 2.8, rng), reading(-1.0, 4.5, rng))
    wp.reset()
    assert wp.left.state == "at_rest" and not wp.left.push_channel.bias_fixed
    assert wp.left.push_channel.bias == static == pytest.approx(3.7, abs=0.02)


# -- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("side", "wrench", "axis"),
    [
        ("left", Wrench(0.0, (0.0, 0.0, math.nan)), "fz"),
        ("right", Wrench(0.0, (0.0, math.inf, 0.0)), "fy"),
        ("right", Wrench(0.0, (0.0, 0.0, 0.0), (0.0, math.nan, 0.0)), "ty"),
    ],
)
def test_non_finite_wrench_names_handle_and_axis(side: str, wrench: Wrench, axis: str) -> None:
    wp = WrenchProcessor()
    good = Wrench(0.0)
    left, right = (wrench, good) if side == "left" else (good, wrench)
    with pytest.raises(InputError, match=rf"{side} handle .* {axis} = "):
        wp.process(left, right)
    # Neither handle advanced: the good one did not take a sample the other one missed.
    assert wp.left.push_channel.n_samples == wp.right.push_channel.n_samples == 0


def test_end_to_end_t5_t6_through_the_processor() -> None:
    # Noise-free sensors tared at 0 N; a grip on fy only engages both handles without moving
    # the push bias, then pushes of 4 N (left) and 20 N (right) give F_h = 24 N and, with
    # d = 0.5 m, tau_h = (20 - 4) * 0.5 = 8 N·m.
    cfg = dataclasses.replace(WrenchConfig(), handle_offset_m=0.5)
    wp = WrenchProcessor(cfg)
    wp.tare([reading(0.0, 0.0)] * 20, [reading(0.0, 0.0)] * 20)
    for _ in range(cfg.window_samples):
        out = wp.process(reading(0.0, 3.0), reading(0.0, 3.0))
    assert out.hands_on and out.force_n == 0.0
    out = wp.process(reading(4.0, 3.0), reading(20.0, 3.0))
    assert out.force_n == pytest.approx(24.0)
    assert out.torque_nm == pytest.approx(8.0)
    assert out.hands_on_left and out.hands_on_right and out.hands_on
