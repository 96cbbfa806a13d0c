"""Run one episode of a controller in the env and record it as a `Trajectory` (control rate, world frame)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from fidelity.base import FishState
from fidelity.body import BODY_LENGTH
from models.controller import Controller
from transfer.metrics import Trajectory
from transfer.protocol import TrialSpec


@dataclass(frozen=True)
class Episode:
    """A recorded episode: the trajectory, the actions sent (n_steps, 5) and the summed reward."""

    trajectory: Trajectory
    actions: np.ndarray
    episode_return: float
    stage_switch_step: int | None


def midline(state: FishState, body_length: float) -> np.ndarray:
    """(n_links + 1, 2) m: the link origins (nose first) and the tail tip, which lies behind the last link's
    origin along that link's axis by what the nose-to-last-joint chain leaves of `body_length`."""
    joints = np.asarray(state.link_pos)[:, :2]
    w, _, _, z = np.asarray(state.link_quat)[-1]
    yaw = 2.0 * np.arctan2(z, w)
    tail_len = body_length - np.sum(np.linalg.norm(np.diff(joints, axis=0), axis=1))
    return np.vstack([joints, joints[-1] - tail_len * np.array([np.cos(yaw), np.sin(yaw)])])


def trajectory_from_states(states: list[FishState], stages: list[int], target: float,
                           body_length: float) -> Trajectory:
    """Stack FishStates (reset state first) and the stage at each of them into a Trajectory."""
    return Trajectory(
        time=np.array([s.time for s in states]),
        com_pos=np.array([s.com_pos for s in states]),
        com_vel=np.array([s.com_vel for s in states]),
        heading=np.array([s.heading for s in states]),
        yaw_rate=np.array([s.yaw_rate for s in states]),
        stage=np.array(stages, dtype=int),
        target=float(target),
        midline=np.array([midline(s, body_length) for s in states]),
        joint_pos=np.array([s.joint_pos for s in states]),
    )


def run_episode(env: gym.Env, controller: Controller, spec: TrialSpec, max_steps: int | None = None,
                on_step: Callable[[gym.Env, list[FishState]], None] | None = None,
                body_length: float = BODY_LENGTH) -> Episode:
    """Reset `env` to `spec`, run `controller` deterministically until the episode ends (or `max_steps`).

    `on_step(env, states)` is called after the reset and after every step (e.g. to grab video frames).
    """
    options = {"heading": spec.heading, "escape_direction": spec.escape_direction}
    obs, _ = env.reset(seed=spec.seed, options=options)
    controller.reset()
    states, stages, actions = [env.unwrapped.state], [1], []
    total, switch, done = 0.0, None, False
    if on_step is not None:
        on_step(env, states)
    while not done and (max_steps is None or len(actions) < max_steps):
        action, _ = controller.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        states.append(env.unwrapped.state)
        stages.append(int(info["stage"]))
        actions.append(np.asarray(action, dtype=np.float64))
        total += float(reward)
        switch = info["stage_switch_step"]
        done = terminated or truncated
        if on_step is not None:
            on_step(env, states)
    trajectory = trajectory_from_states(states, stages, spec.escape_direction, body_length)
    return Episode(trajectory, np.array(actions), total, switch)
