"""The C-start fast-start task of the paper: observation (Eq. 5), action scaling, two-stage reward (Eqs. 1-4).

Reads `FishState` only, so it is the same for every fidelity.

Stages. Stage I (turning) rewards the reduction of the heading error phi = wrap(escape - heading):
r_I = w1 (|phi_{t-1}| - |phi_t|). The fish enters Stage II (acceleration) on the first control step at
which phi changes sign through zero (phi_t * phi_{t-1} < 0 and |phi_t| + |phi_{t-1}| < pi, so that a
jump across +-pi behind the fish is not a crossing); that step is still rewarded as Stage I. Stage II
rewards r_II = w2 (v . p) - w4 |v - (v . p) p| with v the centre-of-mass velocity (m/s) and p the unit
escape direction (world frame); the lateral term w4 is not the paper's (0 there and by default): it pays
for swimming along the goal rather than across it, which the paper's steady-state direction error
measures (docs/evaluation.md). Every step pays -w0 |Jdot|^2 (rad/s), and the last step adds
w3 (X_T - X_0) . p with X the centre-of-mass position (m).

Observation (Eq. 5): the 17 float32 values of `OBSERVATION`, one row per field (name, size, bounds,
unit, meaning), which also gives `observe` its slices and the env its observation space.
Action: 5 values in [-1, 1] scaled to joint targets a * 60 deg (clipped to [-1, 1] first).
Episode: the task draws the fish's start heading and the escape direction (`draw_episode`, as dm_control's
`Task.initialize_episode`) unless the caller fixes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fidelity.base import FishState
from fidelity.body import all_finite, wrap_angle


@dataclass(frozen=True)
class ObservationField:
    """One field of the observation: `size` values within [low, high] (unit; "" for none)."""

    name: str
    size: int
    low: float
    high: float
    unit: str
    meaning: str


OBSERVATION = (
    ObservationField("p", 2, -1.0, 1.0, "", "unit escape direction in the head frame (x forward, y left)"),
    ObservationField("omega", 1, -math.inf, math.inf, "rad/s", "yaw rate of the head link"),
    ObservationField("v", 2, -math.inf, math.inf, "m/s", "centre-of-mass velocity in the head frame"),
    ObservationField("J", 5, -math.pi, math.pi, "rad", "joint angles, head to tail"),
    ObservationField("Jdot", 5, -math.inf, math.inf, "rad/s", "joint velocities, head to tail"),
    ObservationField("tau", 1, 0.0, 1.0, "", "stage-time progress: t / T_max in Stage I, (t - t_switch) / "
                     "(T_max - t_switch) in Stage II, which reaches 1 at the episode's end"),
    ObservationField("sigma", 1, 0.0, 1.0, "", "stage flag: 0 in Stage I, 1 in Stage II"),
)
OBS_SIZE = sum(f.size for f in OBSERVATION)
ACTION_SIZE = 5


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for f in OBSERVATION:
        out[f.name], start = slice(start, start + f.size), start + f.size
    return out


OBS_SLICE = _slices()  # field name -> its slice of the observation


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays of the observation, from `OBSERVATION`."""
    low = np.concatenate([np.full(f.size, f.low) for f in OBSERVATION]).astype(np.float32)
    high = np.concatenate([np.full(f.size, f.high) for f in OBSERVATION]).astype(np.float32)
    return low, high


@dataclass(frozen=True)
class RewardWeights:
    """[w0, w1, w2, w3] of Eqs. 1-4 (paper: 0.005, 5, 10, 10) and the lateral weight w4 (not in the paper).
    A run's `reward:` section in config.yaml."""

    w0: float = 0.005  # joint-velocity penalty, per (rad/s)^2
    w1: float = 5.0  # Stage I heading-error reduction, per rad
    w2: float = 10.0  # Stage II velocity along the escape direction, per m/s
    w3: float = 10.0  # terminal displacement along the escape direction, per m
    w4: float = 0.0  # Stage II CoM speed across the escape direction, per m/s (paper: none)


@dataclass(frozen=True)
class TaskConfig:
    weights: RewardWeights = field(default_factory=RewardWeights)
    max_steps: int = 50  # T_max, control steps per episode
    joint_range: float = math.radians(60.0)  # rad, action +-1 maps to +-joint_range


class FastStartTask:
    """Tracks one episode: stage, reward terms, observation."""

    def __init__(self, config: TaskConfig = TaskConfig()):
        self.config = config
        self.reset_episode(None, 0.0)

    def reset_episode(self, state: FishState | None, escape_direction: float) -> None:
        """Start an episode from `state` towards `escape_direction` (rad, world)."""
        self.escape_direction = wrap_angle(escape_direction)
        self.p = np.array([math.cos(self.escape_direction), math.sin(self.escape_direction)])
        self.steps = 0
        self.stage = 1
        self.switch_step: int | None = None
        self.start_com = None if state is None else state.com_pos.copy()
        self.phi = 0.0 if state is None else self.heading_error(state)

    def heading_error(self, state: FishState) -> float:
        """phi (rad): escape direction minus head heading, wrapped to (-pi, pi]."""
        return wrap_angle(self.escape_direction - state.heading)

    def action_to_targets(self, action: np.ndarray) -> np.ndarray:
        """Normalized action in [-1, 1]^5 -> joint targets (rad). NaN/inf raise ValueError."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_SIZE,):
            raise ValueError(f"action must have shape ({ACTION_SIZE},), got {a.shape}")
        if not all_finite(a):
            raise ValueError(f"action contains NaN or inf: {a}; actions must be finite values in [-1, 1]")
        return np.minimum(np.maximum(a, -1.0), 1.0) * self.config.joint_range

    def update(self, state: FishState) -> tuple[float, dict]:
        """Advance the episode by one control step that ended in `state`; return (reward, terms)."""
        w = self.config.weights
        self.steps += 1
        phi = self.heading_error(state)
        r_turn = r_accel = r_terminal = 0.0
        if self.stage == 1:
            r_turn = w.w1 * (abs(self.phi) - abs(phi))
            if phi * self.phi < 0 and abs(phi) + abs(self.phi) < math.pi:
                self.stage, self.switch_step = 2, self.steps
        else:
            along = float(state.com_vel @ self.p)
            r_accel = w.w2 * along - w.w4 * float(np.linalg.norm(state.com_vel - along * self.p))
        r_penalty = -w.w0 * float(state.joint_vel @ state.joint_vel)
        if self.done:
            r_terminal = w.w3 * float((state.com_pos - self.start_com) @ self.p)
        self.phi = phi
        terms = {"r_turn": r_turn, "r_accel": r_accel, "r_penalty": r_penalty, "r_terminal": r_terminal,
                 "phi": phi, "stage": self.stage, "stage_switch_step": self.switch_step}
        return r_turn + r_accel + r_penalty + r_terminal, terms

    @property
    def done(self) -> bool:
        return self.steps >= self.config.max_steps

    def stage_progress(self) -> float:
        t_max = self.config.max_steps
        if self.stage == 1:
            return self.steps / t_max
        return (self.steps - self.switch_step) / max(t_max - self.switch_step, 1)

    def observe(self, state: FishState) -> np.ndarray:
        """The observation of Eq. 5 (`OBSERVATION`'s fields)."""
        phi = self.heading_error(state)
        values = {"p": (math.cos(phi), math.sin(phi)),  # p in the head frame lies at angle phi from its x
                  "omega": state.yaw_rate, "v": state.body_frame(state.com_vel), "J": state.joint_pos,
                  "Jdot": state.joint_vel, "tau": self.stage_progress(), "sigma": float(self.stage == 2)}
        obs = np.empty(OBS_SIZE, dtype=np.float32)
        for name, value in values.items():
            obs[OBS_SLICE[name]] = value
        return obs

    @staticmethod
    def draw_episode(rng: np.random.Generator, heading: float | None = None,
                     escape_direction: float | None = None) -> tuple[float, float]:
        """The episode's start heading and escape direction (rad, world): those given, the rest drawn,
        the heading uniform in [-pi, pi] and the escape direction uniform in [-pi, pi] relative to it."""
        if heading is None:
            heading = rng.uniform(-math.pi, math.pi)
        if escape_direction is None:
            escape_direction = heading + rng.uniform(-math.pi, math.pi)
        return float(heading), float(escape_direction)
