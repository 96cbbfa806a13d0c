"""The LBM solver: fused pull-stream + collide on a lane layout, with boundaries, forcing and readouts.

Everything here is in lattice units (dx = dt = 1, reference density 1); see units.py for SI conversion.
Natural indexing (x, y[, z]) is used for every public field and array: cell (i, j[, k]) sits at
coordinate (i, j[, k]).

Memory layout (internal): the populations live in ONE field `f` of L-wide fp32 vectors, indexed
(parity, direction, j). Lane l of block b holds x = l * (nx / L) + b, so one loop iteration updates L cells
along x with vector instructions, and the periodic wrap in x is a lane rotation. j = (b * ny + y) * nz + z
(3-D) or b * ny + y (2-D); each direction is padded so its stride is not a multiple of 4 KiB. The
CPU loop is parallel over (block, y) with a serial loop over the last axis. Populations are stored
shifted (g = f - w_i) and post-collision: a step pulls g from the neighbours (streaming, with the boundary
rules of boundary.py), collides and writes the other parity.

Forcing: `force` (natural layout, body-force density, lattice units) is read inside `force_box`
(default: the whole domain; set `solver.force_box = (lo, hi)` to restrict the read to a box, e.g. an
immersed body's bounding box, or `None` to ignore the field), plus the constant `body_force`.
`rho`/`vel` are filled on request (compute_moments, compute_unforced_moments, density(), velocity()),
not by step(): vel includes half the force (Guo), as the collision uses it.
"""

import numpy as np
import taichi as ti

from fidelity.lbm import boundary as bc
from fidelity.lbm import runtime
from fidelity.lbm.collision import check_operator, collide
from fidelity.lbm.lattice import dot_c, get_lattice, moments

MODE_STEP, MODE_UNFORCED, MODE_FORCED = 0, 1, 2
_PAD = 3  # vectors of padding per direction (breaks 4 KiB aliasing of the direction streams)


class LBMDivergenceError(RuntimeError):
    """The flow became non-finite or ran away (|u| above the solver's max_velocity)."""


def _lane_count(nx: int, lanes: int | None) -> int:
    if lanes is not None:
        if nx % lanes:
            raise ValueError(f"nx = {nx} is not a multiple of lanes = {lanes}")
        return lanes
    return next(n for n in (8, 4, 2, 1) if nx % n == 0)


@ti.data_oriented
class LBMSolver:
    """Lattice-Boltzmann fluid in a box (lattice units).

    shape: (nx, ny) for D2Q9 or (nx, ny, nz) for D3Q19; nu: lattice kinematic viscosity (> 0);
    collision: "regularized" (default, robust) or "bgk"; smagorinsky: LES constant C (None or 0: off);
    boundaries: boundary.Boundaries (default: periodic everywhere); check_every: steps between divergence
    checks (0: never); body_force: constant force density added everywhere (e.g. a pressure gradient);
    max_velocity: |u| above which the flow counts as diverged; lanes: cells per vector (default 8).
    """

    def __init__(self, shape: tuple[int, ...], lattice: str = "D3Q19", nu: float = 0.01,
                 collision: str = "regularized", smagorinsky: float | None = 0.1,
                 boundaries: bc.Boundaries | None = None, check_every: int = 100,
                 body_force: tuple[float, ...] | None = None, max_velocity: float = 0.5,
                 lanes: int | None = None):
        self.lattice = lat = get_lattice(lattice)
        self.dim = dim = lat.dim
        self.shape = shape = tuple(int(n) for n in shape)
        if len(shape) != dim or min(shape) < 1:
            raise ValueError(f"{lat.name} needs a shape of {dim} positive sizes, got {shape}")
        if not nu > 0:
            raise ValueError(f"lattice viscosity nu must be > 0 (tau = 3 nu + 1/2 > 1/2), got {nu}")
        self.nu = float(nu)
        self.tau = 3.0 * self.nu + 0.5
        self.collision = check_operator(collision)
        self.smagorinsky = float(smagorinsky or 0.0)
        if self.smagorinsky < 0:
            raise ValueError(f"smagorinsky constant must be >= 0, got {smagorinsky}")
        self.boundaries = boundaries or bc.Boundaries()
        self.faces = self.boundaries.resolve(dim)
        if len(self.boundaries.ambient_u) < dim:
            raise ValueError(f"ambient_u needs {dim} components, got {self.boundaries.ambient_u}")
        self.check_every = int(check_every)
        self.max_velocity = float(max_velocity)
        self.body_force = None if body_force is None else tuple(float(v) for v in body_force)
        if self.body_force is not None and len(self.body_force) != dim:
            raise ValueError(f"body_force needs {dim} components, got {body_force}")
        self._has_body_force = self.body_force is not None
        self.L = _lane_count(shape[0], lanes)
        self.nb = shape[0] // self.L
        self.rest = shape[1:]
        self.ncb = self.nb * int(np.prod(self.rest))
        self.stride = self.ncb + _PAD
        self._serial = runtime.is_cpu()
        amb = lat.equilibrium(self.boundaries.ambient_rho, np.array(self.boundaries.ambient_u[:dim]))
        self._g_ambient = [float(v) for v in amb - lat.w]
        self._lane_offsets = [lane * self.nb for lane in range(self.L)]
        self._has_sponge = any(f.sponge > 0 for f in self.faces)
        self._tang = [[a for a in range(dim) if a != k // 2] for k in range(2 * dim)]
        # static boundary tables per (direction, lane mode): candidate faces, free-slip ones, mirror subsets
        self._cands, self._slip, self._mirrors = {}, {}, {}
        for i in range(lat.q):
            for vec in (True, False):
                cands = bc.candidates(lat, self.faces, i, range(1, dim) if vec else range(dim))
                slip = [k for k, cd in enumerate(cands) if cd.kind == "free_slip"]
                self._cands[i, vec], self._slip[i, vec] = cands, slip
                self._mirrors[i, vec] = [(sub, bc.mirrored(lat, i, [cands[k].axis for k in sub]))
                                         for sub in bc.subsets(slip)]

        self.f = ti.Vector.field(self.L, ti.f32, shape=(2, lat.q, self.stride))
        self.rho = ti.field(ti.f32, shape=shape)
        self.vel = ti.Vector.field(dim, ti.f32, shape=shape)
        self.force = ti.Vector.field(dim, ti.f32, shape=shape)
        m = max(shape)
        self.wall_u = ti.Vector.field(dim, ti.f32, shape=(2 * dim,) + (m,) * (dim - 1))
        self._stat = ti.field(ti.f32, shape=())
        self._boxes = ti.field(ti.i32, shape=(4, dim))  # [lo, hi) of the sweep, [lo, hi) of the force read
        self._boxes_key = None
        self.force_box = (tuple([0] * dim), shape)
        self.steps = 0
        self._p = 0
        for name, face in zip(bc.face_names(dim), self.faces, strict=True):
            if face.moving:
                self.set_wall_velocity(name, face.velocity or (0.0,) * dim)
        self.initialize()

    # ----------------------------------------------------------------------------------- public API
    def step(self, n: int = 1) -> None:
        """Advance n fused stream+collide steps with the current force field; checks divergence every
        `check_every` steps (raises LBMDivergenceError)."""
        lo, hi = self._box(None)
        flo, fhi = self._box(self.force_box) if self.force_box is not None else (lo, lo)
        self._set_boxes(lo, hi, flo, fhi)
        for _ in range(int(n)):
            self._sweep(self._p, MODE_STEP)
            self._p ^= 1
            self.steps += 1
            if self.check_every and self.steps % self.check_every == 0:
                self.check()

    def compute_unforced_moments(self, lo: tuple[int, ...], hi: tuple[int, ...]) -> None:
        """In the box [lo, hi) write into rho/vel the moments rho and sum c f / rho (WITHOUT the force) of
        the populations the next step() will collide."""
        blo, bhi = self._box((lo, hi))
        self._set_boxes(blo, bhi, blo, blo)
        self._sweep(self._p, MODE_UNFORCED)

    def compute_moments(self, lo: tuple[int, ...] | None = None, hi: tuple[int, ...] | None = None) -> None:
        """As compute_unforced_moments, but vel = (sum c f + F/2) / rho with the current force (Guo);
        default box: the whole domain."""
        blo, bhi = self._box(None if lo is None else (lo, hi))
        flo, fhi = self._box(self.force_box) if self.force_box is not None else (blo, blo)
        self._set_boxes(blo, bhi, flo, fhi)
        self._sweep(self._p, MODE_FORCED)

    def initialize(self, rho: np.ndarray | float = 1.0, vel: np.ndarray | None = None) -> None:
        """Set every cell to the equilibrium of density rho (scalar or array of `shape`) and velocity vel
        (array shape + (dim,), default 0); resets nothing else (steps keeps counting)."""
        rho = np.broadcast_to(np.asarray(rho, dtype=np.float64), self.shape)
        vel = np.zeros(self.shape + (self.dim,)) if vel is None else np.asarray(vel, dtype=np.float64)
        if vel.shape != self.shape + (self.dim,):
            raise ValueError(f"vel must have shape {self.shape + (self.dim,)}, got {vel.shape}")
        self.set_populations(self.lattice.equilibrium(rho, vel))

    def populations(self) -> np.ndarray:
        """The populations the next step streams (post-collision), unshifted, float64 (Q, *shape)."""
        lanes = self.f.to_numpy()[self._p, :, : self.ncb].astype(np.float64)
        q = self.lattice.q
        g = lanes.reshape((q, self.nb) + self.rest + (self.L,))
        g = np.moveaxis(g, -1, 1).reshape((q,) + self.shape)
        return g + self.lattice.w.reshape((-1,) + (1,) * self.dim)

    def set_populations(self, f: np.ndarray) -> None:
        """Overwrite the stored (post-collision) populations with f, unshifted, shape (Q, *shape)."""
        q = self.lattice.q
        f = np.asarray(f, dtype=np.float64)
        if f.shape != (q,) + self.shape:
            raise ValueError(f"populations must have shape {(q,) + self.shape}, got {f.shape}")
        g = f - self.lattice.w.reshape((-1,) + (1,) * self.dim)
        g = g.reshape((q, self.L, self.nb) + self.rest)
        g = np.moveaxis(g, 1, -1).reshape(q, self.ncb, self.L)
        full = np.zeros((2, q, self.stride, self.L), dtype=np.float32)
        full[self._p, :, : self.ncb] = g
        full[1 - self._p, :, : self.ncb] = g
        self.f.from_numpy(full)

    def density(self) -> np.ndarray:
        """Density field (shape), float64."""
        self.compute_moments()
        return self.rho.to_numpy().astype(np.float64)

    def velocity(self) -> np.ndarray:
        """Velocity field (shape + (dim,)), float64, including half the force (Guo)."""
        self.compute_moments()
        return self.vel.to_numpy().astype(np.float64)

    def vorticity(self) -> np.ndarray:
        """Vorticity by central differences (periodic axes wrap, others one-sided at the faces):
        2-D: (nx, ny) scalar dv/dx - du/dy; 3-D: (nx, ny, nz, 3)."""
        u = self.velocity()
        d = [[self._diff(u[..., c], a) for a in range(self.dim)] for c in range(self.dim)]
        if self.dim == 2:
            return d[1][0] - d[0][1]
        return np.stack([d[2][1] - d[1][2], d[0][2] - d[2][0], d[1][0] - d[0][1]], axis=-1)

    def vorticity_slice(self, z: int, component: int = 2) -> np.ndarray:
        """One component (default z) of the 3-D vorticity in the plane z = const, (nx, ny)."""
        if self.dim != 3:
            raise ValueError("vorticity_slice is for 3-D solvers; use vorticity() in 2-D")
        if not 0 <= z < self.shape[2]:
            raise ValueError(f"z = {z} outside 0..{self.shape[2] - 1}")
        return self.vorticity()[:, :, z, component]

    def total_mass(self) -> float:
        """Sum of all populations (float64)."""
        return float(self.populations().sum())

    def total_momentum(self) -> np.ndarray:
        """Sum of c_i f_i over all cells of the populations the next step collides (float64, (dim,)).
        A step with force F adds exactly sum F to it (Guo forcing)."""
        f = self.populations().reshape(self.lattice.q, -1).sum(axis=1)
        return self.lattice.c.T.astype(np.float64) @ f

    def set_wall_velocity(self, face: str, velocity) -> None:
        """Velocity (lattice units) of a bounce_back/velocity_inlet face: a dim-vector, or an array over
        the face plane (tangential axes in x, y, z order) + (dim,)."""
        names = bc.face_names(self.dim)
        if face not in names:
            raise ValueError(f"unknown face {face!r}; use one of {names}")
        k = names.index(face)
        if not self.faces[k].moving:
            raise ValueError(f"face {face} is {self.faces[k].kind!r} without velocity; declare it as "
                             "velocity_inlet or bounce_back with velocity=... to give it a velocity")
        tang = tuple(n for a, n in enumerate(self.shape) if a != k // 2)
        arr = np.broadcast_to(np.asarray(velocity, dtype=np.float32), tang + (self.dim,))
        full = self.wall_u.to_numpy()
        full[(k,) + tuple(slice(0, n) for n in tang)] = arr
        self.wall_u.from_numpy(full)

    def check(self) -> None:
        """Raise LBMDivergenceError naming the step, the cell and the largest velocity when the stored
        populations are non-finite, have rho <= 0, or |u| > max_velocity (one reduction kernel)."""
        self._stat[None] = 0.0
        self._check_kernel(self._p)
        if self._stat[None] <= self.max_velocity**2:
            return
        f = self.populations()
        rho = f.sum(axis=0)
        with np.errstate(all="ignore"):
            u = np.einsum("qd,q...->...d", self.lattice.c.astype(np.float64), f) / rho[..., None]
            speed = np.sqrt((u * u).sum(axis=-1))
        bad = ~np.isfinite(speed) | ~(rho > 0)
        if bad.any():
            loc = tuple(int(v) for v in np.argwhere(bad)[0])
            what = f"non-finite or non-positive density/velocity (rho = {rho[loc]:.4g})"
        else:
            loc = tuple(int(v) for v in np.unravel_index(np.argmax(speed), speed.shape))
            what = f"runaway velocity |u| > max_velocity = {self.max_velocity}"
        finite = speed[np.isfinite(speed)]
        umax = float(finite.max()) if finite.size else float("nan")
        raise LBMDivergenceError(f"LBM diverged at step {self.steps}: {what} at cell {loc}; largest finite "
                                 f"|u| = {umax:.4g} (lattice units). Lower the lattice velocity, raise the "
                                 "viscosity or resolution, or use collision='regularized' with smagorinsky")

    # ----------------------------------------------------------------------------------- internals
    def _box(self, box) -> tuple[np.ndarray, np.ndarray]:
        if box is None:
            return np.zeros(self.dim, np.int32), np.array(self.shape, np.int32)
        lo, hi = (np.asarray(v, dtype=np.int64).reshape(-1) for v in box)
        if lo.size != self.dim or hi.size != self.dim:
            raise ValueError(f"box corners need {self.dim} components, got {lo} and {hi}")
        lo = np.clip(lo, 0, self.shape).astype(np.int32)
        hi = np.clip(hi, lo, self.shape).astype(np.int32)
        return lo, hi

    def _set_boxes(self, *corners) -> None:
        key = tuple(int(v) for c in corners for v in c)
        if key != self._boxes_key:
            self._boxes.from_numpy(np.array(key, dtype=np.int32).reshape(4, self.dim))
            self._boxes_key = key

    @staticmethod
    def _diff(a: np.ndarray, axis: int) -> np.ndarray:
        return np.gradient(a, axis=axis)

    @ti.func
    def _idx(self, b, r):
        j = b * self.rest[0] + r[0]
        if ti.static(self.dim == 3):
            j = j * self.rest[1] + r[1]
        return j

    @ti.func
    def _lane_x(self, b):
        return ti.Vector(self._lane_offsets, dt=ti.i32) + b

    @ti.func
    def _load(self, p, k, vec: ti.template(), cx: ti.template(), src):
        """Population k at source `src`: natural coordinates in point mode; in lane mode src[0] is the
        current block and the x shift -cx is applied as a block shift (lane rotation at the wrap)."""
        r = [src[a] for a in ti.static(range(1, self.dim))]
        res = self._zero(vec)
        if ti.static(not vec):
            xs = src[0]
            res = ti.Vector([self.f[p, k, self._idx(xs % self.nb, r)][xs // self.nb]])
        elif ti.static(cx == 0):
            res = self.f[p, k, self._idx(src[0], r)]
        elif ti.static(cx == 1):  # source x - 1: previous block, or the last block rotated by one lane
            b = src[0]
            v = self.f[p, k, self._idx(ti.select(b > 0, b - 1, self.nb - 1), r)]
            res = ti.select(b > 0, v, ti.Vector([v[(lane - 1) % self.L] for lane in ti.static(range(self.L))]))
        else:  # source x + 1: next block, or the first block rotated by one lane
            b = src[0]
            v = self.f[p, k, self._idx(ti.select(b < self.nb - 1, b + 1, 0), r)]
            res = ti.select(b < self.nb - 1, v,
                            ti.Vector([v[(lane + 1) % self.L] for lane in ti.static(range(self.L))]))
        return res

    @ti.func
    def _zero(self, vec: ti.template()):
        return ti.Vector([0.0] * (self.L if ti.static(vec) else 1), dt=ti.f32)

    @ti.func
    def _shift(self, pos, a: ti.template(), c: ti.template()):
        """Coordinate pos[a] - c, wrapped when axis a is periodic."""
        s = pos[a] - c
        if ti.static(c != 0):
            if ti.static(self.faces[2 * a].kind == "periodic"):
                s = ti.select(s < 0, s + self.shape[a], ti.select(s >= self.shape[a], s - self.shape[a], s))
        return s

    @ti.func
    def _nat(self, vec: ti.template(), pos):
        """Natural coordinates of the cell(s): lane-vector x in lane mode."""
        if ti.static(vec):
            return [self._lane_x(pos[0])] + [pos[a] for a in ti.static(range(1, self.dim))]
        else:
            return [pos[a] for a in ti.static(range(self.dim))]

    @ti.func
    def _lane_pos(self, vec: ti.template(), pos, lane: ti.template()):
        """Natural (scalar) coordinates of lane `lane` of the cell(s) pos."""
        if ti.static(vec):
            return [pos[0] + ti.static(self._lane_offsets[lane])] + [pos[a] for a in ti.static(range(1, self.dim))]
        else:
            return [pos[a] for a in ti.static(range(self.dim))]

    @ti.func
    def _pull(self, p, i: ti.template(), vec: ti.template(), pos):
        """Pre-collision population i of the cell(s) at pos, streamed with the boundary rules.
        vec: lane mode (pos[0] is the block, x faces are handled by the caller) or point mode (natural)."""
        cands = ti.static(self._cands[i, vec])
        res = self._zero(vec)
        if ti.static(len(cands) == 0):
            src = [pos[0]] + [self._shift(pos, a, int(self.lattice.c[i][a])) for a in ti.static(range(1, self.dim))]
            if ti.static(not vec):
                src[0] = self._shift(pos, 0, int(self.lattice.c[i][0]))
            res = self._load(p, i, vec, int(self.lattice.c[i][0]), src)
        else:
            outs = [self._outside(pos, cd) for cd in ti.static(cands)]
            code = 0
            for k in ti.static(range(len(cands) - 1, -1, -1)):
                if ti.static(cands[k].kind != "free_slip"):
                    code = ti.select(outs[k], k + 1, code)
            if code == 0:
                res = self._stream_slip(p, i, vec, pos, outs)
            for k in ti.static(range(len(cands))):
                if ti.static(cands[k].kind != "free_slip"):
                    if code == k + 1:
                        res = self._rule(p, i, vec, pos, cands[k])
        return res

    @ti.func
    def _outside(self, pos, cd: ti.template()):
        """True when the source of a population entering through face cd lies beyond it."""
        res = pos[cd.axis] == 0
        if ti.static(cd.face % 2 == 1):
            res = pos[cd.axis] == self.shape[cd.axis] - 1
        return res

    @ti.func
    def _stream_slip(self, p, i: ti.template(), vec: ti.template(), pos, outs):
        """Streaming, with specular reflection on the free-slip faces the source lies beyond."""
        cands = ti.static(self._cands[i, vec])
        slip = ti.static(self._slip[i, vec])
        direction = i
        for m in ti.static(range(len(self._mirrors[i, vec]))):
            sub, mirror = ti.static(self._mirrors[i, vec][m])
            hit = True
            for k in ti.static(slip):
                if ti.static(k in sub):
                    hit = hit and outs[k]
                else:
                    hit = hit and not outs[k]
            direction = ti.select(hit, mirror, direction)
        src = [pos[0]] + [self._shift(pos, a, int(self.lattice.c[i][a])) for a in ti.static(range(1, self.dim))]
        if ti.static(not vec):
            src[0] = self._shift(pos, 0, int(self.lattice.c[i][0]))
        for k in ti.static(slip):
            a = ti.static(cands[k].axis)
            src[a] = ti.select(outs[k], pos[a], src[a])
        return self._load(p, direction, vec, int(self.lattice.c[i][0]), src)

    @ti.func
    def _own(self, p, k: ti.template(), vec: ti.template(), pos):
        return self._load(p, k, vec, 0, pos)

    @ti.func
    def _rule(self, p, i: ti.template(), vec: ti.template(), pos, cd: ti.template()):
        """Population i entering through the non-periodic, non-free-slip face cd."""
        wi = ti.static(float(self.lattice.w[i]))
        opp = ti.static(int(self.lattice.opposite[i]))
        res = self._zero(vec)
        if ti.static(cd.kind == "far_field"):
            res = self._zero(vec) + ti.static(self._g_ambient[i])
        elif ti.static(cd.kind in ("bounce_back", "velocity_inlet")):
            res = self._own(p, opp, vec, pos)
            if ti.static(cd.spec.moving):
                uw = self._wall_velocity(vec, pos, cd)
                res += ti.static(6.0 * wi) * dot_c(self.lattice, i, uw)
        else:  # outflow: anti-bounce-back at density rho_out, velocity of the boundary cell
            own = [self._own(p, k, vec, pos) for k in ti.static(range(self.lattice.q))]
            drho, j = moments(self.lattice, own)
            u = [j[a] / (1.0 + drho) for a in ti.static(range(self.lattice.dim))]
            uu = u[0] * u[0]
            for a in ti.static(range(1, self.lattice.dim)):
                uu += u[a] * u[a]
            cu = dot_c(self.lattice, i, u)
            rho_out = ti.static(float(cd.spec.rho))
            res = -own[opp] - ti.static(2.0 * wi) + ti.static(2.0 * wi * rho_out) * (1.0 + 4.5 * cu * cu - 1.5 * uu)
        return res

    @ti.func
    def _wall_velocity(self, vec: ti.template(), pos, cd: ti.template()):
        """Wall velocity components (list of dim) of face cd at the cell(s) pos."""
        tang = ti.static(self._tang[cd.face])
        n = ti.static(self.L if vec else 1)
        comps = [self._zero(vec) for _ in ti.static(range(self.dim))]
        for lane in ti.static(range(n)):
            nat = self._lane_pos(vec, pos, lane)
            idx = [nat[a] for a in ti.static(tang)]
            if ti.static(self.dim == 2):
                w = self.wall_u[cd.face, idx[0]]
                for a in ti.static(range(self.dim)):
                    comps[a][lane] = w[a]
            else:
                w = self.wall_u[cd.face, idx[0], idx[1]]
                for a in ti.static(range(self.dim)):
                    comps[a][lane] = w[a]
        return comps

    @ti.func
    def _read_force(self, b, r, flo, fhi):
        """Force components (lane vectors) of the cells of block b, row r: the force field inside the
        force box, plus the constant body force."""
        xs = self._lane_x(b)
        fm = ti.Matrix.zero(ti.f32, self.lattice.dim, self.L)
        inside = True
        for a in ti.static(range(1, self.lattice.dim)):
            inside = inside and flo[a] <= r[a - 1] and r[a - 1] < fhi[a]
        if inside:
            for lane in ti.static(range(self.L)):
                x = xs[lane]
                if flo[0] <= x and x < fhi[0]:
                    fv = self._force_at(x, r)
                    for a in ti.static(range(self.lattice.dim)):
                        fm[a, lane] = fv[a]
        comps = [ti.Vector([fm[a, lane] for lane in ti.static(range(self.L))]) for a in ti.static(range(self.lattice.dim))]
        if ti.static(self._has_body_force):
            for a in ti.static(range(self.lattice.dim)):
                comps[a] += ti.static(self.body_force[a])
        return comps

    @ti.func
    def _force_at(self, x, r):
        res = ti.Vector([0.0] * self.dim)
        if ti.static(self.dim == 2):
            res = self.force[x, r[0]]
        else:
            res = self.force[x, r[0], r[1]]
        return res

    @ti.func
    def _write_moments(self, b, r, lo, hi, drho, u):
        xs = self._lane_x(b)
        for lane in ti.static(range(self.L)):
            x = xs[lane]
            if lo[0] <= x and x < hi[0]:
                uv = ti.Vector([u[a][lane] for a in ti.static(range(self.dim))])
                if ti.static(self.dim == 2):
                    self.rho[x, r[0]] = 1.0 + drho[lane]
                    self.vel[x, r[0]] = uv
                else:
                    self.rho[x, r[0], r[1]] = 1.0 + drho[lane]
                    self.vel[x, r[0], r[1]] = uv

    @ti.func
    def _cell(self, p, mode: ti.template(), b, r, lo, hi, flo, fhi):
        """Update (or take the moments of) the L cells of block b, row r (rest coordinates)."""
        pos = [b] + r
        g = [self._pull(p, i, True, pos) for i in ti.static(range(self.lattice.q))]
        if ti.static(self.faces[0].kind != "periodic"):
            if b == 0:
                for i in ti.static(range(self.lattice.q)):
                    if ti.static(self.lattice.c[i][0] == 1):
                        g[i][0] = self._pull(p, i, False, [0] + r)[0]
            if b == self.nb - 1:
                for i in ti.static(range(self.lattice.q)):
                    if ti.static(self.lattice.c[i][0] == -1):
                        g[i][self.L - 1] = self._pull(p, i, False, [self.shape[0] - 1] + r)[0]
        drho, j = moments(self.lattice, g)
        if ti.static(mode == MODE_UNFORCED):
            inv = 1.0 / (1.0 + drho)
            self._write_moments(b, r, lo, hi, drho, [j[a] * inv for a in ti.static(range(self.lattice.dim))])
        else:
            force = self._read_force(b, r, flo, fhi)
            inv = 1.0 / (1.0 + drho)
            u = [(j[a] + 0.5 * force[a]) * inv for a in ti.static(range(self.lattice.dim))]
            if ti.static(mode == MODE_FORCED):
                self._write_moments(b, r, lo, hi, drho, u)
            else:
                out = collide(self.lattice, self.collision, self.tau, self.smagorinsky, g, drho, u, force)
                if ti.static(self._has_sponge):
                    sigma = bc.sponge_sigma(self.faces, self.shape, self.boundaries.sponge_strength,
                                            self._nat(True, pos))
                    for i in ti.static(range(self.lattice.q)):
                        out[i] -= sigma * (out[i] - ti.static(self._g_ambient[i]))
                idx = self._idx(b, r)
                for i in ti.static(range(self.lattice.q)):
                    self.f[1 - p, i, idx] = out[i]

    @ti.kernel
    def _sweep(self, p: ti.i32, mode: ti.template()):
        lov = ti.Vector([self._boxes[0, a] for a in ti.static(range(self.dim))])
        hiv = ti.Vector([self._boxes[1, a] for a in ti.static(range(self.dim))])
        flov = ti.Vector([self._boxes[2, a] for a in ti.static(range(self.dim))])
        fhiv = ti.Vector([self._boxes[3, a] for a in ti.static(range(self.dim))])
        if ti.static(self.dim == 2):
            if ti.static(self._serial):
                for b in range(self.nb):
                    for y in range(lov[1], hiv[1]):
                        self._cell(p, mode, b, [y], lov, hiv, flov, fhiv)
            else:
                for b, y in ti.ndrange(self.nb, (lov[1], hiv[1])):
                    self._cell(p, mode, b, [y], lov, hiv, flov, fhiv)
        else:
            if ti.static(self._serial):
                for b, y in ti.ndrange(self.nb, (lov[1], hiv[1])):
                    for z in range(lov[2], hiv[2]):
                        self._cell(p, mode, b, [y, z], lov, hiv, flov, fhiv)
            else:
                for b, y, z in ti.ndrange(self.nb, (lov[1], hiv[1]), (lov[2], hiv[2])):
                    self._cell(p, mode, b, [y, z], lov, hiv, flov, fhiv)

    @ti.kernel
    def _check_kernel(self, p: ti.i32):
        for j in range(self.ncb):
            g = [self.f[p, i, j] for i in ti.static(range(self.lattice.q))]
            drho, mom = moments(self.lattice, g)
            rho = 1.0 + drho
            m2 = mom[0] * mom[0]
            for a in ti.static(range(1, self.lattice.dim)):
                m2 += mom[a] * mom[a]
            u2 = m2 / (rho * rho)
            worst = 0.0
            for lane in ti.static(range(self.L)):
                bits = ti.bit_cast(u2[lane], ti.u32) & ti.u32(0x7F800000)
                bad = bits == ti.u32(0x7F800000) or rho[lane] <= 0.0
                worst = ti.max(worst, ti.select(bad, 1.0e30, u2[lane]))
            ti.atomic_max(self._stat[None], worst)

