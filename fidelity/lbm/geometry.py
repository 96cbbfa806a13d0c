"""Lagrangian marker sets for the immersed boundary: positions, weights and body ids as flat arrays.

Lengths are in whatever unit the caller uses consistently (the IB itself works in lattice units, cells,
with cell index i at coordinate i). A marker's weight is the fluid volume it represents: its share of
the surface times the grid spacing `dx` normal to it (arc length × dx in 2-D, area × dx in 3-D), so a
marker spacing of ≈ dx gives weights ≈ dx^dim.

Retraction: markers are placed at radius R − retraction·dx, inside the true surface. A diffuse-interface
IB sees a body that is slightly thicker than the marker surface; retracting by a fixed fraction of dx is
the remedy of Breugem (2012, J. Comput. Phys. 231, 4469), who used 0.3·dx (see `BREUGEM_RETRACTION`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

BREUGEM_RETRACTION = 0.3  # fraction of dx, Breugem (2012), for multi-direct forcing with a 3-point kernel


@dataclass(frozen=True)
class MarkerSet:
    """Markers of one or more bodies.

    positions: (n, dim) float64; weights: (n,) float64 volumes (> 0); body_ids: (n,) int64 in [0, n_bodies).
    """

    positions: np.ndarray
    weights: np.ndarray
    body_ids: np.ndarray

    def __post_init__(self):
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] not in (2, 3) or len(pos) == 0:
            raise ValueError(f"marker positions must have shape (n>0, 2 or 3), got {pos.shape}")
        w = np.asarray(self.weights, dtype=np.float64).reshape(-1)
        ids = np.asarray(self.body_ids).reshape(-1)
        if len(w) != len(pos) or len(ids) != len(pos):
            raise ValueError(f"{len(pos)} marker positions but {len(w)} weights and {len(ids)} body ids; "
                             "give one weight and one body id per marker")
        if not np.all(np.isfinite(pos)) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError("marker positions must be finite and weights finite and > 0")
        if not np.issubdtype(ids.dtype, np.integer) or ids.min() < 0:
            raise ValueError("body ids must be non-negative integers (0 .. n_bodies-1)")
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "body_ids", ids.astype(np.int64))

    @property
    def dim(self) -> int:
        return self.positions.shape[1]

    @property
    def n_bodies(self) -> int:
        return int(self.body_ids.max()) + 1

    def __len__(self) -> int:
        return len(self.weights)

    @staticmethod
    def concat(sets: list[MarkerSet]) -> MarkerSet:
        """One set from several; body ids of later sets are shifted past those of earlier ones."""
        offset, ids = 0, []
        for s in sets:
            ids.append(s.body_ids + offset)
            offset += s.n_bodies
        return MarkerSet(np.concatenate([s.positions for s in sets]),
                         np.concatenate([s.weights for s in sets]), np.concatenate(ids))


def from_points(positions, weights, body_ids=None) -> MarkerSet:
    """Markers from explicit points, volumes and body (link) ids (all bodies 0 when ids are omitted)."""
    positions = np.asarray(positions, dtype=np.float64)
    ids = np.zeros(len(positions), dtype=np.int64) if body_ids is None else body_ids
    return MarkerSet(positions, weights, ids)


def _marker_radius(radius: float, dx: float, retraction: float) -> float:
    r = radius - retraction * dx
    if r <= 0 or dx <= 0:
        raise ValueError(f"radius {radius} minus retraction {retraction}·dx (dx={dx}) must be > 0")
    return r


def circle(center, radius: float, dx: float, retraction: float = 0.0, body_id: int = 0) -> MarkerSet:
    """Markers on a circle (2-D), spacing ≈ dx along the arc, weights = arc length × dx."""
    r = _marker_radius(radius, dx, retraction)
    n = max(8, round(2 * math.pi * r / dx))
    theta = 2 * math.pi * (np.arange(n) + 0.5) / n
    pos = np.asarray(center, dtype=np.float64) + r * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return MarkerSet(pos, np.full(n, 2 * math.pi * r / n * dx), np.full(n, body_id))


def sphere(center, radius: float, dx: float, retraction: float = 0.0, body_id: int = 0) -> MarkerSet:
    """Markers on a sphere (3-D), a Fibonacci lattice with area ≈ dx² each, weights = area × dx."""
    r = _marker_radius(radius, dx, retraction)
    n = max(12, round(4 * math.pi * r * r / (dx * dx)))
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (3 - math.sqrt(5)) * k
    s = np.sqrt(1 - z * z)
    unit = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
    pos = np.asarray(center, dtype=np.float64) + r * unit
    return MarkerSet(pos, np.full(n, 4 * math.pi * r * r / n * dx), np.full(n, body_id))


def rigid_velocities(positions: np.ndarray, center, velocity, omega) -> np.ndarray:
    """Velocities of points of a rigid body: v + ω × (x − c); ω is a scalar (about +z) in 2-D."""
    positions = np.asarray(positions, dtype=np.float64)
    r = positions - np.asarray(center, dtype=np.float64)
    if positions.shape[1] == 2:
        w = float(omega)
        return np.asarray(velocity, dtype=np.float64) + w * np.stack([-r[:, 1], r[:, 0]], axis=1)
    return np.asarray(velocity, dtype=np.float64) + np.cross(np.asarray(omega, dtype=np.float64), r)
