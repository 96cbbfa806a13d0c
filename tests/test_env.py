"""The Gymnasium env: both env checkers, spaces, reset options, determinism, info, render."""

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import training  # noqa: F401


@pytest.fixture
def env():
    e = gymnasium.make("FishFastStart-v0", render_mode="rgb_array", render_size=(64, 48))
    yield e
    e.close()


def test_gymnasium_check_env(env):
    gym_check_env(env.unwrapped)


def test_sb3_check_env(env):
    sb3_check_env(env.unwrapped, warn=False)


def test_spaces(env):
    assert env.observation_space.shape == (17,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (5,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)


def rollout(seed, n=50):
    e = gymnasium.make("FishFastStart-v0")
    obs, _ = e.reset(seed=seed)
    e.action_space.seed(seed)
    traj = [obs]
    for _ in range(n):
        obs, *_ = e.step(e.action_space.sample())
        traj.append(obs)
    return np.array(traj)


def test_deterministic_for_a_seed():
    assert np.array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3)[0], rollout(4)[0])


def test_reset_options_and_episode_length(env):
    obs, info = env.reset(seed=0, options={"heading": math.pi / 2, "escape_direction": math.pi})
    assert env.unwrapped.state.heading == pytest.approx(math.pi / 2)
    assert np.allclose(obs[0:2], [0.0, 1.0], atol=1e-6)  # target 90 deg to the left
    assert info["phi"] == pytest.approx(math.pi / 2) and info["stage"] == 1
    steps, terminated = 0, False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        assert not truncated
    assert steps == 50
    assert {"r_turn", "r_accel", "r_penalty", "r_terminal", "stage_switch_step"} <= set(info)
    total = info["r_turn"] + info["r_accel"] + info["r_penalty"] + info["r_terminal"]
    assert reward == pytest.approx(total)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"target": 1.0})


def test_nan_action_raises(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0, 0, 0, 0], dtype=np.float32))


def test_unknown_sim_lists_choices():
    with pytest.raises(ValueError, match="mujoco"):
        gymnasium.make("FishFastStart-v0", sim="cfd")


def test_render_rgb_array(env):
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 0  # not a blank image
