"""Run folders for SAC training: config, atomic checkpoints with the replay buffer, logs, resume.

A run folder holds
    config.yaml                  everything needed to reproduce the run (resolved preset + overrides)
    model.zip                    the final policy (written atomically at the end)
    checkpoints/model.zip        latest checkpoint, replay_buffer.pkl beside it, progress.json last
    episodes.csv                 training episodes: env steps, return, length
    eval.csv                     deterministic evaluations on fixed escape directions
    tb/                          TensorBoard logs
A kill at any moment leaves the previous checkpoint intact: every file is written to a temporary name
and renamed into place, and progress.json (written last) names the step count of a complete checkpoint.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import yaml
from stable_baselines3.common.callbacks import BaseCallback

CKPT = "checkpoints"


class RunError(Exception):
    """A problem with a run folder or its checkpoints; the message says how to fix it."""


def atomic_write(path: Path, write) -> None:
    """Call `write(file_object)` on a temporary file beside `path`, then rename it into place."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def save_model(model, path: Path) -> None:
    atomic_write(path, model.save)


def write_config(run_dir: Path, config: dict) -> None:
    atomic_write(run_dir / "config.yaml", lambda f: f.write(yaml.safe_dump(config, sort_keys=False).encode()))


def read_config(run_dir: Path) -> dict:
    path = run_dir / "config.yaml"
    if not path.is_file():
        raise RunError(f"{run_dir} has no config.yaml: it is not a training run folder")
    return yaml.safe_load(path.read_text())


def latest_checkpoint(run_dir: Path) -> tuple[Path, Path, int]:
    """(model path, replay-buffer path, env steps) of the last complete checkpoint, or RunError."""
    ckpt = run_dir / CKPT
    progress = ckpt / "progress.json"
    model, buffer = ckpt / "model.zip", ckpt / "replay_buffer.pkl"
    if not (progress.is_file() and model.is_file() and buffer.is_file()):
        raise RunError(f"no complete checkpoint in {ckpt} (need model.zip, replay_buffer.pkl, progress.json);"
                       " the run was stopped before its first checkpoint: start a new run instead")
    return model, buffer, int(json.loads(progress.read_text())["num_timesteps"])


def append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def read_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class CheckpointCallback(BaseCallback):
    """Every `every` env steps: model + replay buffer (atomic), then progress.json."""

    def __init__(self, run_dir: Path, every: int):
        super().__init__()
        self.dir = run_dir / CKPT
        self.every = every
        self._last = 0

    def _on_training_start(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.every:
            self.save()
        return True

    def save(self) -> None:
        self._last = self.num_timesteps
        atomic_write(self.dir / "replay_buffer.pkl", self.model.save_replay_buffer)
        save_model(self.model, self.dir / "model.zip")
        progress = {"num_timesteps": int(self.num_timesteps), "saved_at": time.time()}
        atomic_write(self.dir / "progress.json", lambda f: f.write(json.dumps(progress).encode()))


class EpisodeLogCallback(BaseCallback):
    """Append every finished training episode (from the Monitor wrapper's info) to episodes.csv."""

    def __init__(self, run_dir: Path):
        super().__init__()
        self.path = run_dir / "episodes.csv"

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            episode = info.get("episode")
            if episode is not None:
                append_csv(self.path, {"timesteps": self.num_timesteps, "return": float(episode["r"]),
                                       "length": int(episode["l"])})
        return True


def evaluate_policy_on_directions(model, env, n_directions: int) -> dict:
    """Deterministic episodes from heading 0 towards `n_directions` escape directions over [-pi, pi).

    Returns mean/std return, mean |final heading error| (deg) and mean CoM displacement along the
    escape direction (m).
    """
    returns, errors, displacements = [], [], []
    for k in range(n_directions):
        escape = -math.pi + (k + 0.5) * 2 * math.pi / n_directions
        obs, _ = env.reset(options={"heading": 0.0, "escape_direction": escape})
        start = env.unwrapped.state.com_pos.copy()
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        state = env.unwrapped.state
        returns.append(total)
        errors.append(abs(math.degrees(info["phi"])))
        displacements.append(float((state.com_pos - start) @ np.array([math.cos(escape), math.sin(escape)])))
    return {"mean_return": float(np.mean(returns)), "std_return": float(np.std(returns)),
            "mean_abs_heading_error_deg": float(np.mean(errors)),
            "mean_displacement_m": float(np.mean(displacements))}


class EvalCallback(BaseCallback):
    """Every `every` env steps: `evaluate_policy_on_directions` -> eval.csv and TensorBoard."""

    def __init__(self, run_dir: Path, env, every: int, n_directions: int):
        super().__init__()
        self.path = run_dir / "eval.csv"
        self.env, self.every, self.n_directions = env, every, n_directions
        self._last = 0
        # wall time continues across resumed sessions: start from the last logged value
        previous = read_csv(self.path)
        self._t0 = time.perf_counter() - (float(previous[-1]["wall_s"]) if previous else 0.0)

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.every:
            self._last = self.num_timesteps
            self.run()
        return True

    def run(self) -> dict:
        result = evaluate_policy_on_directions(self.model, self.env, self.n_directions)
        for key, value in result.items():
            self.logger.record(f"eval/{key}", value)
        append_csv(self.path, {"timesteps": self.num_timesteps,
                               "wall_s": round(time.perf_counter() - self._t0, 1), **result})
        return result
