"""Run folders for SAC training: config, atomic checkpoints with the replay buffer, logs, resume.

A run folder holds
    config.yaml                  everything needed to reproduce the run (resolved preset + overrides)
    model.zip                    the final policy (written atomically at the end)
    checkpoints/<steps>/         latest checkpoint: model.zip and replay_buffer.pkl
    checkpoints/progress.json    the step count of the latest complete checkpoint (written last)
    episodes.csv                 training episodes: env steps, return, length
    eval.csv                     deterministic evaluations on fixed escape directions, one row per step
    tb/                          TensorBoard logs
    discarded-<steps>/           what a killed process logged after its last checkpoint (see rewind_logs)
A kill at any moment leaves the previous checkpoint intact: every file is written to a temporary name
and renamed into place, each checkpoint into a folder of its own, and progress.json names the folder of a
complete one; older checkpoint folders are removed only after it is written.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tarfile
import time
from pathlib import Path

import numpy as np
import yaml
from stable_baselines3.common.callbacks import BaseCallback

from fidelity.body import wrap_angle
from models.controller import SACController
from training.episode import run_episode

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
    steps = int(json.loads(progress.read_text())["num_timesteps"]) if progress.is_file() else None
    # checkpoints/<steps>/ since issue 15; runs written before it keep one checkpoint in checkpoints/
    folder = ckpt / str(steps) if (ckpt / str(steps)).is_dir() else ckpt
    model, buffer = folder / "model.zip", folder / "replay_buffer.pkl"
    if not (steps is not None and model.is_file() and buffer.is_file()):
        raise RunError(f"no complete checkpoint in {ckpt} (need progress.json and the model.zip and "
                       "replay_buffer.pkl it names); the run was stopped before its first checkpoint: "
                       "start a new run instead")
    return model, buffer, steps


def start_run(run_dir: Path, config: dict) -> None:
    """Make `run_dir` a new run folder holding config.yaml; refuses a folder that is not empty."""
    if run_dir.exists() and any(run_dir.iterdir()):
        raise RunError(f"--out {run_dir} exists and is not empty; choose a new folder, "
                       f"or continue it with --resume {run_dir}")
    run_dir.mkdir(parents=True, exist_ok=True)
    write_config(run_dir, config)


def resume_config(run_dir: Path, total_steps: int | None) -> dict:
    """The config of the run to continue in `run_dir` (with a new `total_steps` if given, saved); checks
    that the run has a complete checkpoint before anything is touched."""
    if not run_dir.is_dir():
        raise RunError(f"--resume {run_dir}: no such run folder")
    config = read_config(run_dir)
    latest_checkpoint(run_dir)
    if total_steps is not None and total_steps != config["total_steps"]:
        config["total_steps"] = total_steps
        write_config(run_dir, config)
    return config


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


LOGS = ("episodes.csv", "eval.csv")  # CSV logs, each row stamped with the env steps in "timesteps"


def rewind_logs(run_dir: Path, steps: int) -> Path | None:
    """Cut every log of the run back to env step `steps`, the checkpoint a resumed run continues from.

    A process killed after its last checkpoint has logged episodes, evaluations and TensorBoard events
    that the resumed run will log again for the same steps; without this cut both histories would sit
    side by side. Rows and events after `steps` (and a CSV row cut short by the kill) leave the logs;
    they are kept, not deleted, in `run_dir/discarded-<steps>/`: the CSV rows as CSVs, the TensorBoard
    event files whole in `tb.tar` (an archive, so that TensorBoard does not load them). Returns that
    folder, or None when nothing was after `steps`.
    """
    aside = _unused(run_dir / f"discarded-{steps}")
    for name in LOGS:
        path = run_dir / name
        if not path.exists():
            continue
        header, *rows = path.read_text().splitlines(keepends=True)
        kept, late = [header], [header]
        for line in rows:  # a line without its newline was cut short by the kill
            (kept if line.endswith("\n") and _steps(header, line) <= steps else late).append(line)
        if len(late) > 1:
            aside.mkdir(exist_ok=True)
            atomic_write(aside / name, lambda f, lines=late: f.write("".join(lines).encode()))
            atomic_write(path, lambda f, lines=kept: f.write("".join(lines).encode()))
    event_files = sorted(p for p in (run_dir / "tb").rglob("*") if "tfevents" in p.name)
    cut = [p for p in event_files if _rewind_events(p, steps, aside / "tb.tar", run_dir)]
    return aside if cut or aside.exists() else None


def _steps(header: str, line: str) -> int:
    """The "timesteps" field of one CSV line."""
    row = next(csv.DictReader([header, line]))
    return int(row["timesteps"])


def _unused(path: Path) -> Path:
    """`path`, or `path-2`, `path-3`, ...: the first that does not exist."""
    k, candidate = 1, path
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.name}-{k}")
    return candidate


def _rewind_events(path: Path, steps: int, archive: Path, run_dir: Path) -> bool:
    """Drop the events after `steps` from one TensorBoard event file, archiving the original first."""
    from tensorboard.backend.event_processing.event_file_loader import RawEventFileLoader
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.summary.writer.record_writer import RecordWriter

    records = list(RawEventFileLoader(str(path)).Load())
    kept = [r for r in records if Event.FromString(r).step <= steps]
    if len(kept) == len(records):
        return False
    archive.parent.mkdir(exist_ok=True)
    with tarfile.open(archive, "a") as tar:
        tar.add(path, arcname=str(path.relative_to(run_dir)))

    def write(f):
        writer = RecordWriter(f)
        for record in kept:
            writer.write(record)

    atomic_write(path, write)
    return True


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
        self._last = steps = int(self.num_timesteps)
        folder = self.dir / str(steps)
        folder.mkdir(exist_ok=True)
        atomic_write(folder / "replay_buffer.pkl", self.model.save_replay_buffer)
        save_model(self.model, folder / "model.zip")
        progress = {"num_timesteps": steps, "saved_at": time.time()}
        atomic_write(self.dir / "progress.json", lambda f: f.write(json.dumps(progress).encode()))
        for old in self.dir.iterdir():
            if old.is_dir() and old != folder:
                shutil.rmtree(old)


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


EVAL_SEED_OFFSET = 10_000  # a run's evaluation env is seeded its seed + this (its training envs seed + i)


def escape_directions(n_directions: int) -> list[float]:
    """The evaluation's escape directions (rad): the centres of n equal sectors of [-pi, pi)."""
    return [-math.pi + (k + 0.5) * 2 * math.pi / n_directions for k in range(n_directions)]


def direction_episode(model, env, escape: float) -> tuple[float, float, float]:
    """One deterministic `run_episode` of `model` (an SB3 model or policy) from heading 0 towards `escape`
    (rad): its return, |final heading error| (deg) and CoM displacement along the escape direction (m)."""
    episode = run_episode(env, SACController(model, "evaluated"), 0.0, escape)
    traj = episode.trajectory
    error = abs(math.degrees(wrap_angle(escape - traj.heading[-1])))
    return episode.episode_return, error, float((traj.com_pos[-1] - traj.com_pos[0]) @ traj.target_unit)


def summarize_directions(results: list[tuple[float, float, float]]) -> dict:
    """Mean/std return, mean |final heading error| (deg) and mean displacement (m) of `direction_episode`s."""
    returns, errors, displacements = (np.array(column) for column in zip(*results, strict=True))
    return {"mean_return": float(np.mean(returns)), "std_return": float(np.std(returns)),
            "mean_abs_heading_error_deg": float(np.mean(errors)),
            "mean_displacement_m": float(np.mean(displacements))}


def evaluate_policy_on_directions(model, env, n_directions: int) -> dict:
    """Deterministic episodes from heading 0 towards `n_directions` escape directions over [-pi, pi):
    `summarize_directions` of their `direction_episode`s."""
    return summarize_directions([direction_episode(model, env, e) for e in escape_directions(n_directions)])


class EvalCallback(BaseCallback):
    """Every `every` env steps: `evaluate(model)` (a dict of figures: `evaluate_policy_on_directions`)
    -> eval.csv and TensorBoard."""

    def __init__(self, run_dir: Path, evaluate, every: int):
        super().__init__()
        self.path = run_dir / "eval.csv"
        self.run, self.every = evaluate, every
        self._last = 0
        # wall time continues across resumed sessions: start from the last logged value
        previous = read_csv(self.path)
        self._t0 = time.perf_counter() - (float(previous[-1]["wall_s"]) if previous else 0.0)

    def _on_training_start(self) -> None:
        # count from the last evaluation logged, so that a resumed run evaluates at the same steps
        previous = read_csv(self.path)
        self._last = int(previous[-1]["timesteps"]) if previous else 0

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.every:
            self._last = self.num_timesteps
            for key, value in self.evaluate(self.model).items():
                self.logger.record(f"eval/{key}", value)
        return True

    def evaluate(self, model) -> dict:
        """The evaluation of `model` at its step count: eval.csv's row for that step when there is one
        (one row per step: the final evaluation does not repeat a periodic one), else run and append it."""
        previous = read_csv(self.path)
        if previous and int(previous[-1]["timesteps"]) == model.num_timesteps:
            row = previous[-1]
            return {key: float(value) for key, value in row.items() if key not in ("timesteps", "wall_s")}
        result = self.run(model)
        append_csv(self.path, {"timesteps": model.num_timesteps,
                               "wall_s": round(time.perf_counter() - self._t0, 1), **result})
        return result
