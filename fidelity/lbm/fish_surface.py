"""Lagrangian markers on the fish's surface, posed by linear blend skinning (LBS) of the MuJoCo links.

Geometry comes from the hull meshes of `xml/fish.xml` (one source of truth): the lofted rings of each
link's mesh give the half-width w(s) and half-height h(s) of the elliptical body section at arc length
s from the nose; the caudal-fin mesh gives the fin's span.

The body surface is a set of material lines running nose to peduncle: in 2-D the two sides of the
horizontal section (y = +-w(s)); in 3-D `n_lines` lines at fixed angles around the elliptical sections.
Each line is densely sampled and posed by LBS: near joint j its points are skinned to both neighbouring
links with weights varying linearly across a zone of half-width b_j (up to half the shorter link), so
X = sum_k w_k (R_k p_k + t_k) is continuous and smooth where the joint bends; velocities likewise from
each link's rigid motion. The markers are then placed at equal arc-length intervals along each posed
line, so bending cannot open gaps on the convex side nor pile markers up on the concave side: spacing
there is the line's stretched or shortened length over a fixed marker count. The caudal fin is rigid on
the last link (a midline segment in 2-D, a sheet in 3-D).

Weights: 3-D surface area per marker (m^2); 2-D outline length per marker (m), with `depth` the local
body height 2h(s) (m) to turn per-unit-depth forces into forces. World frame, SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from fidelity.body import N_LINKS


@dataclass(frozen=True)
class Profile:
    """Body sections along arc length s (m from the nose) and the link layout."""

    s: np.ndarray  # stations (m)
    half_width: np.ndarray  # m
    half_height: np.ndarray  # m
    link_starts: np.ndarray  # (N_LINKS,) arc length of each link frame's origin (joints: [1:])
    fin: tuple[float, float, float, float]  # s_root, s_tip, half-span at root, at tip (m)

    def at(self, s) -> tuple[np.ndarray, np.ndarray]:
        return np.interp(s, self.s, self.half_width), np.interp(s, self.s, self.half_height)


def _geom_vertices(model: mujoco.MjModel, geom: str) -> np.ndarray:
    """Mesh vertices of a geom in its body's frame (MuJoCo stores them in the mesh's inertial frame)."""
    gid = model.geom(geom).id
    mid = model.geom_dataid[gid]
    start, count = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[gid])
    return model.mesh_vert[start:start + count] @ rot.reshape(3, 3).T + model.geom_pos[gid]


def profile_from_model(model: mujoco.MjModel) -> Profile:
    """Read the body profile from the hull meshes and link offsets of the compiled fish model."""
    starts = [0.0]
    for i in range(1, N_LINKS):
        starts.append(starts[-1] - float(model.body_pos[model.body(f"link{i}").id][0]))
    rings: dict[float, tuple[float, float]] = {}
    for i in range(N_LINKS):
        v = _geom_vertices(model, f"hull{i}")
        x = np.round(v[:, 0], 6)
        for ring_x in np.unique(x):
            ring = v[x == ring_x]
            rings[round(starts[i] - ring_x, 6)] = (np.abs(ring[:, 1]).max(), np.abs(ring[:, 2]).max())
    s = np.array(sorted(rings))
    w, h = np.array([rings[k] for k in s]).T
    fin = _geom_vertices(model, "caudal_fin")
    fin_s = starts[-1] - fin[:, 0]
    root, tip = fin_s.min(), fin_s.max()
    span = [np.abs(fin[np.isclose(fin_s, end), 2]).max() for end in (root, tip)]
    return Profile(s=s, half_width=w, half_height=h, link_starts=np.asarray(starts),
                   fin=(root, tip, span[0], span[1]))


def _skew(w: np.ndarray) -> np.ndarray:
    """(n, 3, 3) cross-product matrices: _skew(w) @ r = w x r."""
    out = np.zeros((len(w), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return out


def _ellipse_perimeter(a, b):
    """Ramanujan's approximation (m)."""
    return math.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))


@dataclass(frozen=True)
class SurfacePose:
    """Markers at one instant (world frame): positions (N, 3) m, velocities (N, 3) m/s, weights (N,)
    (area m^2 in 3-D, outline length m in 2-D), skinning weights onto the links (N, N_LINKS) and the
    local body height (N,) m (2-D: per-unit-depth forces times depth give forces)."""

    positions: np.ndarray
    velocities: np.ndarray
    weights: np.ndarray
    link_weights: np.ndarray
    depth: np.ndarray


class FishSurface:
    """Marker layout on the fish and its pose from MuJoCo's `MjData` (after mj_forward).

    `pose(data)` gives the markers now (`SurfacePose`); `link_wrenches` maps marker forces back onto
    the links.
    """

    def __init__(self, model: mujoco.MjModel, spacing: float, dim: int = 3, blend: float = 1.0,
                 oversample: int = 8):
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        if spacing <= 0:
            raise ValueError(f"marker spacing must be positive, got {spacing} m")
        self.model, self.dim, self.spacing = model, dim, spacing
        self.profile = prof = profile_from_model(model)
        self._first_link = model.body("link0").id
        body_end = prof.s[-1]

        # dense material lines: (n_lines, M, 3) rest points in the straight fish's head frame
        s_dense = np.linspace(0.0, body_end, oversample * math.ceil(body_end / spacing) + 1)
        w, h = prof.at(s_dense)
        if dim == 2:
            angles = np.array([math.pi / 2, -math.pi / 2])  # left (+y) and right (-y) sides
        else:
            n_lines = max(4, math.ceil(_ellipse_perimeter(w, h).max() / spacing))
            angles = (np.arange(n_lines) + 0.5) * 2 * math.pi / n_lines
        y = np.outer(np.sin(angles), w)
        z = np.outer(np.cos(angles), h) if dim == 3 else np.zeros_like(y)
        self._dense_rest = np.stack([np.broadcast_to(-s_dense, y.shape), y, z], axis=-1)
        self._dense_weights = self._skinning(s_dense, blend)
        lines = len(angles)
        # pose-independent: each dense point relative to each link's frame origin, its skinning weight per
        # link, and the static attributes interpolated with the markers (skinning weights, line width)
        self._dense_local = (self._dense_rest.reshape(1, -1, 3)
                             + (prof.link_starts[:, None] * [1.0, 0.0, 0.0])[:, None])  # (links, P, 3)
        self._dense_skin = np.tile(self._dense_weights, (lines, 1)).T[:, :, None]  # (links, P, 1)
        rest_len = np.linalg.norm(np.diff(self._dense_rest, axis=1), axis=-1).sum(axis=1)
        self.n_along = math.ceil(rest_len.max() / spacing)
        self._u = (np.arange(self.n_along) + 0.5) / self.n_along  # marker arc-length fractions
        # circumferential width of a line at each dense station (3-D area weights)
        line_width = _ellipse_perimeter(w, h) / lines if dim == 3 else np.ones_like(w)
        self._dense_static = np.concatenate(
            [np.broadcast_to(self._dense_weights, (lines, *self._dense_weights.shape)),
             np.broadcast_to(line_width[None, :, None], (lines, len(w), 1)),
             np.broadcast_to(s_dense[None, :, None], (lines, len(w), 1))], axis=-1)

        # caudal fin: rigid on the last link, fixed material points
        root, tip, span_root, span_tip = prof.fin
        n_fin = max(2, math.ceil((tip - root) / spacing))
        ds = (tip - root) / n_fin
        fin_pts, fin_w, fin_depth = [], [], []
        for s in root + (np.arange(n_fin) + 0.5) * ds:
            half = float(np.interp(s, [root, tip], [span_root, span_tip]))
            if dim == 2:
                fin_pts.append([-s, 0.0, 0.0])
                fin_w.append(ds)
                fin_depth.append(2 * half)
            else:
                n_z = max(2, math.ceil(2 * half / spacing))
                for zf in -half + (np.arange(n_z) + 0.5) * 2 * half / n_z:
                    fin_pts.append([-s, 0.0, zf])
                    fin_w.append(ds * 2 * half / n_z)
                    fin_depth.append(2 * half)
        self._fin_rest = np.array(fin_pts)
        self._fin_weight = np.array(fin_w)
        last = N_LINKS - 1
        self._fin_local = self._fin_rest + [prof.link_starts[last], 0.0, 0.0]

        self._fin_depth = np.array(fin_depth)
        self.n_lines = lines

    def __len__(self) -> int:
        return self.n_lines * self.n_along + len(self._fin_rest)

    def _skinning(self, s: np.ndarray, blend: float) -> np.ndarray:
        """(M, N_LINKS) LBS weights of the material points at arc lengths s (rows sum to 1)."""
        prof = self.profile
        joints = prof.link_starts[1:]
        weights = np.zeros((len(s), N_LINKS))
        weights[np.arange(len(s)), np.searchsorted(joints, s, side="right")] = 1.0
        lengths = np.diff(np.append(prof.link_starts, prof.s[-1]))
        for j, (sj, wj) in enumerate(zip(joints, prof.at(joints)[0], strict=True)):
            b = min(max(blend * wj * math.radians(60), self.spacing), 0.5 * min(lengths[j], lengths[j + 1]))
            zone = np.abs(s - sj) < b
            t = (s[zone] - (sj - b)) / (2 * b)  # 0 at the front of the zone, 1 at its back
            weights[zone] = 0.0
            weights[zone, j], weights[zone, j + 1] = 1 - t, t
        return weights

    def _link_motion(self, data: mujoco.MjData):
        """Rotation (N_LINKS, 3, 3), origin (N_LINKS, 3), linear velocity (N_LINKS, 3) of the frame
        origin and angular velocity (N_LINKS, 3) of each link, world frame."""
        ids = slice(self._first_link, self._first_link + N_LINKS)
        twist = np.empty(6)
        lin, ang = np.empty((N_LINKS, 3)), np.empty((N_LINKS, 3))
        for k in range(N_LINKS):
            mujoco.mj_objectVelocity(self.model, data, mujoco.mjtObj.mjOBJ_BODY, ids.start + k, twist, 0)
            ang[k], lin[k] = twist[:3], twist[3:]  # linear part: velocity of the link's centre of mass
        lin += np.cross(ang, data.xpos[ids] - data.xipos[ids])  # -> velocity of the frame origin
        return data.xmat[ids].reshape(N_LINKS, 3, 3), data.xpos[ids], lin, ang

    def pose(self, data: mujoco.MjData) -> SurfacePose:
        """Markers for the state in `data` (world frame): see `SurfacePose`."""
        rot, origin, lin, ang = self._link_motion(data)
        shape = self._dense_rest.shape
        r = self._dense_local @ rot.transpose(0, 2, 1)  # (links, P, 3): world offsets from each link origin
        x = r + origin[:, None]
        v = lin[:, None] + r @ _skew(ang).transpose(0, 2, 1)  # v_origin + omega x r
        W = self._dense_skin
        X, V = (W * x).sum(axis=0).reshape(shape), (W * v).sum(axis=0).reshape(shape)
        arc = np.concatenate([np.zeros((len(X), 1)),
                              np.cumsum(np.linalg.norm(np.diff(X, axis=1), axis=-1), axis=1)], axis=1)
        # markers at equal arc-length fractions of each posed line: interpolate all attributes at once
        lines = len(X)
        attrs = np.concatenate([X, V, self._dense_static], axis=-1)  # (L, M, 3 + 3 + N_LINKS + 2)
        target = self._u[None] * arc[:, -1:]  # (L, n)
        hi = np.stack([np.searchsorted(arc[i], target[i]) for i in range(lines)]).clip(1, arc.shape[1] - 1)
        rows = np.arange(lines)[:, None]
        a0, a1 = arc[rows, hi - 1], arc[rows, hi]
        frac = ((target - a0) / np.maximum(a1 - a0, 1e-15))[..., None]
        at = (1 - frac) * attrs[rows, hi - 1] + frac * attrs[rows, hi]  # (L, n, C)
        at = at.reshape(lines * self.n_along, -1)
        pos, vel, link_w = at[:, 0:3], at[:, 3:6], at[:, 6:6 + N_LINKS]
        weight = at[:, -2] * np.repeat(arc[:, -1], self.n_along) / self.n_along
        depth = 2 * self.profile.at(at[:, -1])[1]
        last = N_LINKS - 1
        fin_x = self._fin_local @ rot[last].T + origin[last]
        fin_v = lin[last] + np.cross(ang[last], fin_x - origin[last])
        fin_link = np.zeros((len(fin_x), N_LINKS))
        fin_link[:, last] = 1.0
        return SurfacePose(positions=np.concatenate([pos, fin_x]), velocities=np.concatenate([vel, fin_v]),
                           weights=np.concatenate([weight, self._fin_weight]),
                           link_weights=np.concatenate([link_w, fin_link]),
                           depth=np.concatenate([depth, self._fin_depth]))

    def link_wrenches(self, data: mujoco.MjData, pose: SurfacePose, forces: np.ndarray) -> np.ndarray:
        """Marker forces (N, 3) N at `pose` summed onto the links by their skinning weights.

        Returns (N_LINKS, 6): force (N) and torque about each link's centre of mass (N*m), world frame,
        the layout of MuJoCo's `xfrc_applied`. Total force and total torque are conserved exactly.
        """
        com = data.xipos[self._first_link:self._first_link + N_LINKS]
        shares = pose.link_weights[:, :, None] * forces[:, None, :]  # (N, links, 3)
        torque = np.cross(pose.positions[:, None, :] - com[None], shares).sum(axis=0)
        return np.concatenate([shares.sum(axis=0), torque], axis=1)
