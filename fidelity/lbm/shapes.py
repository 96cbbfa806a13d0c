"""Rigid pieces of a sharp body: implicit inside tests, link crossings and wall velocities (sharp.py).

A body is a union of rigid pieces moving in the x-y plane (a yaw angle about +z, as every link of the
fish). Each piece is one row of a float32 parameter array (`NPP` values, layout `P_*`): its kind, the
force bucket ("part") it reports to, its frame (origin, cos and sin of the yaw), the frame's rigid
velocity (origin velocity, yaw rate), kind parameters, and the box of cells it may touch. Lattice units
of the grid the body lives on (cells, cells per step), natural grid coordinates (cell i at coordinate i).

Solid kinds have a level function phi (cells, < 0 inside, Lipschitz constant about 1 so that it estimates
the distance to the skin near it); the body's phi is the minimum over its pieces:
- SECTION: elliptical sections of half-width w(s) and half-height h(s) along the piece's -x axis, s = s0 -
  x (arc length from the nose), from a profile table (`Profile` below), cut by the planes x = x_lo and x_hi:
  a link of the fish. phi = sqrt((y m / w)^2 + (z m / h)^2) - m with m = min(w, h): exact where the
  section is round, continuous where it closes (the nose), |y| - w in 2-D.
- JOINT: the section at a joint revolved about the joint's z axis, kept only in the wedge behind the front
  link's end plane and ahead of the back link's start plane: it fills the gap a bend opens on the convex
  side (empty for a straight body) and moves with a yaw rate blended between the two links.
- SPHERE (a circle in 2-D) and HALFSPACE (solid at local y < 0: walls at off-grid positions).
A PLATE is a zero-thickness, two-sided surface in the piece's local y = 0 plane (the caudal fin): it
blocks the links that cross it and has no inside; planform s = s0 - x in [root, tip], |z| <= span(s)
linear from root to tip (3-D), or elliptic (`disk`: span(s) = span_root sqrt(1 - e^2), e from -1 at the
root to 1 at the tip).
"""


import math
from dataclasses import dataclass

import numpy as np
import taichi as ti

SECTION, JOINT, SPHERE, HALFSPACE, PLATE = 1, 2, 3, 4, 5
# row layout: kind, part, second part (JOINT: the front link), origin, cos, sin, origin velocity, yaw rate,
# kind parameters (P_A ...), cell box [P_LO, P_HI)
P_KIND, P_PART, P_PART2, P_O, P_COS, P_SIN, P_V, P_W = 0, 1, 2, 3, 6, 7, 8, 11
P_A, P_LO, P_HI, NPP = 12, 20, 23, 26
FAR = 1.0e6  # phi of a point outside a piece's box (cells)
NO_HIT = 2.0  # link fraction meaning "no crossing"
TABLE = 1024  # stations of the profile table


@dataclass(frozen=True)
class Profile:
    """Half-width w(s) and half-height h(s) (cells) sampled uniformly on s in [0, length] (cells)."""

    length: float
    half_width: np.ndarray
    half_height: np.ndarray

    @staticmethod
    def resample(s: np.ndarray, half_width: np.ndarray, half_height: np.ndarray, scale: float) -> "Profile":
        """From stations s (m) and half sizes (m), in cells of `scale` cells per m, on TABLE stations."""
        grid = np.linspace(0.0, float(s[-1]), TABLE)
        return Profile(float(s[-1]) * scale, np.interp(grid, s, half_width) * scale,
                       np.interp(grid, s, half_height) * scale)

    def table(self) -> np.ndarray:
        return np.stack([self.half_width, self.half_height], axis=1).astype(np.float32)


def empty_rows(n: int) -> np.ndarray:
    return np.zeros((n, NPP), np.float32)


def set_frame(row: np.ndarray, origin, yaw: float, velocity=(0.0, 0.0, 0.0), yaw_rate: float = 0.0) -> None:
    """Write a piece's frame: origin (cells, 2 or 3 values), yaw (rad), origin velocity (cells/step), yaw
    rate (rad/step)."""
    o, v = np.zeros(3), np.zeros(3)
    o[: len(origin)], v[: len(velocity)] = origin, velocity
    row[P_O: P_O + 3], row[P_V: P_V + 3] = o, v
    row[P_COS], row[P_SIN], row[P_W] = math.cos(yaw), math.sin(yaw), yaw_rate


BOX_MARGIN = 3.0  # cells a piece's box reaches beyond its extent (the link tests reach phi < 3)


def set_boxes(rows: np.ndarray, local_lo: np.ndarray, local_hi: np.ndarray) -> None:
    """The pieces' cell boxes, rows (n, NPP) in place: the box of each local extent [local_lo, local_hi]
    ((n, 3) x, y, z cells) turned by the piece's yaw, placed at its origin and grown by BOX_MARGIN."""
    lo, hi = np.asarray(local_lo, dtype=float), np.asarray(local_hi, dtype=float)
    cx = np.stack([lo[:, 0], lo[:, 0], hi[:, 0], hi[:, 0]], axis=1)  # the four corners in x-y
    cy = np.stack([lo[:, 1], hi[:, 1], lo[:, 1], hi[:, 1]], axis=1)
    c, s = rows[:, P_COS, None], rows[:, P_SIN, None]
    wx, wy = c * cx - s * cy + rows[:, P_O, None], s * cx + c * cy + rows[:, P_O + 1, None]
    rows[:, P_LO] = np.floor(wx.min(axis=1) - BOX_MARGIN)
    rows[:, P_HI] = np.ceil(wx.max(axis=1) + BOX_MARGIN) + 1
    rows[:, P_LO + 1] = np.floor(wy.min(axis=1) - BOX_MARGIN)
    rows[:, P_HI + 1] = np.ceil(wy.max(axis=1) + BOX_MARGIN) + 1
    rows[:, P_LO + 2] = np.floor(rows[:, P_O + 2] + lo[:, 2] - BOX_MARGIN)
    rows[:, P_HI + 2] = np.ceil(rows[:, P_O + 2] + hi[:, 2] + BOX_MARGIN) + 1


def set_box(row: np.ndarray, local_lo, local_hi) -> None:
    """set_boxes for one piece's row (NPP,) and local extent (3 values each)."""
    set_boxes(row[None], np.atleast_2d(local_lo), np.atleast_2d(local_hi))


def sphere(centre, radius: float, part: int = 0, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A sphere (circle in 2-D) of `radius` cells at `centre` (cells)."""
    row = empty_rows(1)[0]
    row[P_KIND], row[P_PART], row[P_PART2], row[P_A] = SPHERE, part, -1, radius
    set_frame(row, centre, 0.0, velocity)
    set_box(row, (-radius,) * 3, (radius,) * 3)
    return row


def halfspace(point, yaw: float, extent: float, part: int = 0, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Solid where the local y < 0, the frame at `point` turned by `yaw` (yaw 0: solid below y = point y;
    pi: above); `extent` cells: half size of the box it may touch (the grid's size is enough)."""
    row = empty_rows(1)[0]
    row[P_KIND], row[P_PART], row[P_PART2] = HALFSPACE, part, -1
    set_frame(row, point, yaw, velocity)
    set_box(row, (-extent, -4.0, -extent), (extent, 0.0, extent))
    return row


def plate(origin, yaw: float, root: float, tip: float, span_root: float, span_tip: float, s0: float = 0.0,
          part: int = 0, velocity=(0.0, 0.0, 0.0), yaw_rate: float = 0.0,
          elliptic: bool = False) -> np.ndarray:
    """A trapezoidal plate in the local y = 0 plane: s = s0 - x from root to tip (cells), half-span linear
    from span_root to span_tip (3-D); `elliptic`: the elliptic planform of half-span span_root (module
    doc)."""
    row = empty_rows(1)[0]
    row[P_KIND], row[P_PART], row[P_PART2] = PLATE, part, -1
    row[P_A: P_A + 6] = s0, root, tip, span_root, span_tip, float(elliptic)
    set_frame(row, origin, yaw, velocity, yaw_rate)
    span = span_root if elliptic else max(span_root, span_tip)
    set_box(row, (s0 - tip, 0.0, -span), (s0 - root, 0.0, span))
    return row


def disk(centre, radius: float, yaw: float = 0.0, part: int = 0, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A zero-thickness disk of `radius` cells at `centre` in the plane through it whose normal is the
    local y axis (yaw 0: normal +y); 2-D: a segment of length 2 radius."""
    return plate(centre, yaw, -radius, radius, radius, radius, part=part, velocity=velocity, elliptic=True)


# ----------------------------------------------------------------------------------------- Taichi side
@ti.func
def local(par: ti.template(), k, p):
    """Local coordinates (x, y, z) of point p (list of dim) in piece k's frame (2-D: z = 0)."""
    dx, dy = p[0] - par[k, P_O], p[1] - par[k, P_O + 1]
    c, s = par[k, P_COS], par[k, P_SIN]
    z = 0.0
    if ti.static(len(p) == 3):
        z = p[2] - par[k, P_O + 2]
    return c * dx + s * dy, -s * dx + c * dy, z


@ti.func
def in_box(par: ti.template(), k, p):
    inside = True
    for a in ti.static(range(len(p))):
        inside = inside and par[k, P_LO + a] <= p[a] and p[a] < par[k, P_HI + a]
    return inside


@ti.func
def ellipse_phi(r, z, w, h, dim: ti.template()):
    """sqrt((r m / w)^2 + (z m / h)^2) - m, m = min(w, h); 2-D: |r| - w."""
    res = 0.0
    if ti.static(dim == 2):
        res = ti.abs(r) - w
    else:
        ww, hh = ti.max(w, 1e-6), ti.max(h, 1e-6)
        m = ti.min(ww, hh)
        res = ti.sqrt((r * m / ww) ** 2 + (z * m / hh) ** 2) - m
    return res


@ti.func
def profile_at(table: ti.template(), length, s):
    """(w, h) at arc length s (cells) from the uniform profile table spanning [0, length]."""
    u = ti.min(ti.max(s / length, 0.0), 1.0) * (TABLE - 1)
    i = ti.min(ti.cast(u, ti.i32), TABLE - 2)
    t = u - i
    return (table[i, 0] * (1.0 - t) + table[i + 1, 0] * t, table[i, 1] * (1.0 - t) + table[i + 1, 1] * t)


@ti.func
def piece_phi(par: ti.template(), table: ti.template(), k, p):
    """phi of solid piece k at p (cells; FAR outside its box and for plates)."""
    res = FAR
    kind = ti.cast(par[k, P_KIND], ti.i32)
    dim = ti.static(len(p))
    if kind != PLATE and in_box(par, k, p):
        x, y, z = local(par, k, p)
        if kind == SECTION:
            w, h = profile_at(table, par[k, P_A + 3], par[k, P_A] - x)
            res = ti.max(ellipse_phi(y, z, w, h, dim), ti.max(par[k, P_A + 1] - x, x - par[k, P_A + 2]))
        elif kind == JOINT:
            front = (p[0] - par[k, P_O]) * par[k, P_A + 2] + (p[1] - par[k, P_O + 1]) * par[k, P_A + 3]
            r = ti.sqrt(x * x + y * y)
            res = ti.max(ellipse_phi(r, z, par[k, P_A], par[k, P_A + 1], dim), ti.max(front, -x))
        elif kind == SPHERE:
            res = ti.sqrt(x * x + y * y + z * z) - par[k, P_A]
        elif kind == HALFSPACE:
            res = y
    return res


@ti.func
def body_phi(par: ti.template(), table: ti.template(), n, p):
    """(phi, piece) of the body at p: the minimum over its n pieces and the piece that gives it."""
    return masked_phi(par, table, n, p, -1)  # every bit set


@ti.func
def body_phi_near(par: ti.template(), table: ti.template(), n, p, reach):
    """(phi, piece, near) as body_phi, and the bit mask of the pieces whose phi at p is below `reach`: with
    phi's Lipschitz constant L, only those can reach into the segments from p shorter than reach / L."""
    best, arg, near = FAR, -1, 0
    for k in range(n):
        v = piece_phi(par, table, k, p)
        if v < reach:
            near |= 1 << k
        if v < best:
            best, arg = v, k
    return best, arg, near


@ti.func
def masked_phi(par: ti.template(), table: ti.template(), n, p, mask):
    """(phi, piece) as body_phi over only the pieces of the bit mask `mask` (FAR, -1 for none)."""
    best, arg = FAR, -1
    for k in range(n):
        if (mask >> k) & 1:
            v = piece_phi(par, table, k, p)
            if v < best:
                best, arg = v, k
    return best, arg


@ti.func
def blend(par: ti.template(), k, p):
    """Weight of a JOINT piece's back link at p (0 at the front link's end plane, 1 at the back link's
    start plane); 1 for every other kind."""
    res = 1.0
    if ti.cast(par[k, P_KIND], ti.i32) == JOINT:
        x, _, _ = local(par, k, p)
        behind = -((p[0] - par[k, P_O]) * par[k, P_A + 2] + (p[1] - par[k, P_O + 1]) * par[k, P_A + 3])
        res = ti.min(ti.max(behind / ti.max(behind + x, 1e-9), 0.0), 1.0)
    return res


@ti.func
def wall_velocity(par: ti.template(), k, p):
    """Rigid velocity (list of dim, cells/step) of piece k at p: v_o + omega x (p - o), the yaw rate of a
    JOINT blended between its front (P_A + 4) and back link."""
    a = blend(par, k, p)
    omega = par[k, P_W]
    if ti.cast(par[k, P_KIND], ti.i32) == JOINT:
        omega = a * par[k, P_W] + (1.0 - a) * par[k, P_A + 4]
    dx, dy = p[0] - par[k, P_O], p[1] - par[k, P_O + 1]
    v = (par[k, P_V] - omega * dy, par[k, P_V + 1] + omega * dx, par[k, P_V + 2])
    return [v[a] for a in ti.static(range(len(p)))]


@ti.func
def in_planform(par: ti.template(), k, x, z, grow):
    """Whether the local point (x, 0, z) lies on plate k's planform grown by `grow` cells (2-D: z = 0)."""
    s = par[k, P_A] - x
    root, tip = par[k, P_A + 1], par[k, P_A + 2]
    t = ti.min(ti.max((s - root) / ti.max(tip - root, 1e-9), 0.0), 1.0)
    span = par[k, P_A + 3] * (1.0 - t) + par[k, P_A + 4] * t
    if par[k, P_A + 5] > 0.0:  # elliptic
        e = 2.0 * t - 1.0
        span = par[k, P_A + 3] * ti.sqrt(ti.max(1.0 - e * e, 0.0))
    return root - grow <= s and s <= tip + grow and ti.abs(z) <= span + grow


@ti.func
def plate_crossing(par: ti.template(), k, p0, p1):
    """Fraction t in [0, 1) of the segment p0 -> p1 where it crosses plate k (NO_HIT: it does not). The
    sides are local y >= 0 and y < 0, so a point on the plane belongs to the + side."""
    res = NO_HIT
    x0, y0, z0 = local(par, k, p0)
    x1, y1, z1 = local(par, k, p1)
    if (y0 >= 0.0) != (y1 >= 0.0):
        t = y0 / (y0 - y1)
        if in_planform(par, k, x0 + t * (x1 - x0), z0 + t * (z1 - z0), 0.0):
            res = ti.min(t, 0.999999)
    return res


@ti.func
def plate_side(par: ti.template(), k, p):
    """1 (local y >= 0) or 2 for a point within 2 cells of plate k's plane over its planform grown by 2
    cells (a diagonal link reaches 1.41 cells along the plate), else 0."""
    res = 0
    x, y, z = local(par, k, p)
    if ti.abs(y) < 2.0 and in_planform(par, k, x, z, 2.0):
        res = ti.select(y >= 0.0, 1, 2)
    return res
