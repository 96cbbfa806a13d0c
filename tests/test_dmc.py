"""The dm_env face of the task (training/dmc.py): dm_env's own contract tests, the same episodes as the
Gymnasium env for the same seed, and dm_control's Physics on the fish's own MjData."""

import numpy as np
from absl.testing import absltest
from dm_env import StepType, test_utils

import training  # noqa: F401
from training.dmc import FastStartEnvironment
from training.env import FishFastStartEnv

EPISODE = 50  # control steps: T_max = 1 s at 0.02 s


class FastStartEnvironmentContractTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return FastStartEnvironment("mujoco", seed=0)

    def make_action_sequence(self):  # past the end of an episode, so that LAST -> FIRST is checked
        rng = np.random.default_rng(0)
        for _ in range(EPISODE + 5):
            yield rng.uniform(-1, 1, 5).astype(np.float32)


def _gym_episode(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [(obs, None, False)]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        assert not truncated
        out.append((obs, reward, terminated))
        if terminated:
            break
    return out


def test_same_episodes_as_the_gymnasium_env_for_the_same_seed():
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (2 * EPISODE, 5)).astype(np.float32)
    gym_env, dmc = FishFastStartEnv("mujoco"), FastStartEnvironment("mujoco", seed=3)
    expected = _gym_episode(gym_env, 3, actions) + _gym_episode(gym_env, None, actions)
    got = [dmc.reset()]
    for a in actions:
        got.append(dmc.step(a))
        if got[-1].last():
            break
    got.append(dmc.reset())
    for a in actions:
        got.append(dmc.step(a))
        if got[-1].last():
            break
    assert len(got) == len(expected) == 2 * (EPISODE + 1)
    for ts, (obs, reward, terminated) in zip(got, expected, strict=True):
        np.testing.assert_array_equal(ts.observation, obs)
        if reward is None:
            assert ts.first()
        else:
            assert ts.reward == np.float32(reward)
            assert ts.last() == terminated and ts.discount == (0.0 if terminated else 1.0)
    assert got[EPISODE].step_type is StepType.LAST  # T_max ends the episode as a termination


def test_physics_is_dm_controls_view_of_the_fishs_own_data():
    env = FastStartEnvironment("mujoco", seed=0)
    env.reset()
    physics = env.physics
    assert physics.data.ptr is env.gym_env.physics.data and physics.model.ptr is env.gym_env.physics.model
    env.step(np.ones(5, np.float32))
    assert physics.data.time == env.gym_env.physics.data.time > 0
    np.testing.assert_array_equal(physics.named.data.qpos[:], env.gym_env.physics.data.qpos)


def test_lbm_fidelity_has_the_same_specs_and_steps():
    tiny = {"dx": 0.04, "window": (0.8, 0.8), "sponge": 0.08, "lattice": "D2Q9"}
    lbm, mj = FastStartEnvironment("lbm", seed=0, **tiny), FastStartEnvironment("mujoco")
    assert lbm.observation_spec() == mj.observation_spec() and lbm.action_spec() == mj.action_spec()
    assert lbm.reset().first()
    ts = lbm.step(np.ones(5, np.float32))
    assert ts.mid() and np.isfinite(ts.observation).all()
    assert lbm.physics.data.time == lbm.gym_env.physics.data.time > 0
    lbm.close()
