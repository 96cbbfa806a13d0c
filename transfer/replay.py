"""Carry a pretraining replay buffer into fine-tuning: all of it, a random fraction, or none.

SB3's `ReplayBuffer` stores transitions as (rows, n_envs, ...) arrays; a MuJoCo buffer written with 8 envs
does not fit an LBM run with 1 or 2. `transitions` flattens the stored ones to (N, ...) arrays in the order
they were collected, `subsample` keeps a random fraction, and `fill` writes them into a new buffer laid out
for the fine-tuning run's envs, before the LBM transitions that follow.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer

FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def transitions(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """Every stored transition of `buffer`, oldest first, as (N, ...) arrays named after its fields."""
    if buffer.optimize_memory_usage:
        raise ValueError("a memory-optimized replay buffer (no next_observations) cannot be carried over; "
                         "use --buffer drop")
    rows = np.arange(buffer.pos, buffer.buffer_size + buffer.pos) % buffer.buffer_size if buffer.full \
        else np.arange(buffer.pos)
    return {name: getattr(buffer, name)[rows].reshape(len(rows) * buffer.n_envs,
                                                      *getattr(buffer, name).shape[2:])
            for name in FIELDS}


def subsample(data: dict[str, np.ndarray], fraction: float,
              rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A uniformly random `fraction` of the transitions (without replacement), in their original order."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"buffer fraction must lie in [0, 1], got {fraction}")
    n = len(data["rewards"])
    keep = np.sort(rng.choice(n, size=round(fraction * n), replace=False))
    return {name: values[keep] for name, values in data.items()}


def fill(buffer: ReplayBuffer, data: dict[str, np.ndarray]) -> int:
    """Write `data` into the empty `buffer`, n_envs transitions per row; returns the number written (a
    remainder of fewer than n_envs transitions is left out)."""
    rows = len(data["rewards"]) // buffer.n_envs
    if rows >= buffer.buffer_size:
        raise ValueError(f"{rows * buffer.n_envs} carried transitions do not fit a buffer of "
                         f"{buffer.buffer_size * buffer.n_envs}")
    for name in FIELDS:
        values = data[name][:rows * buffer.n_envs]
        getattr(buffer, name)[:rows] = values.reshape(rows, buffer.n_envs, *values.shape[1:])
    buffer.pos, buffer.full = rows, False
    return rows * buffer.n_envs
