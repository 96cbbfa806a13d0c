"""The fluid window: a box of lattice cells that follows the fish through the tank by whole cells.

World frame, SI units. The tank is centred on the world origin in x-y (`tank` = lengths in m) and, in
3-D, spans z in [-depth/2, depth/2] with the fish swimming in the plane z = 0. The window's cell
(i, j[, k]) has its centre at world x = (ox + i) dx, y = (oy + j) dx[, z = (k - (nz - 1)/2) dx], where
(ox, oy) = `origin` is an integer cell offset; in 3-D the window spans the whole depth (nz dx = depth),
so its z faces are the tank's floor and surface. Lattice coordinates are cells, as the LBM solver uses.
"""

from __future__ import annotations

import math

import numpy as np


class Window:
    """Cells `shape` of size `dx` (m) in a `tank` (m, (x, y[, depth])), placed by `origin` (cells)."""

    def __init__(self, shape: tuple[int, ...], dx: float, tank: tuple[float, ...]):
        self.shape, self.dx, self.dim = tuple(int(n) for n in shape), float(dx), len(shape)
        self.tank = tuple(float(v) for v in tank)
        # lowest and highest allowed origin (cells) keeping the window inside the tank walls
        self._lo = np.array([math.ceil(-0.5 * t / dx + 0.5) for t in self.tank[:2]], dtype=np.int64)
        self._hi = np.array([math.floor(0.5 * t / dx + 0.5) - n for t, n in zip(self.tank[:2], shape[:2],
                                                                                 strict=True)])
        if np.any(self._hi < self._lo):
            raise ValueError(f"window {self.size()} m does not fit in the tank {self.tank[:2]} m; "
                             "make the window smaller than the tank")
        self.origin = np.zeros(2, dtype=np.int64)

    def size(self) -> tuple[float, ...]:
        """Window lengths (m)."""
        return tuple(n * self.dx for n in self.shape)

    def extent(self) -> tuple[float, float, float, float]:
        """Outer edges (x0, x1, y0, y1) of the window's cells in the world (m)."""
        x0, y0 = (self.origin - 0.5) * self.dx
        return x0, x0 + self.shape[0] * self.dx, y0, y0 + self.shape[1] * self.dx

    def to_lattice(self, points: np.ndarray) -> np.ndarray:
        """World points (n, 3) m -> lattice coordinates (n, dim) cells."""
        cells = np.asarray(points, dtype=np.float64)[:, : self.dim] / self.dx
        cells[:, :2] -= self.origin
        if self.dim == 3:
            cells[:, 2] += 0.5 * (self.shape[2] - 1)
        return cells

    def centre_on(self, point_xy) -> None:
        """Place the window so that the world point (x, y) m is at its centre (clamped to the tank)."""
        self.origin = self._target(point_xy)

    def follow(self, point_xy, threshold: int = 1) -> np.ndarray:
        """Move the window by whole cells when `point_xy` (m) drifted >= threshold cells from its centre.
        Returns the move (dim,) in cells (zeros: no move); the fluid must be shifted by the same offset."""
        move = np.zeros(self.dim, dtype=np.int64)
        step = self._target(point_xy) - self.origin
        if np.abs(step).max() >= threshold:
            move[:2] = step
            self.origin = self.origin + step
        return move

    def margin(self, cells: np.ndarray) -> float:
        """Smallest distance (cells) from the lattice points (n, dim) to the window's x and y faces."""
        n = np.asarray(self.shape[:2], dtype=np.float64) - 1.0
        return float(min(cells[:, :2].min(), (n - cells[:, :2]).min()))

    def _target(self, point_xy) -> np.ndarray:
        centre = np.asarray(point_xy, dtype=np.float64)[:2] / self.dx - 0.5 * (np.asarray(self.shape[:2]) - 1)
        return np.clip(np.round(centre).astype(np.int64), self._lo, self._hi)
