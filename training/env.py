"""Gymnasium env `FishFastStart-v0`: the fast-start task over a swappable fish physics.

    env = gymnasium.make("FishFastStart-v0", sim="mujoco")              # low fidelity (default)
    env = gymnasium.make("FishFastStart-v0", sim="mujoco", fluid_model="ellipsoid")
    env = gymnasium.make("FishFastStart-v0", sim="lbm", ...)            # high fidelity

The task and the spaces exist once, here and in `training.task`, so every fidelity has identical
observation and action spaces (what `SAC.load(path, env=...)` needs to fine-tune across fidelities).
Reset: the fish starts straight and at rest at the origin with heading uniform in [-pi, pi] and an
escape direction uniform in [-pi, pi] relative to it; `heading=` / `escape_direction=` (rad, world)
fix either, and `reset(options={"heading": ..., "escape_direction": ...})` sets them for one episode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from fidelity import make_physics
from fidelity.base import FishState
from training.task import ACTION_SIZE, FastStartTask, TaskConfig, observation_bounds


def observation_space() -> gym.spaces.Box:
    """The 17-D state of the paper (training.task.OBSERVATION), the same for every fidelity."""
    return gym.spaces.Box(*observation_bounds(), dtype=np.float32)


def action_space() -> gym.spaces.Box:
    """Joint targets as fractions of the joint range, head to tail."""
    return gym.spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)


class FishFastStartEnv(gym.Env):
    """Fast-start task; `sim` names the fidelity, remaining keyword arguments configure it."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, sim: str = "mujoco", render_mode: str | None = None, heading: float | None = None,
                 escape_direction: float | None = None, task: TaskConfig = TaskConfig(),
                 render_size: tuple[int, int] = (640, 480), camera: str = "top", **fidelity_options):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.sim = sim
        self.physics = make_physics(sim, **fidelity_options)
        self.task = FastStartTask(task)
        self.render_mode = render_mode
        self.render_size = render_size
        self.camera = camera
        self._fixed = {"heading": heading, "escape_direction": escape_direction}
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.physics.control_dt)}
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.state: FishState | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = {**self._fixed, **{k: v for k, v in (options or {}).items() if v is not None}}
        unknown = set(options) - set(self._fixed)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; use 'heading', 'escape_direction'")
        heading, escape = self.task.draw_episode(self.np_random, options["heading"],
                                                 options["escape_direction"])
        self.state = self.physics.reset(seed=seed, heading=heading)
        self.task.reset_episode(self.state, escape)
        return self.task.observe(self.state), self._info({})

    def step(self, action):
        targets = self.task.action_to_targets(action)
        self.state = self.physics.step(targets)
        reward, terms = self.task.update(self.state)
        # T_max ends the task (its last step pays the terminal reward w3): a termination, not a time-limit
        # truncation, so SAC does not bootstrap past it
        return self.task.observe(self.state), reward, self.task.done, False, self._info(terms)

    def _info(self, terms: dict) -> dict:
        return {"phi": self.task.phi, "stage": self.task.stage, "stage_switch_step": self.task.switch_step,
                "r_turn": 0.0, "r_accel": 0.0, "r_penalty": 0.0, "r_terminal": 0.0, **terms}

    def render(self):
        if self.render_mode == "rgb_array":
            width, height = self.render_size
            return self.physics.render(width, height, camera=self.camera)
        return None

    def close(self):
        self.physics.close()
