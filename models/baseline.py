"""Baseline: a closed-loop two-stage C-start of the Su et al. family (DESIGN.md §6), for comparison with SAC.

The law, per 0.02 s control step, from the observation only (heading error phi = atan2(p_y, p_x), rad, the
escape direction seen from the head, positive = to the left; commanded turn theta_c = phi at the first
step of the episode; x = |theta_c| / pi in [0, 1]; side s = +1 for a left turn, -1 for a right one):

1. Stage 1, unilateral C-bend towards the target. Joint i (0 = head) is driven to
   s * LEFT_BEND * A(x) * w_i(k(x)) of the joint range, with w_i(k) = ((i + 1) / 5)^k (k = 0 bends all
   joints equally, a large k only the tail). Amplitude A and distribution exponent k are interpolated
   linearly in x between their values for a zero and a 180° turn, so the bend grows and spreads towards
   the head with the commanded turn. Heading feedback ends the stage when the remaining error s * phi
   drops below lead(x) * |theta_c| (the turn the flip and the straightening still add), or after
   `stage1_max_s`.
2. Stage 2, contralateral tail flip: -s * LEFT_BEND * flip_amp * w_i(flip_shape) for `flip_s` seconds.
3. Stage 3, straighten and glide with heading hold: a small bend proportional to the heading error,
   LEFT_BEND * clip(hold_gain * phi, +-hold_max) * w_i(k(x)).

Every command is clipped to the joint range and rate-limited to the servo speed (300°/s: 6° per 0.02 s
step), starting from the measured joint angles, so the baseline respects the robot's limits by itself.
Parameters live in models/baseline.yaml (written by evaluation/calibrate_baseline.py).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import yaml

from models.controller import Controller, ControllerError

PARAMS_YAML = Path(__file__).with_name("baseline.yaml")
# Joint sign that bends the body into a C concave to the left (tail swung to the +y side of the head),
# which rotates the head counter-clockwise: with MuJoCo's hinge convention (child link rotated
# counter-clockwise for a positive angle, links trailing along -x) that is a negative angle.
LEFT_BEND = -1.0
N_JOINTS = 5


@dataclass(frozen=True)
class BaselineParams:
    """Tunable parameters; amplitudes are fractions of the joint range, pairs are (0° turn, 180° turn)."""

    bend_amp: tuple[float, float] = (0.6, 1.0)  # Stage 1 bend amplitude A
    bend_shape: tuple[float, float] = (1.0, 0.0)  # Stage 1 distribution exponent k (0 = uniform)
    switch_lead: tuple[float, float] = (0.0, 0.3)  # fraction of the commanded turn left when Stage 1 ends
    stage1_max_s: float = 0.5  # s, Stage 1 time limit
    flip_amp: float = 1.0  # Stage 2 contralateral amplitude
    flip_shape: float = 1.0  # Stage 2 distribution exponent
    flip_s: float = 0.1  # s, Stage 2 duration
    hold_gain: float = 1.0  # per rad of heading error, Stage 3
    hold_max: float = 0.5  # Stage 3 bend limit

    def __post_init__(self) -> None:
        for name in ("bend_amp", "switch_lead"):
            lo, hi = getattr(self, name)
            if not (0.0 <= lo <= 1.0 and 0.0 <= hi <= 1.0):
                raise ValueError(f"baseline {name}={getattr(self, name)} must lie in [0, 1]")
        if not (0.0 <= self.flip_amp <= 1.0 and 0.0 <= self.hold_max <= 1.0):
            raise ValueError("baseline flip_amp and hold_max must lie in [0, 1] (fractions of the range)")
        if min(self.bend_shape) < 0 or self.flip_shape < 0:
            raise ValueError("baseline distribution exponents bend_shape and flip_shape must be >= 0")
        if self.stage1_max_s <= 0 or self.flip_s < 0 or self.hold_gain < 0:
            raise ValueError("baseline stage1_max_s must be > 0, flip_s and hold_gain >= 0")

    @classmethod
    def from_yaml(cls, path: str | Path = PARAMS_YAML) -> BaselineParams:
        """Read the `params:` mapping of a calibration file; unknown keys are an error."""
        doc = yaml.safe_load(Path(path).read_text())
        if not isinstance(doc, dict) or not isinstance(doc.get("params"), dict):
            raise ControllerError(f"{path} has no 'params:' mapping; give a YAML written by "
                                  "python -m evaluation.calibrate_baseline")
        data = doc["params"]
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ControllerError(f"{path}: unknown baseline parameters {sorted(unknown)}; "
                                  f"known: {sorted(known)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def _lerp(pair: tuple[float, float], x: float) -> float:
    return pair[0] + (pair[1] - pair[0]) * x


def distribution(k: float) -> np.ndarray:
    """(5,) weights ((i + 1) / 5)^k over the joints head to tail, 1 at the tail."""
    return ((np.arange(N_JOINTS) + 1) / N_JOINTS) ** k


class BaselineController(Controller):
    """The two-stage C-start law above; stateful within an episode (call `reset()` between episodes).

    joint_range: rad, the action scale (action = target / joint_range); max_speed: rad/s, servo limit;
    control_dt: s.
    """

    def __init__(self, params: BaselineParams, joint_range: float, max_speed: float, control_dt: float):
        self.params = params
        self.joint_range = joint_range
        self.control_dt = control_dt
        self.max_step = max_speed * control_dt / joint_range  # action units per control step
        self.name = "baseline"
        self.reset()

    @classmethod
    def for_env(cls, env, params: BaselineParams | None = None) -> BaselineController:
        """Limits and control step from the env's physics; parameters from models/baseline.yaml by default."""
        physics = env.unwrapped.physics
        return cls(params or BaselineParams.from_yaml(), physics.servo.joint_range, physics.servo.max_speed,
                   physics.control_dt)

    def reset(self) -> None:
        self._turn: float | None = None  # rad, commanded turn theta_c
        self._stage = 1
        self._stage_steps = 0
        self._cmd = np.zeros(N_JOINTS)

    @property
    def stage(self) -> int:
        """The controller's own stage, 1 (bend), 2 (flip) or 3 (glide with heading hold)."""
        return self._stage

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 1:
            raise ValueError(f"the baseline runs one env at a time: obs must be 1-D, got shape {obs.shape}")
        if episode_start is not None and np.any(episode_start):
            self.reset()
        phi = math.atan2(obs[1], obs[0])
        if self._turn is None:
            self._turn = phi
            self._cmd = np.clip(obs[5:10] / self.joint_range, -1.0, 1.0)
        target = self._target(phi)
        self._cmd = np.clip(self._cmd + np.clip(target - self._cmd, -self.max_step, self.max_step), -1.0, 1.0)
        return self._cmd.astype(np.float32), state

    def _target(self, phi: float) -> np.ndarray:
        """Unrate-limited joint targets (fractions of the joint range) for this step; advances the stages."""
        p = self.params
        side = 1.0 if self._turn >= 0 else -1.0
        x = min(abs(self._turn) / math.pi, 1.0)
        elapsed = self._stage_steps * self.control_dt
        turned = side * phi < _lerp(p.switch_lead, x) * abs(self._turn)
        if self._stage == 1 and (turned or elapsed >= p.stage1_max_s):
            self._stage, self._stage_steps, elapsed = 2, 0, 0.0
        if self._stage == 2 and elapsed >= p.flip_s:
            self._stage, self._stage_steps = 3, 0
        self._stage_steps += 1
        if self._stage == 1:
            return side * LEFT_BEND * _lerp(p.bend_amp, x) * distribution(_lerp(p.bend_shape, x))
        if self._stage == 2:
            return -side * LEFT_BEND * p.flip_amp * distribution(p.flip_shape)
        hold = float(np.clip(p.hold_gain * phi, -p.hold_max, p.hold_max))
        return LEFT_BEND * hold * distribution(_lerp(p.bend_shape, x))
