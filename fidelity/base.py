"""The interface every fidelity implements: `FishPhysics` advances the fish, `FishState` describes it.

The task and the env read `FishState` only, never a backend's internals, so a new fluid model plugs in
without touching them (dm_control's Physics/Task split, brax's swappable pipelines).

Conventions: SI units, world frame, planar swimming in the x-y plane. Heading is the yaw of the head
link's forward axis (+x of the head frame) measured counter-clockwise from world +x, in radians.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FishState:
    """Kinematic state of the fish at one instant (float64, SI units, world frame).

    time:       s since reset.
    com_pos:    (2,) m, centre of mass of the whole fish (x, y).
    com_vel:    (2,) m/s, centre-of-mass velocity.
    head_pos:   (2,) m, origin of the head link (its nose point).
    heading:    rad, yaw of the head link, in (-pi, pi].
    yaw_rate:   rad/s, angular velocity of the head link about +z.
    joint_pos:  (n_joints,) rad, actuated yaw hinges, head to tail; positive turns the following link
                counter-clockwise (about +z) relative to the preceding one, which swings the tail towards
                the preceding link's -y side (the tail points along -x).
    joint_vel:  (n_joints,) rad/s.
    link_pos:   (n_links, 3) m, origin of each link frame, head first.
    link_quat:  (n_links, 4) world orientation of each link frame, (w, x, y, z).
    """

    time: float
    com_pos: np.ndarray
    com_vel: np.ndarray
    head_pos: np.ndarray
    heading: float
    yaw_rate: float
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    link_pos: np.ndarray
    link_quat: np.ndarray

    def body_frame(self, world_vec: np.ndarray) -> np.ndarray:
        """Express a world-frame planar vector in the head (body) frame."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        x, y = world_vec
        return np.array([c * x + s * y, -s * x + c * y])


def substep_count(control_dt: float, physics_dt: float) -> int:
    """Number of physics steps per control step; refuses a control step that is not a whole multiple."""
    if physics_dt <= 0 or control_dt <= 0:
        raise ValueError(f"time steps must be positive, got control_dt={control_dt}, physics_dt={physics_dt}")
    n = round(control_dt / physics_dt)
    if n < 1 or abs(n * physics_dt - control_dt) > 1e-9 * control_dt:
        raise ValueError(
            f"control_dt={control_dt} s is not a whole multiple of physics_dt={physics_dt} s; "
            "choose a control step equal to an integer number of physics steps"
        )
    return n


class FishPhysics(abc.ABC):
    """One fidelity of the fish-in-water simulation.

    `step` advances exactly one control step (`control_dt`, a whole number of `physics_dt` steps) with
    the joint targets held constant; the joint servo turns targets into torques at every physics step.
    """

    physics_dt: float  # s
    control_dt: float  # s
    n_joints: int

    @abc.abstractmethod
    def reset(self, seed: int | None = None, heading: float = 0.0) -> FishState:
        """Put the fish straight and at rest at the start position, head along `heading` (rad, world)."""

    @abc.abstractmethod
    def step(self, joint_targets: np.ndarray) -> FishState:
        """Hold `joint_targets` (rad, clipped to the joint range) for one control step; return the state."""

    @abc.abstractmethod
    def state(self) -> FishState:
        """The current state."""

    @abc.abstractmethod
    def render(self, width: int = 640, height: int = 480, camera: str = "top") -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of the current state."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release renderers, GPU memory, files."""
