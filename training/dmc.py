"""The fast-start task as a `dm_env.Environment`, for users who drive tasks the dm_control way.

    from training.dmc import FastStartEnvironment
    env = FastStartEnvironment(sim="mujoco", seed=0)      # or sim="lbm", resolution="refined", ...
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step(policy(timestep.observation))
    env.physics.named.data.qpos                         # dm_control's Physics on the fish's own MjData

One task implementation: this adapts the Gymnasium env `FishFastStart-v0` (training/env.py), so rewards,
observations and episode ends are the same for the same seed. The episode ends when the task says so,
T_max included, as a termination (the Gymnasium env's `terminated`, never `truncated`): the last time step
has discount 0. The specs are the Gymnasium spaces (float32; the observation bounds, infinite where the
state is unbounded). `seed` seeds the first reset; later resets continue that generator, as Gymnasium's do.
"""

from __future__ import annotations

import dm_env
import numpy as np
from dm_env import specs

from training.env import FishFastStartEnv


class FastStartEnvironment(dm_env.Environment):
    """`FishFastStartEnv(sim, **options)` behind dm_env's interface (module doc)."""

    def __init__(self, sim: str = "mujoco", seed: int | None = None, **options):
        self.gym_env = FishFastStartEnv(sim=sim, **options)
        self._seed = seed
        self._needs_reset = True

    @property
    def physics(self):
        """dm_control's `mujoco.Physics` on the fidelity's own MjModel and MjData (FishBody.dm_physics:
        shared, not copied; it sees every step, and what it writes the fish feels)."""
        return self.gym_env.physics.dm_physics

    def reset(self) -> dm_env.TimeStep:
        observation, _ = self.gym_env.reset(seed=self._seed)
        self._seed = None  # later episodes continue the generator
        self._needs_reset = False
        return dm_env.restart(observation)

    def step(self, action) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        observation, reward, terminated, truncated, _ = self.gym_env.step(np.asarray(action, np.float32))
        reward = np.float32(reward)
        if terminated:
            self._needs_reset = True
            return dm_env.termination(reward, observation)
        if truncated:
            self._needs_reset = True
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def observation_spec(self) -> specs.BoundedArray:
        space = self.gym_env.observation_space
        return specs.BoundedArray(space.shape, space.dtype, space.low, space.high, name="observation")

    def action_spec(self) -> specs.BoundedArray:
        space = self.gym_env.action_space
        return specs.BoundedArray(space.shape, space.dtype, space.low, space.high, name="action")

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float32, name="reward")

    def close(self) -> None:
        self.gym_env.close()
