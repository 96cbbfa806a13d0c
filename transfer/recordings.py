"""LBM rollouts for the calibration: which ones, recording them, their .npz files (reused when they match).

Three kinds, each from rest, straight, head along `heading` (rad, world):
- "baseline": the closed-loop C-start baseline (`models.baseline`) towards an escape direction;
- "random": uniform random actions in [-1, 1]^5, each held for `hold_steps` control steps, from
  `numpy.random.default_rng([seed, index])` (the escape direction only feeds the task's observation);
- "policy": a trained SAC policy (`model.zip`, deterministic) towards an escape direction, so that the fit
  sees the motions the policy makes, which the other two kinds need not cover.

A recording holds the actions sent, (n, 5), and the states after the reset and after each step (n + 1
samples, SI units, world frame): time (s), centre-of-mass position (m) and velocity (m/s), heading (rad),
yaw rate (rad/s) and joint angles (rad). Its `meta` is the request that made it (kind, initial conditions,
seed, steps, control step, the resolved LBM configuration, for the baseline its parameters, for a policy the
SHA-256 of its file): an existing file is reused only when its `meta` equals the request.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from models.baseline import BaselineController
from models.controller import Controller, load_sac
from training.episode import run_episode

FORMAT = "fishstart-recording/1"
STATE_KEYS = ("time", "com_pos", "com_vel", "heading", "yaw_rate", "joint_pos")


@dataclass(frozen=True)
class RolloutSpec:
    """One rollout to record: `name` is its file stem; angles in rad (world frame)."""

    name: str
    kind: str  # "baseline", "random" or "policy"
    heading: float
    escape_direction: float
    seed: int | None  # random actions only
    hold_steps: int  # random actions only: control steps each action is held
    max_steps: int
    policy: str | None = None  # policy only: the path of its model.zip (its meta holds the file's hash)

    def request(self) -> dict:
        """The JSON-ready part of `meta` that this spec fixes."""
        return {"kind": self.kind, "heading_rad": self.heading, "escape_direction_rad": self.escape_direction,
                "seed": self.seed, "hold_steps": self.hold_steps, "max_steps": self.max_steps}


def plan(directions_deg: list[float], n_random: int, seed: int, hold_steps: int,
         max_steps: int, policies: list[str] = ()) -> list[RolloutSpec]:
    """The baseline towards each direction, `n_random` random-action rollouts, then each of `policies`
    (model.zip paths; the i-th named policy<i>) towards each direction; all from heading 0."""
    specs = [RolloutSpec(f"baseline_{d:g}deg", "baseline", 0.0, math.radians(d), None, 0, max_steps)
             for d in directions_deg]
    specs += [RolloutSpec(f"random_s{seed}_{i}", "random", 0.0, 0.0, seed * 1000 + i, hold_steps, max_steps)
              for i in range(n_random)]
    specs += [RolloutSpec(f"policy{i}_{d:g}deg", "policy", 0.0, math.radians(d), None, 0, max_steps,
                          str(path)) for i, path in enumerate(policies) for d in directions_deg]
    return specs


def split(specs: list[RolloutSpec]) -> tuple[list[RolloutSpec], list[RolloutSpec]]:
    """(fit, held_out): within each kind, in order, the 1st, 3rd, ... are fitted, the 2nd, 4th, ... held
    out."""
    fit, held = [], []
    for kind in ("baseline", "random", "policy"):
        of_kind = [s for s in specs if s.kind == kind]
        fit += of_kind[0::2]
        held += of_kind[1::2]
    return fit, held


class HeldRandomActions(Controller):
    """Uniform random actions in [-1, 1]^5, a new one every `hold_steps` control steps (open loop)."""

    def __init__(self, seed: int, hold_steps: int, max_steps: int, n_joints: int = 5):
        rng = np.random.default_rng(seed)
        blocks = rng.uniform(-1.0, 1.0, (math.ceil(max_steps / hold_steps), n_joints))
        self.actions = np.repeat(blocks, hold_steps, axis=0)[:max_steps].astype(np.float32)
        self.name = f"random_s{seed}"
        self.reset()

    def reset(self) -> None:
        self._step = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        action = self.actions[self._step]
        self._step += 1
        return action, state


@dataclass(frozen=True)
class Recording:
    """A recorded rollout (see the module docstring); `states` maps STATE_KEYS to (n + 1, ...) arrays."""

    name: str
    meta: dict
    actions: np.ndarray
    states: dict[str, np.ndarray]

    @property
    def heading0(self) -> float:
        return float(self.meta["heading_rad"])

    @property
    def escape_direction(self) -> float:
        return float(self.meta["escape_direction_rad"])


def controller_for(env: gym.Env, spec: RolloutSpec) -> Controller:
    if spec.kind == "baseline":
        return BaselineController.for_env(env)
    if spec.kind == "policy":
        return load_sac(spec.policy, env)
    return HeldRandomActions(spec.seed, spec.hold_steps, spec.max_steps)


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def expected_meta(spec: RolloutSpec, lbm_config: dict, control_dt: float, baseline: dict) -> dict:
    """The `meta` a recording of `spec` in the LBM configuration `lbm_config` must carry (JSON-normalized)."""
    meta = {"format": FORMAT, **spec.request(), "control_dt": control_dt, "lbm": lbm_config}
    if spec.kind == "baseline":
        meta["baseline"] = baseline
    if spec.kind == "policy":
        meta["policy_sha256"] = file_sha256(spec.policy)
    return json.loads(json.dumps(meta))


def record(env: gym.Env, spec: RolloutSpec, meta: dict) -> Recording:
    """Run `spec` in `env` (the LBM env) and return the recording."""
    episode = run_episode(env, controller_for(env, spec), spec.heading, spec.escape_direction, seed=0,
                          max_steps=spec.max_steps)
    t = episode.trajectory
    states = {key: np.asarray(getattr(t, key), dtype=np.float64) for key in STATE_KEYS}
    return Recording(spec.name, meta, episode.actions, states)


def save(path: Path, rec: Recording) -> None:
    """Write `rec` to `path` (.npz) through a temporary file, so a kill leaves no half-written recording."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(rec.meta)), actions=rec.actions, **rec.states)
    os.replace(tmp, path)


def load(path: Path) -> Recording:
    """Read a recording; a file that is not one raises ValueError naming it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            actions = data["actions"].copy()
            states = {key: data[key].copy() for key in STATE_KEYS}
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{path} is not a readable calibration recording ({exc})") from exc
    if meta.get("format") != FORMAT or len(actions) + 1 != len(states["time"]):
        raise ValueError(f"{path} is not a calibration recording of format {FORMAT}")
    return Recording(path.stem, meta, actions, states)


def differences(found: dict, expected: dict) -> list[str]:
    """The keys (dotted) where two meta documents differ."""
    out = []
    for key in sorted(set(found) | set(expected)):
        a, b = found.get(key), expected.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += [f"{key}.{k}" for k in differences(a, b)]
        elif a != b:
            out.append(key)
    return out
