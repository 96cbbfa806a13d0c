"""The one episode loop: a controller run in the fast-start env from a given start, recorded as a `Trajectory`
(control rate, world frame). Training's periodic evaluation, the paper's protocol (`evaluation`), the
videos and the calibration recordings all run their episodes through `run_episode`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from fidelity.base import FishState
from fidelity.body import BODY_LENGTH
from models.controller import Controller


@dataclass(frozen=True)
class Trajectory:
    """One episode sampled at the control rate, the reset state first (N samples, world frame, SI).

    time:      (N,) s.
    com_pos:   (N, 2) m, centre of mass.
    com_vel:   (N, 2) m/s.
    heading:   (N,) rad, yaw of the head link.
    yaw_rate:  (N,) rad/s, head link angular velocity about +z.
    stage:     (N,) int, 1 (turning) or 2 (acceleration) at each sample.
    target:    rad, escape direction (world).
    midline:   (N, n_points, 2) m, body midline nose to tail tip (for body outlines; may be empty).
    joint_pos: (N, n_joints) rad (may be empty).
    """

    time: np.ndarray
    com_pos: np.ndarray
    com_vel: np.ndarray
    heading: np.ndarray
    yaw_rate: np.ndarray
    stage: np.ndarray
    target: float
    midline: np.ndarray
    joint_pos: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.time)
        if n < 2:
            raise ValueError(f"a trajectory needs at least 2 samples, got {n}")
        for name in ("com_pos", "com_vel", "heading", "yaw_rate", "stage"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"Trajectory.{name} has {len(getattr(self, name))} samples, time has {n}")

    @property
    def target_unit(self) -> np.ndarray:
        """Unit vector p along the escape direction (world)."""
        return np.array([math.cos(self.target), math.sin(self.target)])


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


def run_episode(env: gym.Env, controller: Controller, heading: float, escape_direction: float,
                seed: int | None = None, max_steps: int | None = None,
                on_step: Callable[[gym.Env, list[FishState]], None] | None = None,
                body_length: float = BODY_LENGTH) -> Episode:
    """Reset `env` to `heading` and `escape_direction` (rad, world frame; `seed` to `env.reset`, None keeps
    its generator running), run `controller` deterministically until the episode ends (or `max_steps`).

    `on_step(env, states)` is called after the reset and after every step (e.g. to grab video frames).
    """
    options = {"heading": heading, "escape_direction": escape_direction}
    obs, _ = env.reset(seed=seed, options=options)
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
    trajectory = trajectory_from_states(states, stages, escape_direction, body_length)
    return Episode(trajectory, np.array(actions), total, switch)
