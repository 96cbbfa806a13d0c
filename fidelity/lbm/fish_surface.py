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

Marker velocities are the skin's material velocity at the marker (the no-slip wall velocity; on a link's
rigid part its rigid-body velocity there). While the joints move, a body marker also slides along its
line as the line stretches, so the time derivative of its position differs from that velocity by a
tangential term (up to 4 % of the largest marker speed in bench/fish_surface_speed.py's state, joints at
3 rad/s); fin markers are material points.

Cost: `pose` is called every physics step, so the LBS is evaluated in its linear form (per station, per
line coefficients, two small matrix products), the arc lengths from per-station Gram matrices, and the
equal-arc-length search for all lines in one `searchsorted`; no Python loop over links or lines.

Weights: 3-D surface area per marker (m^2); 2-D outline length per marker (m), with `depth` (m) the
height that turns per-unit-depth forces into forces: each link's mean body height (the mean of 2h(s)
over the link), blended across the joints by the skinning weights, and the fin's mean span on the fin.
Piecewise constant rather than the local 2h(s): weights that vary along a closed outline break the
cancellation of the pressure forces on it, and with 2h(s) a travelling-wave gait in D2Q9 swam backwards
(-0.21 BL/s at dx = 0.02 m; +0.31 BL/s with these heights). World frame, SI units.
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

    def link_of(self, s) -> np.ndarray:
        """Index of the link that holds arc length s (m from the nose; the fin is on the last link)."""
        return np.searchsorted(self.link_starts[1:], s, side="right")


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


def link_heights(profile: Profile, n: int = 4000) -> np.ndarray:
    """Mean body height 2h(s) (m) over each link's share of the body (the fin excluded), (N_LINKS,)."""
    s = (np.arange(n) + 0.5) * profile.s[-1] / n
    link = profile.link_of(s)
    count = np.maximum(np.bincount(link, None, N_LINKS), 1)
    return np.bincount(link, 2 * profile.at(s)[1], N_LINKS) / count


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out = a x b for arrays with the vector components on the first axis, (3, ...) (broadcasting)."""
    np.subtract(a[1] * b[2], a[2] * b[1], out=out[0])
    np.subtract(a[2] * b[0], a[0] * b[2], out=out[1])
    np.subtract(a[0] * b[1], a[1] * b[0], out=out[2])
    return out


def retracted(profile: Profile, retraction: float) -> Profile:
    """`profile` with every half-width, half-height and fin half-span shrunk by `retraction` (m), at
    least to a tenth of its value: the marker surface placed inside the skin, for a diffuse interface
    whose immersed boundary drags about a cell of fluid beyond its markers (Breugem 2012 retract by a
    fixed fraction of the cell; fish_added_mass measures the layer)."""
    def shrink(x):
        return np.maximum(np.asarray(x) - retraction, 0.1 * np.asarray(x))

    root, tip, span_root, span_tip = profile.fin
    return Profile(profile.s, shrink(profile.half_width), shrink(profile.half_height), profile.link_starts,
                   (root, tip, float(shrink(span_root)), float(shrink(span_tip))))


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
                 oversample: int = 8, retraction: float = 0.0):
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        if spacing <= 0:
            raise ValueError(f"marker spacing must be positive, got {spacing} m")
        if int(oversample) != oversample or oversample < 1:
            raise ValueError(f"oversample (dense points per marker spacing) must be a positive integer, "
                             f"got {oversample}")
        if retraction < 0:
            raise ValueError(f"marker retraction must be >= 0, got {retraction} m")
        self.model, self.dim, self.spacing = model, dim, spacing
        outer = profile_from_model(model)  # the skin
        self.profile = prof = retracted(outer, retraction)  # where the markers lie
        first = model.body("link0").id
        self._links = slice(first, first + N_LINKS)
        self._root = model.body_rootid[first]
        body_end = prof.s[-1]

        # dense material lines: line l at angle a_l around the section, station m at arc length s_m;
        # rest point (-s_m, sin(a_l) w(s_m), cos(a_l) h(s_m)) in the straight fish's head frame
        s_dense = np.linspace(0.0, body_end, int(oversample) * math.ceil(body_end / spacing) + 1)
        w, h = prof.at(s_dense)
        if dim == 2:
            angles = np.array([math.pi / 2, -math.pi / 2])  # left (+y) and right (-y) sides
        else:
            n_lines = max(4, math.ceil(_ellipse_perimeter(w, h).max() / spacing))
            angles = (np.arange(n_lines) + 0.5) * 2 * math.pi / n_lines
        lines, stations = len(angles), len(s_dense)
        sin, cos = np.sin(angles), (np.cos(angles) if dim == 3 else np.zeros(lines))
        rest = np.stack([np.broadcast_to(-s_dense, (lines, stations)), np.outer(sin, w), np.outer(cos, h)],
                        axis=-1)
        rest_len = np.linalg.norm(np.diff(rest, axis=1), axis=-1).sum(axis=1)
        self.n_along = math.ceil(rest_len.max() / spacing)
        self.n_lines = lines
        self._u = (np.arange(self.n_along) + 0.5) / self.n_along  # marker arc-length fractions

        # LBS is linear in the rest point: a dense point is X = A_m + sin(a_l) B_m (+ cos(a_l) C_m in 3-D),
        # A_m = sum_k W_mk (t_k + (c_k - s_m) R_k e_x), B_m = w_m sum_k W_mk R_k e_y,
        # C_m = h_m sum_k W_mk R_k e_z (W: skinning weights, c_k: arc length of link k's origin);
        # V alike with v_k and omega_k x R_k e_*. `_coef` (dim * M, 4 * N_LINKS): the factors of the four
        # `_link_features` of every link in A_m, B_m (, C_m); `_line_coef` (L, dim): 1, sin(a_l) (, cos(a_l)).
        skin = self._skinning(s_dense, blend)  # (M, N_LINKS)
        zero = np.zeros_like(skin)
        blocks = [[skin, skin * (prof.link_starts - s_dense[:, None]), zero, zero],
                  [zero, zero, skin * w[:, None], zero],
                  [zero, zero, zero, skin * h[:, None]]][:dim]
        self._coef = np.concatenate([np.concatenate(b, axis=1) for b in blocks])
        self._line_coef = np.stack([np.ones(lines), sin, cos][:dim], axis=1)  # (L, dim)
        # |X_m+1 - X_m|^2 on line l = sum_ij c_li c_lj (S_i,m+1 - S_i,m).(S_j,m+1 - S_j,m), S = A, B (, C)
        self._line_gram = (self._line_coef[:, :, None] * self._line_coef[:, None]).reshape(lines, dim * dim)
        # buffers reused by every pose (never returned): link features, dense points, arc lengths (m)
        self._features = np.empty((6, 4, N_LINKS))
        self._dense = np.empty((lines * stations, 6))
        self._arc = np.zeros((lines, stations))
        self._arc_norm = np.empty((lines, stations))

        # equal-arc-length search on all lines at once: line l's normalised arc length lies in [2l, 2l + 1]
        self._line_offset = 2.0 * np.arange(lines)[:, None]
        self._queries = (self._u[None] + self._line_offset).ravel()
        self._line_first = np.repeat(np.arange(lines) * stations, self.n_along)  # flat index of line starts
        # static station attributes interpolated at the markers: skinning weights, line width per marker
        # along the line (3-D: circumferential width of a line / n_along, for area weights; 2-D:
        # 1 / n_along) and arc length s; and their steps
        line_width = _ellipse_perimeter(w, h) / lines if dim == 3 else np.ones_like(w)
        self._static = np.concatenate([skin, line_width[:, None] / self.n_along, s_dense[:, None]], axis=1)
        self._static_step = np.diff(self._static, axis=0)

        # caudal fin: rigid on the last link, fixed material points
        root, tip, span_root, span_tip = prof.fin
        n_fin = max(2, math.ceil((tip - root) / spacing))
        ds = (tip - root) / n_fin
        fin_pts, fin_w, fin_depth = [], [], []  # fin_depth: local span 2 * half (m)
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
        self._fin_local = np.array(fin_pts) + [prof.link_starts[-1], 0.0, 0.0]  # in the last link's frame
        n_body = lines * self.n_along
        # pose-independent parts of every pose's arrays: the fin's rows
        self._fin_weight = np.array(fin_w)
        self._fin_depth = np.full(len(fin_pts), np.mean(fin_depth))
        self.link_depth = link_heights(outer)  # (N_LINKS,) m, 2-D depth of each link's body markers
        self._fin_link = np.zeros((len(fin_pts), N_LINKS))
        self._fin_link[:, -1] = 1.0
        self._n_body = n_body

    def __len__(self) -> int:
        return self._n_body + len(self._fin_local)

    def _skinning(self, s: np.ndarray, blend: float) -> np.ndarray:
        """(M, N_LINKS) LBS weights of the material points at arc lengths s (rows sum to 1)."""
        prof = self.profile
        joints = prof.link_starts[1:]
        weights = np.zeros((len(s), N_LINKS))
        weights[np.arange(len(s)), prof.link_of(s)] = 1.0
        lengths = np.diff(np.append(prof.link_starts, prof.s[-1]))
        for j, (sj, wj) in enumerate(zip(joints, prof.at(joints)[0], strict=True)):
            b = min(max(blend * wj * math.radians(60), self.spacing), 0.5 * min(lengths[j], lengths[j + 1]))
            zone = np.abs(s - sj) < b
            t = (s[zone] - (sj - b)) / (2 * b)  # 0 at the front of the zone, 1 at its back
            weights[zone] = 0.0
            weights[zone, j], weights[zone, j + 1] = 1 - t, t
        return weights

    def _link_features(self, data: mujoco.MjData) -> np.ndarray:
        """(6, 4, N_LINKS) buffer: for link k, [:, 0, k] = (t, v) the frame origin's position (m) and velocity
        (m/s); [:, 1 + j, k] = (R e_j, omega x R e_j) with R the link's rotation, omega its angular velocity
        (rad/s); world frame. From `data.xpos`, `xmat` and `cvel` (MuJoCo's spatial velocity, linear part at
        the centre of mass of the root's subtree)."""
        links, out = self._links, self._features
        cvel = data.cvel[links].T  # (6, N_LINKS): angular, linear velocity at subtree_com[root]
        out[:3, 0] = data.xpos[links].T
        out[:3, 1:] = data.xmat[links].reshape(N_LINKS, 3, 3).transpose(1, 2, 0)  # R_k[i, j] at [i, 1 + j, k]
        lever = out[:3].copy()
        lever[:, 0] -= data.subtree_com[self._root][:, None]
        _cross(cvel[:3, None], lever, out=out[3:])
        out[3:, 0] += cvel[3:]  # velocity of the frame origin
        return out

    def _dense_lines(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Station terms A, B (, C) (dim, M, 6) and the dense material points (n_lines * M, 6), line after
        line (a buffer): positions (m) then velocities (m/s), world frame."""
        features = self._link_features(data).reshape(6, 4 * N_LINKS)
        stations = (self._coef @ features.T).reshape(self.dim, -1, 6)
        np.matmul(self._line_coef, stations.reshape(self.dim, -1), out=self._dense.reshape(self.n_lines, -1))
        return stations, self._dense

    def pose(self, data: mujoco.MjData) -> SurfacePose:
        """Markers for the state in `data` (world frame), in new arrays: see `SurfacePose`."""
        n_body, n_along, arc = self._n_body, self.n_along, self._arc
        stations, dense = self._dense_lines(data)
        # the dense segment lengths of every line from the Gram matrices of the stations' position steps
        step = np.diff(stations[:, :, :3], axis=1)  # (dim, M - 1, 3)
        gram = np.einsum("imc,jmc->ijm", step, step).reshape(self.dim ** 2, -1)
        np.cumsum(np.sqrt(self._line_gram @ gram), axis=1, out=arc[:, 1:])
        total = arc[:, -1:]
        if not np.isfinite(total).all():
            raise ValueError("the links' poses in data are not finite: pose() needs a finite state after "
                             "mj_forward")
        # markers at equal arc-length fractions of each posed line: one search over all lines' normalised
        # arcs; line l's run from 2l to exactly 2l + 1 and its queries lie strictly inside, so each marker
        # lies between stations lo and lo + 1 of its own line, 0 <= lo <= M - 2
        arc_norm = np.divide(arc, total, out=self._arc_norm)
        arc_norm += self._line_offset
        lo = np.searchsorted(arc_norm.ravel(), self._queries)
        lo -= self._line_first + 1
        first = lo + self._line_first  # index of station lo in the flat dense arrays
        a0, a1 = np.take(arc, first), np.take(arc, first + 1)
        frac = (((self._u[None] * total).ravel() - a0) / np.maximum(a1 - a0, 1e-15))[:, None]
        kin = np.take(dense, first + 1, axis=0)  # linear interpolation between the stations, in place
        kin0 = np.take(dense, first, axis=0)
        kin -= kin0
        kin *= frac
        kin += kin0  # (n_body, 6)
        static = np.take(self._static_step, lo, axis=0)
        static *= frac
        static += np.take(self._static, lo, axis=0)
        features = self._features  # the fin: rigid on the last link, X = t + R p, V = v + (omega x R) p
        fin = self._fin_local @ features[:, 1:, -1].T + features[:, 0, -1]

        n = n_body + len(fin)
        positions, velocities = np.empty((n, 3)), np.empty((n, 3))
        positions[:n_body], velocities[:n_body] = kin[:, :3], kin[:, 3:]
        positions[n_body:], velocities[n_body:] = fin[:, :3], fin[:, 3:]
        weights, depth, link_weights = np.empty(n), np.empty(n), np.empty((n, N_LINKS))
        weights[:n_body] = (static[:, -2].reshape(self.n_lines, n_along) * total).ravel()  # x line length
        weights[n_body:] = self._fin_weight
        depth[:n_body] = static[:, :N_LINKS] @ self.link_depth
        depth[n_body:] = self._fin_depth
        link_weights[:n_body], link_weights[n_body:] = static[:, :N_LINKS], self._fin_link
        return SurfacePose(positions=positions, velocities=velocities, weights=weights,
                           link_weights=link_weights, depth=depth)

    def link_wrenches(self, data: mujoco.MjData, pose: SurfacePose, forces: np.ndarray) -> np.ndarray:
        """Marker forces (N, 3) N at `pose` summed onto the links by their skinning weights.

        Returns (N_LINKS, 6): force (N) and torque about each link's centre of mass (N*m), world frame,
        the layout of MuJoCo's `xfrc_applied`. Total force and total torque are conserved exactly.
        """
        forces = np.asarray(forces, dtype=float)
        if forces.shape != pose.positions.shape:
            raise ValueError(f"forces must be one 3-vector per marker, shape {pose.positions.shape}; "
                             f"got {forces.shape}")
        com = data.xipos[self._links]
        ref = com[0]  # moments summed about a point on the fish, then moved to each link's centre of mass
        terms = np.empty((6, len(forces)))  # per marker: force, moment about ref
        terms[:3] = forces.T
        _cross((pose.positions - ref).T, terms[:3], out=terms[3:])
        wrench = pose.link_weights.T @ terms.T  # (N_LINKS, 6) about ref
        wrench[:, 3:] -= _cross((com - ref).T, wrench[:, :3].T, out=np.empty((3, N_LINKS))).T
        return wrench
