"""Fit MuJoCo's ellipsoid fluid model to LBM recordings, replaying their actions open loop.

Replay: the MuJoCo env (`FishFastStart-v0`, sim="mujoco") is reset to a recording's heading and escape
direction and stepped with its actions; the parameters under test are written into its compiled model
first (`MujocoFishPhysics.set_params`).

Error of a replay at each sample k (the reset state included), three values:
    r_k = ((X_mj - X_lbm) / L, wrap(psi_mj - psi_lbm))
with X the centre of mass (m, world), psi the heading (rad) and L = 0.32 m the body length: a heading error
of 1 rad weighs as much as a centre-of-mass error of one body length (it moves a point one body length
away by about that much). Objective: the mean of |r_k|^2 over every sample of every fitted recording.

Fitted: the five ellipsoid coefficients of each link group (bounds `COEF_BOUNDS`) and each group's
added-inertia factor (`ADDED_INERTIA_BOUNDS`), 18 values, from MuJoCo's defaults without added inertia.
Optimizer: `scipy.optimize.least_squares`, trust-region reflective with bounds, 2-point finite
differences of relative step `DIFF_STEP` (MuJoCo's servo and joint limits make the replay only piecewise
smooth: a larger step than the default sees through those kinks). Deterministic: the same recordings give
the same parameters.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np
from scipy.optimize import least_squares

from fidelity.body import BODY_LENGTH, wrap_angle
from fidelity.fluid_config import COEF_NAMES, GROUPS, FluidConfig, with_params
from fidelity.mujoco_fluid import ModelParams
from transfer.recordings import Recording

COEF_BOUNDS = (0.0, 10.0)
ADDED_INERTIA_BOUNDS = (0.0, 4.0)
DIFF_STEP = 1e-3
DIVERGED = 10.0  # residual of every sample of a replay in which MuJoCo diverged (10 BL, 10 rad)
N_PARAMS = len(GROUPS) * (len(COEF_NAMES) + 1)


def start_config() -> FluidConfig:
    """Where the fit starts: MuJoCo's ellipsoid model with its default coefficients, no added inertia."""
    return FluidConfig(model="ellipsoid")


def to_vector(config: FluidConfig) -> np.ndarray:
    """(N_PARAMS,) coefficients group by group (order of GROUPS), then the added-inertia factors."""
    return np.concatenate([config.coef_array().ravel(), config.added_inertia_array()])


def from_vector(x: np.ndarray, base: FluidConfig) -> FluidConfig:
    n = len(GROUPS) * len(COEF_NAMES)
    return with_params(base, np.asarray(x[:n]).reshape(len(GROUPS), -1), np.asarray(x[n:]))


def bounds() -> tuple[np.ndarray, np.ndarray]:
    n_coef = len(GROUPS) * len(COEF_NAMES)
    lo = np.r_[np.full(n_coef, COEF_BOUNDS[0]), np.full(len(GROUPS), ADDED_INERTIA_BOUNDS[0])]
    hi = np.r_[np.full(n_coef, COEF_BOUNDS[1]), np.full(len(GROUPS), ADDED_INERTIA_BOUNDS[1])]
    return lo, hi


def apply(env: gym.Env, config: FluidConfig) -> None:
    """Write `config`'s coefficients and added inertia into the MuJoCo env's model (servo unchanged)."""
    physics = env.unwrapped.physics
    physics.set_params(ModelParams(config.coef_array(), config.added_inertia_array(), 1.0,
                                   physics.servo.kp, physics.servo.kd))


def replay(env: gym.Env, rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass (n + 1, 2) m and heading (n + 1,) rad of the MuJoCo env under `rec`'s actions; a
    diverging replay raises RuntimeError (FishBody turns MuJoCo's silent automatic reset off)."""
    u = env.unwrapped
    u.reset(options={"heading": rec.heading0, "escape_direction": rec.escape_direction})
    com, heading = [u.state.com_pos], [u.state.heading]
    for action in rec.actions:
        u.step(action)
        com.append(u.state.com_pos)
        heading.append(u.state.heading)
    return np.array(com), np.array(heading)


def residuals(env: gym.Env, rec: Recording) -> np.ndarray:
    """(n + 1, 3): CoM error x, y (BL) and heading error (rad) of the replay at each sample."""
    try:
        com, heading = replay(env, rec)
    except RuntimeError:  # MuJoCo diverged with these parameters
        return np.full((len(rec.actions) + 1, 3), DIVERGED)
    return np.column_stack([(com - rec.states["com_pos"]) / BODY_LENGTH,
                            wrap_angle(heading - rec.states["heading"])])


def pooled_errors(r: np.ndarray) -> dict[str, float]:
    """Error figures of residual rows (n, 3): RMS CoM error (BL), RMS heading error (deg), the objective."""
    com2, heading2 = np.sum(r[:, :2] ** 2, axis=1), r[:, 2] ** 2
    return {"rms_com_bl": math.sqrt(float(np.mean(com2))),
            "rms_heading_deg": math.degrees(math.sqrt(float(np.mean(heading2)))),
            "objective": float(np.mean(com2 + heading2))}


def rollout_errors(r: np.ndarray) -> dict[str, float]:
    """`pooled_errors` of one replay, and its errors at the last sample (BL, deg)."""
    return pooled_errors(r) | {"final_com_bl": float(np.hypot(*r[-1, :2])),
                               "final_heading_deg": math.degrees(abs(float(r[-1, 2])))}


def trajectory_errors(env: gym.Env, recs: list[Recording], config: FluidConfig | None = None) -> dict:
    """Errors of replaying `recs` in `env` (with `config` written into it first, if given): pooled over all
    samples of all recordings ("all"; empty without recordings) and per recording."""
    if config is not None:
        apply(env, config)
    rows = {rec.name: residuals(env, rec) for rec in recs}
    return {"all": pooled_errors(np.concatenate(list(rows.values()))) if rows else {},
            "per_rollout": {name: rollout_errors(r) for name, r in rows.items()}}


@contextlib.contextmanager
def quiet_divergence():
    """Silence MuJoCo's instability warnings and NumPy's overflow warnings of candidate parameters that
    make a replay diverge (the fit penalizes those and counts them)."""
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            yield
    finally:
        mujoco.set_mju_user_warning(None)


@dataclass(frozen=True)
class FitResult:
    """The fitted config, the objective at the start and the end, the optimizer's summary (JSON-ready)."""

    config: FluidConfig
    objective_start: float
    objective: float
    optimizer: dict


def fit(env: gym.Env, recs: list[Recording], max_iterations: int) -> FitResult:
    """Least-squares fit of the coefficients and added inertia to `recs` (see the module docstring)."""
    if not recs:
        raise ValueError("the fit needs at least one recording")
    base = start_config()
    n_samples = sum(len(rec.actions) + 1 for rec in recs)
    diverged = 0

    def fun(x: np.ndarray) -> np.ndarray:
        nonlocal diverged
        apply(env, from_vector(x, base))
        rows = [residuals(env, rec) for rec in recs]
        diverged += sum(bool(np.all(r == DIVERGED)) for r in rows)
        return np.concatenate([r.ravel() for r in rows]) / math.sqrt(n_samples)

    x0 = to_vector(base)
    with quiet_divergence():
        start = float(np.sum(fun(x0) ** 2))
        res = least_squares(fun, x0, bounds=bounds(), method="trf", diff_step=DIFF_STEP,
                            max_nfev=max_iterations)
    optimizer = {"method": "scipy.optimize.least_squares (trf, 2-point, bounds)", "diff_step": DIFF_STEP,
                 "max_nfev": max_iterations, "nfev": int(res.nfev), "njev": int(res.njev or 0),
                 "status": int(res.status), "message": str(res.message), "diverged_replays": diverged,
                 "bounds": {"fluidcoef": list(COEF_BOUNDS), "added_inertia": list(ADDED_INERTIA_BOUNDS)}}
    return FitResult(from_vector(res.x, base), start, float(2.0 * res.cost), optimizer)
