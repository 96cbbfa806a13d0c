"""Evaluation results: running the protocol for a controller; metrics.json and table.md."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from evaluation.metrics import METRIC_KEYS, aggregate, trial_metrics
from evaluation.protocol import TrialSpec, trial_specs
from fidelity.body import BODY_LENGTH
from models.controller import Controller
from training.episode import Episode, run_episode


@dataclass(frozen=True)
class TrialResult:
    controller: str
    spec: TrialSpec
    episode: Episode
    metrics: dict

    def record(self) -> dict:
        """JSON-ready per-trial record: initial conditions, metrics, return."""
        return {"trial": self.spec.trial, "seed": self.spec.seed,
                "heading_deg": math.degrees(self.spec.heading), **self.metrics,
                "episode_return": self.episode.episode_return,
                "stage_switch_step": self.episode.stage_switch_step}


def run_protocol(env: gym.Env, controller: Controller, name: str, directions: list[float], trials: int,
                 seed: int, body_length: float = BODY_LENGTH) -> list[TrialResult]:
    """All trials of one controller over `directions` (deg), in direction order."""
    out = []
    for direction in directions:
        for spec in trial_specs(direction, trials, seed):
            episode = run_episode(env, controller, spec.heading, spec.escape_direction, spec.seed,
                                  body_length=body_length)
            out.append(TrialResult(name, spec, episode, trial_metrics(episode.trajectory, body_length)))
    return out


def by_controller_direction(results: list[TrialResult]) -> dict[str, dict[float, list[TrialResult]]]:
    """Group results, keeping first-seen order of controllers and directions."""
    grouped: dict[str, dict[float, list[TrialResult]]] = {}
    for r in results:
        grouped.setdefault(r.controller, {}).setdefault(r.spec.direction_deg, []).append(r)
    return grouped


def direction_key(direction: float) -> str:
    return f"{direction:g}"


def metrics_document(results: list[TrialResult], protocol: dict) -> dict:
    """The content of metrics.json: protocol, then per controller and direction the trials and aggregate."""
    doc = {"protocol": protocol, "controllers": {}}
    for name, per_dir in by_controller_direction(results).items():
        doc["controllers"][name] = {
            direction_key(d): {"aggregate": aggregate([r.metrics for r in rs]),
                               "trials": [r.record() for r in rs]}
            for d, rs in per_dir.items()
        }
    return doc


def write_metrics_json(path: Path, results: list[TrialResult], protocol: dict) -> None:
    path.write_text(json.dumps(metrics_document(results, protocol), indent=2) + "\n")


TABLE_ROWS = (
    ("direction_error_deg", "Steady-state direction error [deg]", 1),
    ("mean_velocity_direction_error_deg", "Mean-velocity direction error [deg] (not in the paper)", 1),
    ("max_forward_speed_bl_s", "Max forward speed [BL/s]", 2),
    ("displacement_bl", "Displacement along goal [BL]", 2),
    ("max_angular_velocity_deg_s", "Max angular velocity [deg/s]", 1),
    ("max_accel_goal_bl_s2", "Max acc. along goal [BL/s²]", 1),
    ("stage1_duration_s", "Stage I duration [s]", 3),
    ("stage1_max_speed_bl_s", "Stage I max speed [BL/s]", 2),
)
assert {k for k, _, _ in TABLE_ROWS} == set(METRIC_KEYS)


def table_markdown(results: list[TrialResult], title: str) -> str:
    """Table III layout: one row per (metric, controller), one column per direction, mean ± SEM."""
    grouped = by_controller_direction(results)
    directions = sorted({r.spec.direction_deg for r in results})
    lines = [f"# {title}", "", "Mean ± SEM over trials (SEM = sample std / √n).", "",
             "| Kinematic variable | Method | " + " | ".join(f"{d:g}°" for d in directions) + " |",
             "|---|---|" + "---:|" * len(directions)]
    for key, label, digits in TABLE_ROWS:
        for name, per_dir in grouped.items():
            cells = []
            for d in directions:
                if d not in per_dir:
                    cells.append("–")
                    continue
                agg = aggregate([r.metrics for r in per_dir[d]])[key]
                cells.append(f"{agg['mean']:.{digits}f}±{agg['sem']:.{digits}f}")
            lines.append(f"| {label} | {name} | " + " | ".join(cells) + " |")
            label = ""
    incomplete = [f"{name} {d:g}°" for name, per_dir in grouped.items() for d, rs in per_dir.items()
                  if not all(r.metrics["stage1_completed"] for r in rs)]
    if incomplete:
        lines += ["", "Stage I never ended (heading never crossed the target) in some trials of: "
                  + ", ".join(incomplete) + "; their Stage I duration is the whole episode."]
    return "\n".join(lines) + "\n"


def summary(results: list[TrialResult], key: str = "direction_error_deg") -> dict[str, dict[str, float]]:
    """Per controller: mean over directions of the per-direction mean of `key`, and the worst direction."""
    out = {}
    for name, per_dir in by_controller_direction(results).items():
        means = {d: float(np.mean([r.metrics[key] for r in rs])) for d, rs in per_dir.items()}
        worst = max(means, key=means.get)
        out[name] = {"mean": float(np.mean(list(means.values()))), "worst": means[worst],
                     "worst_direction": worst}
    return out
