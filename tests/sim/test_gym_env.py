"""The Gymnasium environment (SPEC 16.1) on real PyBullet physics: the checker, seeds, the
velocity and admittance actions behind the safety layer, the lidar gate and bad keywords.

Episodes are a few simulated seconds (`Scenario.with_duration`), so the file stays short.
"""

from __future__ import annotations

import collections

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from walker.errors import ConfigError, ScenarioError  # noqa: E402
from walker.sim.gym_env import ENV_ID, RollatorEnv  # noqa: E402
from walker.sim.scenario import find_scenario  # noqa: E402

OPEN = "forward-medium"  # open hall, the user pushes 14 N straight ahead, no exit region


def short(name: str, duration_s: float):
    return find_scenario(name).with_duration(duration_s)


def run(env: RollatorEnv, actions) -> tuple[list, list[float], list[dict]]:
    """Step through `actions` (or until the episode ends): observations, rewards, infos."""
    observations, rewards, infos = [], [], []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return observations, rewards, infos


# The damping action is in physical units (N·s/m, N·m·s) on purpose, not normalised to [-1, 1];
# the checker only recommends normalising.
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.parametrize("action", ["velocity", "admittance"])
def test_the_environment_passes_the_gymnasium_checker_through_make(action):
    # gymnasium's "module:id" form imports the module, which registers the environment.
    env = gymnasium.make("walker.sim.gym_env:Rollator-v0", scenario=short(OPEN, 3.0),
                         action=action, render_mode="rgb_array")
    try:
        check_env(env.unwrapped)
        obs, _ = env.reset(seed=0)
        assert obs in env.observation_space
        image = env.render()
        assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    finally:
        env.close()
        env.close()  # closing twice is allowed


def test_the_namespaced_id_makes_the_same_environment():
    env = gymnasium.make(ENV_ID, scenario="t-junction")
    try:
        assert isinstance(env.unwrapped, RollatorEnv)
        assert env.unwrapped.scenario.name == "t-junction-left"  # t-junction is its alias
        assert env.unwrapped.scenario.success.exit == "left_exit"
    finally:
        env.close()


def test_the_same_seed_and_actions_give_bit_identical_episodes_and_another_seed_differs():
    env = RollatorEnv(short(OPEN, 2.0))
    space = env.action_space
    space.seed(5)
    actions = [space.sample() for _ in range(100)]
    try:
        episodes = []
        for seed in (11, 11, 12):
            obs, _ = env.reset(seed=seed)
            observations, rewards, _ = run(env, actions)
            episodes.append(([obs, *observations], rewards))
    finally:
        env.close()
    (obs_a, rew_a), (obs_b, rew_b), (obs_c, _) = episodes
    assert len(obs_a) == len(obs_b) == 101
    assert rew_a == rew_b
    for a, b in zip(obs_a, obs_b, strict=True):
        for key in a:
            assert np.array_equal(a[key], b[key]), key
    # Another seed: other sensor noise, so other wrenches at once.
    assert not np.array_equal(obs_a[0]["left_wrench"], obs_c[0]["left_wrench"])


def test_the_first_observation_follows_the_tare_and_each_step_is_one_control_cycle():
    env = RollatorEnv(short(OPEN, 2.0))
    try:
        _, info = env.reset(seed=0)
        assert info["t_s"] == pytest.approx(0.25)  # the harness's tare, hands off
        _, _, infos = run(env, [np.zeros(2)] * 10)
        for k, step in enumerate(infos, start=26):
            # The first physics step (1/240 s) at or after the deadline k / 100 s.
            assert 0.0 <= step["t_s"] - k / 100 < 1 / 240 + 1e-9
    finally:
        env.close()


def test_pushing_forward_with_a_velocity_action_moves_the_robot_forward_with_progress():
    env = RollatorEnv(short(OPEN, 4.0))
    try:
        _, info = env.reset(seed=0)
        x0 = info["pose"][0]
        _, rewards, infos = run(env, [np.array([0.5, 0.0])] * 1000)
    finally:
        env.close()
    assert infos[-1]["pose"][0] - x0 > 1.0  # about 3.5 s at 0.5 m/s once the user holds on
    progress = sum(i["reward_terms"]["progress"] for i in infos)
    assert progress > 1.0
    assert sum(rewards) > 0
    assert infos[-1]["collisions"] == 0


def test_a_velocity_action_into_a_wall_is_stopped_by_the_shield():
    env = RollatorEnv(short("push-into-wall-25n-0deg", 5.0))
    try:
        _, info = env.reset(seed=0)
        x0 = info["pose"][0]
        _, _, infos = run(env, [np.array([1.0, 0.0])] * 1000)  # full speed at the wall
    finally:
        env.close()
    reasons = collections.Counter(i["shield"] for i in infos)
    assert infos[-1]["collisions"] == 0
    assert reasons["stop"] > 50, reasons
    assert infos[-1]["pose"][0] - x0 > 1.0  # it did drive up to the wall
    assert min(i["clearance_m"] for i in infos) > 0.05


def forward_travel(action: str, a: np.ndarray, duration_s: float = 4.0) -> tuple[float, float]:
    """(distance the robot moved along x, summed progress) holding one action."""
    env = RollatorEnv(short(OPEN, duration_s), action=action)
    try:
        _, info = env.reset(seed=0)
        _, _, infos = run(env, [a] * 1000)
    finally:
        env.close()
    return (infos[-1]["pose"][0] - info["pose"][0],
            sum(i["reward_terms"]["progress"] for i in infos))


def test_the_admittance_action_moves_the_robot_when_the_user_pushes():
    moved, progress = forward_travel("admittance", np.array([33.33, 9.34]))  # identified
    assert moved > 0.5 and progress > 0.5
    # The same push against a heavier damping: slower.
    heavy, _ = forward_travel("admittance", np.array([200.0, 9.34]))
    assert 0 < heavy < 0.5 * moved


def test_a_lidar_dropout_shows_in_scan_age_and_fires_the_stale_lidar_gate():
    env = RollatorEnv(short("lidar-stale-1s", 4.6))  # no scan from 4.0 s on
    try:
        env.reset(seed=0)
        observations, _, infos = run(env, [np.array([0.5, 0.0])] * 1000)
    finally:
        env.close()
    t = np.array([i["t_s"] for i in infos])
    age = np.array([o["scan_age_s"][0] for o in observations])
    gated = np.array([i["gate"] == "lidar_stale" for i in infos])
    assert age[t < 3.9].max() <= 0.03  # a scan every 25 ms
    assert age[-1] > 0.5
    assert gated.any() and np.all(age[gated] > 0.15)
    assert abs(observations[-1]["odometry"][3]) < 0.05  # no forward motion on a stale lidar


def test_randomise_user_draws_a_user_per_seed():
    sc = short(OPEN, 1.0)
    env = RollatorEnv(sc, randomise_user=True)
    try:
        env.reset(seed=0)
        assert env.sim.scenario.user == sc.user  # seed 0 keeps the scripted user
        env.reset(seed=3)
        drawn = env.sim.scenario.user
        assert drawn != sc.user
        env.reset(seed=3)
        assert env.sim.scenario.user == drawn
    finally:
        env.close()


def test_bad_keywords_raise_one_clear_error():
    with pytest.raises(ScenarioError, match="unknown scenario 'no-such-place'"):
        RollatorEnv("no-such-place")
    with pytest.raises(ScenarioError, match="unknown scenario"):
        gymnasium.make(ENV_ID, scenario="no-such-place")
    with pytest.raises(ConfigError, match="unknown action mode 'torque'"):
        RollatorEnv(OPEN, action="torque")
    with pytest.raises(ConfigError, match="render_mode"):
        RollatorEnv(OPEN, render_mode="human")
    with pytest.raises(ConfigError, match="effort_weight"):
        RollatorEnv(OPEN, effort_weight=-1.0)
