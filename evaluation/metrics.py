"""Fast-start metrics of the paper's Sec. III, computed from one recorded episode.

All inputs are SI units in the world frame; outputs are in the paper's units (deg, BL, BL/s, BL/s², s).
Definitions (also in docs/evaluation.md):

- swimming direction: direction of the centre-of-mass velocity (the paper's choice); at a sample where the
  fish is at rest (|v| below `REST_SPEED`, i.e. the start) the head orientation stands in for it.
- direction error: |wrap(target − swimming direction)| in degrees, per sample.
- steady-state direction error: mean of that over the last `STEADY_WINDOW_S` = 0.2 s of the episode,
  i.e. the last round(0.2 / dt) samples (10 control steps at dt = 0.02 s).
- mean-velocity direction error (not in the paper): |wrap(target − direction of the CoM velocity averaged
  over the same window)|, in degrees: where the fish heads over the window, without the swing of the
  instantaneous velocity over a tail beat that the steady-state error also averages.
- forward speed: CoM velocity projected on the head's forward axis (body frame x), in BL/s.
- displacement: (X(t) − X(0)) · p, the CoM displacement projected on the unit target direction p, in BL.
- angular velocity: |yaw rate of the head link|, in deg/s.
- acceleration along the goal: d/dt (v · p) by `numpy.gradient` on the sample times (second-order central
  differences inside, first-order one-sided at the two ends), in BL/s².
- Stage I duration: time of the first sample in Stage II (stage flag 2) minus the start time; an episode
  that never leaves Stage I reports its whole length and `stage1_completed = False`.
- Stage I maximum speed: maximum CoM speed |v| over the samples still in Stage I, in BL/s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from fidelity.body import wrap_angle
from training.episode import Trajectory

STEADY_WINDOW_S = 0.2  # s, the "steady state" averaging window at the end of the episode
REST_SPEED = 1e-6  # m/s, below this the velocity direction is undefined and the heading is used

METRIC_KEYS = (
    "direction_error_deg",
    "mean_velocity_direction_error_deg",
    "max_forward_speed_bl_s",
    "displacement_bl",
    "max_angular_velocity_deg_s",
    "max_accel_goal_bl_s2",
    "stage1_duration_s",
    "stage1_max_speed_bl_s",
)


def swimming_direction(traj: Trajectory) -> np.ndarray:
    """(N,) rad: direction of the CoM velocity, the head orientation where the fish is at rest."""
    speed = np.linalg.norm(traj.com_vel, axis=1)
    vel_dir = np.arctan2(traj.com_vel[:, 1], traj.com_vel[:, 0])
    return np.where(speed > REST_SPEED, vel_dir, traj.heading)


def direction_error_deg(traj: Trajectory, signed: bool = False) -> np.ndarray:
    """(N,) deg: target minus swimming direction, wrapped; absolute unless `signed` (positive = turn left)."""
    err = np.degrees(wrap_angle(traj.target - swimming_direction(traj)))
    return err if signed else np.abs(err)


def forward_speed_bl_s(traj: Trajectory, body_length: float) -> np.ndarray:
    """(N,) BL/s: CoM velocity along the head's forward axis."""
    fwd = np.stack([np.cos(traj.heading), np.sin(traj.heading)], axis=1)
    return np.einsum("ij,ij->i", traj.com_vel, fwd) / body_length


def displacement_bl(traj: Trajectory, body_length: float) -> np.ndarray:
    """(N,) BL: CoM displacement since the first sample, projected on the target direction."""
    return (traj.com_pos - traj.com_pos[0]) @ traj.target_unit / body_length


def accel_goal_bl_s2(traj: Trajectory, body_length: float) -> np.ndarray:
    """(N,) BL/s²: time derivative of the CoM velocity along the target (numpy.gradient on sample times)."""
    return np.gradient(traj.com_vel @ traj.target_unit, traj.time) / body_length


def mean_velocity_direction_error_deg(traj: Trajectory, window_s: float = STEADY_WINDOW_S) -> float:
    """deg: |target minus the direction of the CoM velocity averaged over the steady window|."""
    v = traj.com_vel[steady_window(traj, window_s)].mean(axis=0)
    return float(abs(np.degrees(wrap_angle(traj.target - np.arctan2(v[1], v[0])))))


def steady_window(traj: Trajectory, window_s: float = STEADY_WINDOW_S) -> slice:
    """The last round(window_s / dt) samples (dt = median sample spacing), at least one."""
    dt = float(np.median(np.diff(traj.time)))
    n = max(1, round(window_s / dt))
    return slice(len(traj.time) - n, None)


def stage1_end_index(traj: Trajectory) -> int | None:
    """Index of the first Stage II sample, None if the episode never left Stage I."""
    idx = np.flatnonzero(np.asarray(traj.stage) == 2)
    return int(idx[0]) if idx.size else None


def trial_metrics(traj: Trajectory, body_length: float) -> dict[str, float | bool]:
    """The seven Table III / Fig. 5 metrics and the mean-velocity direction error of one episode (keys
    `METRIC_KEYS`) plus `stage1_completed`."""
    end = stage1_end_index(traj)
    stage1 = slice(0, end) if end is not None else slice(None)
    speed = np.linalg.norm(traj.com_vel, axis=1) / body_length
    return {
        "direction_error_deg": float(np.mean(direction_error_deg(traj)[steady_window(traj)])),
        "mean_velocity_direction_error_deg": mean_velocity_direction_error_deg(traj),
        "max_forward_speed_bl_s": float(np.max(forward_speed_bl_s(traj, body_length))),
        "displacement_bl": float(displacement_bl(traj, body_length)[-1]),
        "max_angular_velocity_deg_s": float(np.degrees(np.max(np.abs(traj.yaw_rate)))),
        "max_accel_goal_bl_s2": float(np.max(accel_goal_bl_s2(traj, body_length))),
        "stage1_duration_s": float(traj.time[end if end is not None else -1] - traj.time[0]),
        "stage1_max_speed_bl_s": float(np.max(speed[stage1])),
        "stage1_completed": end is not None,
    }


def aggregate(trials: Iterable[Mapping[str, float | bool]]) -> dict[str, dict[str, float]]:
    """Per metric key: mean, std (population, ddof=0), sem (sample std ddof=1 / √n; 0 for n = 1) and n."""
    rows = list(trials)
    if not rows:
        raise ValueError("cannot aggregate zero trials")
    out: dict[str, dict[str, float]] = {}
    for key in METRIC_KEYS:
        x = np.array([float(r[key]) for r in rows])
        sem = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else 0.0
        out[key] = {"mean": float(np.mean(x)), "std": float(np.std(x)), "sem": sem, "n": len(x)}
    out["stage1_completed_fraction"] = {"mean": float(np.mean([bool(r["stage1_completed"]) for r in rows]))}
    return out
