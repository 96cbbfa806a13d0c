"""Shared pieces of the immersed-boundary validation cases: the stepping loop with force recording,
time averages and the history files.

Forces are recorded in lattice units and turned into coefficients by the caller's `scale`
(C = F / scale, e.g. scale = ½ ρ U² D in 2-D).
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fidelity.lbm.immersed import ImmersedBoundary


def run_with_forces(fluid, ib: ImmersedBoundary, steps: int, scale: float, every: int = 10,
                    move: Callable[[int], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Advance `steps` IB-coupled steps; returns (step numbers, coefficients (k, dim)) every `every` steps.

    fluid: an LBMSolver, or a RefinedLBM with the IB on its finest level (steps and `every` then count
    finest-level steps and must be whole level-0 steps, multiples of 2^(levels - 1)).
    move(step): optional hook called before each apply() (e.g. `ib.set_markers` for a moving body).
    The coefficient is the force of the fluid on body 0 from its markers divided by `scale`; the
    internal-fluid term is zero for the steady rigid motions these cases use (fixed or constant speed).
    """
    refined = hasattr(fluid, "levels")
    solver, per = (fluid.finest, 2 ** (len(fluid.levels) - 1)) if refined else (fluid, 1)
    if steps % per or every % per:
        raise ValueError(f"steps ({steps}) and every ({every}) must be multiples of {per} finest steps")
    done = 0

    def apply() -> None:
        nonlocal done
        done += 1
        if move is not None:
            move(done)
        solver.force_box = ib.box()
        ib.apply()

    rec_steps, rec = [], []
    while done < steps:
        if refined:
            fluid.step(1, before_finest=apply)
        else:
            apply()
            fluid.step()
        if done % every == 0 or done == steps:
            force, _ = ib.body_wrench()
            rec_steps.append(done)
            rec.append(force[0] / scale)
    return np.array(rec_steps), np.array(rec)


def ramp_in(ib: ImmersedBoundary, start_velocity: np.ndarray, steps: int) -> Callable[[int], None]:
    """Marker hook bringing a fixed body in smoothly: marker velocity (1 − r) start_velocity with
    r = sin²(π (n − 1) / 2 steps) at step n, then at rest. Started from the undisturbed flow, this avoids
    the pressure pulse of an impulsive start, which rings weakly damped acoustic modes for a long time."""
    rest = ib.positions.copy()

    def move(n: int) -> None:
        if n <= steps + 1:
            r = np.sin(0.5 * np.pi * min(1.0, (n - 1) / max(steps, 1))) ** 2
            ib.set_markers(rest, (1.0 - r) * start_velocity)

    return move


def tail_mean(values: np.ndarray, fraction: float) -> np.ndarray:
    """Mean over the last `fraction` of the samples (axis 0)."""
    k = max(1, int(round(len(values) * fraction)))
    return values[-k:].mean(axis=0)


def write_history(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """CSV with one column per entry (equal lengths); returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for values in zip(*(columns[n] for n in names), strict=True):
            w.writerow([f"{v:.8g}" for v in values])
    return path
