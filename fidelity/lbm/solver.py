"""The LBM solver: public fields, boundaries, forcing and readouts around the shared lane-layout sweep.

Everything here is in lattice units (dx = dt = 1, reference density 1); see units.py for SI conversion.
Natural indexing (x, y[, z]) is used for every public field and array: cell (i, j[, k]) sits at
coordinate (i, j[, k]). The populations live in the lane layout described in layout.py, streamed in
place (AA pattern) where the faces allow it, else between two lattices (`streaming`); a solver's
internal fields come from a pool (storage.py), so a new solver of a configuration already compiled
(any grid size that fits, any tau or C) reuses the kernels of a garbage-collected one.

Forcing: `force` (natural layout, body-force density, lattice units) is read by step() inside
`force_box` (default: the whole domain; set `solver.force_box = (lo, hi)` to restrict the read to a box,
e.g. an immersed body's bounding box plus kernel support, or `None` to ignore the field), plus the
constant `body_force`. The solver never clears `force`.
`rho`/`vel` are written only by compute_unforced_moments (the IB then adds its forcing to `vel`);
density()/velocity() return the state at time `steps` as numpy arrays, from the stored populations.
"""

import numpy as np
import taichi as ti

from fidelity.lbm import boundary as bc
from fidelity.lbm import boxes, layout, runtime, storage
from fidelity.lbm import stepper as st
from fidelity.lbm.collision import check_operator, n_moments
from fidelity.lbm.lattice import get_lattice


class LBMDivergenceError(RuntimeError):
    """The flow became non-finite or ran away (|u| above the solver's max_velocity)."""


def to_lanes(a: np.ndarray, lanes: int) -> np.ndarray:
    """(C, nx, *rest) natural layout -> (C, nb * prod(rest), lanes) lane layout: lane l of block b holds
    x = l * nb + b, nb = nx / lanes (layout.py)."""
    c, nx, rest = a.shape[0], a.shape[1], a.shape[2:]
    return np.moveaxis(a.reshape((c, lanes, nx // lanes) + rest), 1, -1).reshape(c, -1, lanes)


def from_lanes(a: np.ndarray, shape: tuple) -> np.ndarray:
    """Inverse of `to_lanes`: (C, nb * prod(rest), lanes) -> (C, *shape)."""
    c, lanes = a.shape[0], a.shape[-1]
    blocks = a.reshape((c, shape[0] // lanes) + tuple(shape[1:]) + (lanes,))
    return np.moveaxis(blocks, -1, 1).reshape((c,) + tuple(shape))


def _inplace(streaming: str, faces: list) -> bool:
    """Whether to stream in place for the `streaming` option ("auto", "inplace", "two_lattice")."""
    if streaming not in ("auto", "inplace", "two_lattice"):
        raise ValueError(f"unknown streaming {streaming!r}; use 'auto', 'inplace' or 'two_lattice'")
    if streaming == "inplace" and not st.supports_inplace(faces):
        raise ValueError("streaming='inplace' needs periodic or far-field x faces and no outflow face; use "
                         "streaming='auto' or 'two_lattice' for these boundaries")
    return streaming != "two_lattice" and st.supports_inplace(faces)


def _lane_count(nx: int, lanes: int | None) -> int:
    if lanes is not None:
        if lanes < 1 or nx % lanes:
            raise ValueError(f"nx = {nx} is not a multiple of lanes = {lanes}")
        return lanes
    return next(n for n in (8, 4, 2, 1) if nx % n == 0)


class LBMSolver:
    """Lattice-Boltzmann fluid in a box (lattice units).

    shape: (nx, ny) for D2Q9 or (nx, ny, nz) for D3Q19; nu: lattice kinematic viscosity (> 0);
    collision: "regularized" (default, robust), "recursive" (recursive regularization, slower) or "bgk";
    smagorinsky: LES constant C (None or 0: off);
    boundaries: boundary.Boundaries (default: periodic everywhere); check_every: steps between divergence
    checks (0: never); body_force: constant force density added everywhere (e.g. a pressure gradient);
    max_velocity: |u| above which the flow counts as diverged; lanes: cells per vector (default 8, or the
    largest of 4, 2, 1 dividing nx; keep nx a multiple of 8 for speed); streaming: "inplace" (AA pattern,
    one array: ~1.5x less memory traffic; needs periodic or far-field x faces and no outflow face),
    "two_lattice", or "auto" (in place where the faces allow it). Both give the same flow to round-off.
    Attributes besides the contract fields: force_box ((lo, hi) box where `force` is read, default the
    whole domain, None: nowhere), tau, faces, steps.
    """

    def __init__(self, shape: tuple[int, ...], lattice: str = "D3Q19", nu: float = 0.01,
                 collision: str = "regularized", smagorinsky: float | None = 0.1,
                 boundaries: bc.Boundaries | None = None, check_every: int = 100,
                 body_force: tuple[float, ...] | None = None, max_velocity: float = 0.5,
                 lanes: int | None = None, streaming: str = "auto"):
        runtime.requested_arch()  # refuses a solver before runtime.init(arch)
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
        self.inplace = _inplace(streaming, self.faces)
        self.L = _lane_count(shape[0], lanes)
        self.nb = shape[0] // self.L
        self.rest = shape[1:]
        self.ncb = self.nb * int(np.prod(self.rest))
        self._stepper = st.get_stepper(lat, self.L, self.collision, self.smagorinsky > 0, self.faces,
                                       self.boundaries.ambient_rho, tuple(self.boundaries.ambient_u),
                                       self.body_force is not None, self.inplace,
                                       st.serial_lines(shape, self.L))
        self._ghosts = self._stepper.ghosts
        self.nstore = storage.population_stride(shape, self.L, self._ghosts) - storage.PAD  # with ghosts

        self.force = ti.Vector.field(dim, ti.f32, shape=shape)
        store = storage.acquire(self, self._stepper.key, self.L, lat.q, shape, self._ghosts)
        self._store = store
        self._f, self._fl, self._wall = store.f, store.fl, store.wall  # populations, force used, walls
        self.rho, self.vel = store.rho_buf, store.vel_buf  # pooled: at least `shape`, cells beyond unused
        self._stat = ti.ndarray(ti.f32, shape=(1,))
        # integer parameters (sizes, moments box, force box): a numpy array passed straight to the kernels
        # (cheaper than re-uploading a Taichi ndarray when a box changes)
        self._ip = np.zeros(layout.N_IPARAMS, np.int32)
        self._ip[: 1 + len(self.rest)] = (self.nb,) + self.rest
        self._ip[layout.I_N2] = self.rest[1] if dim == 3 else 1
        self._fp = ti.ndarray(ti.f32, shape=(layout.N_FPARAMS,))
        fp = np.zeros(layout.N_FPARAMS, np.float32)
        fp[[layout.F_TAU, layout.F_SMAG, layout.F_SPONGE]] = (
            self.tau, st.smagorinsky_coefficient(self.smagorinsky), self.boundaries.sponge_strength)
        fp[layout.F_BODY: layout.F_BODY + dim] = self.body_force or (0.0,) * dim
        self._fp.from_numpy(fp)
        self._gathered = None  # force box currently copied into the lane-layout force array
        self.force_box = (tuple([0] * dim), shape)
        self.steps = 0
        self._p = 0  # array read by the next step
        self._phase = layout.STREAMED  # in place: phase of array p (layout.py); two-lattice: always STREAMED
        for name, face in zip(bc.face_names(dim), self.faces, strict=True):
            if face.moving:
                self.set_wall_velocity(name, face.velocity or (0.0,) * dim)
        self.initialize()

    # ----------------------------------------------------------------------------------- public API
    def step(self, n: int = 1) -> None:
        """Advance n fused stream+collide steps with the current force field; checks divergence every
        `check_every` steps (raises LBMDivergenceError)."""
        self._gather()
        for _ in range(int(n)):
            self._stepper.sweep(self._f, self._fl, self._wall, self._ip, self._fp, self._p, self._phase)
            if self.inplace:
                self._phase ^= 1
            else:
                self._p ^= 1
            self.steps += 1
            if self.check_every and self.steps % self.check_every == 0:
                self.check()

    def shift(self, offset) -> None:
        """Move the domain by whole cells: the cell at index I takes the populations of I + offset (so
        the fluid appears to move by -offset); cells entering the box through a non-periodic face get the
        ambient equilibrium, periodic axes roll. A moving window that follows a body moves by +offset
        cells in the world."""
        off = np.asarray(offset, dtype=np.int32).reshape(-1)
        if off.size != self.dim:
            raise ValueError(f"offset needs {self.dim} whole-cell components, got {offset}")
        if not off.any():
            return
        self._stepper.shift(self._f, self._ip, self._p, self._phase, off)
        self._p ^= 1

    def compute_unforced_moments(self, lo: tuple[int, ...], hi: tuple[int, ...]) -> None:
        """In the box [lo, hi) write into rho/vel the moments rho and sum c f / rho (WITHOUT the force) of
        the populations the next step() will collide."""
        box = self._box((lo, hi))
        if all(h > low for low, h in zip(*box, strict=True)):
            self._set_box(layout.I_LO, layout.I_HI, box)
            self._stepper.box_moments(self._f, self._wall, self.rho, self.vel, self._ip, self._p, self._phase,
                                      self._off_faces(*box))

    @property
    def state(self):
        """Natural field (STATE_SLOTS, *shape) of cell states (drho, u, Pi; collision.n_moments values)
        that read_state fills and write_state imposes (created on first use; cells beyond shape unused)."""
        return storage.state_field(self._store, n_moments(self.dim))

    def read_state(self, box: np.ndarray, slot: int) -> None:
        """state[slot, pos] = (drho, u, Pi) of the populations the next step collides, without force, at
        the cells pos of the hollow box `box` (boxes.hollow_box)."""
        d, off, stride = self.dim, box[boxes.B_OFF: boxes.B_OFF + self.dim], box[boxes.B_STRIDE]
        lo = off + stride * box[boxes.B_LO: boxes.B_LO + d]
        hi = off + stride * (box[boxes.B_HI: boxes.B_HI + d] - 1) + 1
        self._stepper.read_state(self._f, self._wall, self.state, self._ip, box, self._p, self._phase, slot,
                                 self._off_faces(lo, hi))

    def write_state(self, box: np.ndarray, slot: int) -> None:
        """Overwrite the stored populations of the cells of the hollow box `box` with the collision of the
        pre-collision states state[slot, pos] (regularized reconstruction, no force)."""
        self._stepper.write_state(self._f, self.state, self._ip, self._fp, box, self._p, self._phase, slot)

    def write_state_faces(self, x_end: int, slot: int) -> None:
        """write_state on every cell of the y and z faces with x < x_end, row by row in lane mode (L cells
        at once: a refined level's interface ring is these faces and two x planes)."""
        self._stepper.write_state_faces(self._f, self.state, self._ip, self._fp, self._p, self._phase, slot,
                                        x_end)

    def set_body_force(self, body_force) -> None:
        """Change the constant force density (lattice units, dim values) of a solver built with one."""
        if self.body_force is None:
            raise ValueError("this solver was built without a body force; pass body_force=(0, ...) to "
                             "LBMSolver to change it later")
        force = tuple(float(v) for v in body_force)
        if len(force) != self.dim:
            raise ValueError(f"body_force needs {self.dim} components, got {body_force}")
        self.body_force = force
        fp = self._fp.to_numpy()
        fp[layout.F_BODY: layout.F_BODY + self.dim] = force
        self._fp.from_numpy(fp)

    def initialize(self, rho: np.ndarray | float = 1.0, vel: np.ndarray | None = None) -> None:
        """Set every cell to the equilibrium of density rho (scalar or array of `shape`) and velocity vel
        (array shape + (dim,), default 0); `steps` keeps counting."""
        rho = np.broadcast_to(np.asarray(rho, dtype=np.float64), self.shape)
        vel = np.zeros(self.shape + (self.dim,)) if vel is None else np.asarray(vel, dtype=np.float64)
        if vel.shape != self.shape + (self.dim,):
            raise ValueError(f"vel must have shape {self.shape + (self.dim,)}, got {vel.shape}")
        self.set_populations(self.lattice.equilibrium(rho, vel))

    def populations(self) -> np.ndarray:
        """The populations the next step streams (post-collision), unshifted, float64 (Q, *shape)."""
        stored = from_lanes(self._f.to_numpy()[self._p, :, : self.nstore].astype(np.float64),
                            self._stored_shape())
        if not self.inplace:
            g = stored[(slice(None),) + self._inner()]
        elif self._phase == layout.SWAPPED:  # post_k(x) in slot opp(k) of x
            g = stored[(self.lattice.opposite,) + self._inner()]
        else:  # post_k(x) in slot k of x + c_k: the neighbour, the ghost beyond a wall, or wrapped
            g = np.stack([self._located(stored[k], self.lattice.c[k]) for k in range(self.lattice.q)])
        return g + self.lattice.w.reshape((-1,) + (1,) * self.dim)

    def set_populations(self, f: np.ndarray) -> None:
        """Overwrite the stored (post-collision) populations with f, unshifted, shape (Q, *shape)."""
        q = self.lattice.q
        f = np.asarray(f, dtype=np.float64)
        if f.shape != (q,) + self.shape:
            raise ValueError(f"populations must have shape {(q,) + self.shape}, got {f.shape}")
        g = f - self.lattice.w.reshape((-1,) + (1,) * self.dim)
        if self.inplace:
            g, self._phase = g[self.lattice.opposite], layout.SWAPPED
        ghosted = np.zeros((q,) + self._stored_shape())
        ghosted[(slice(None),) + self._inner()] = g
        full = np.zeros((2, q, self._f.shape[2], self.L), dtype=np.float32)
        full[:, :, : self.nstore] = to_lanes(ghosted, self.L)
        self._f.from_numpy(full)

    def density(self) -> np.ndarray:
        """Density at time `steps` (shape), float64: the zeroth moment of the stored populations."""
        return self.populations().sum(axis=0)

    def velocity(self) -> np.ndarray:
        """Velocity at time `steps` (shape + (dim,)), float64, including half the force of the last step:
        u = (sum c f* - F/2) / rho from the post-collision populations f* (collision adds F to sum c f)."""
        f = self.populations()
        mom = np.einsum("qd,q...->...d", self.lattice.c.astype(np.float64), f) - 0.5 * self.last_force()
        return mom / f.sum(axis=0)[..., None]

    def last_force(self) -> np.ndarray:
        """The force density the last step applied (force field inside force_box + body force),
        float64 (shape + (dim,))."""
        fl = from_lanes(self._fl.to_numpy()[:, : self.ncb].astype(np.float64), self.shape)
        force = np.moveaxis(fl, 0, -1)
        return force + np.asarray(self.body_force or (0.0,) * self.dim)

    def vorticity(self) -> np.ndarray:
        """Vorticity by second-order differences (np.gradient; one-sided at the box faces):
        2-D: (nx, ny) scalar dv/dx - du/dy; 3-D: (nx, ny, nz, 3)."""
        u = self.velocity()
        d = [[np.gradient(u[..., c], axis=a) for a in range(self.dim)] for c in range(self.dim)]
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
        full = self._wall.to_numpy()
        full[(k,) + tuple(slice(0, n) for n in tang)] = arr
        self._wall.from_numpy(full)

    def check(self) -> None:
        """Raise LBMDivergenceError naming the step, the cell and the largest velocity when the stored
        populations are non-finite, have rho <= 0, or |u| > max_velocity (one reduction kernel)."""
        self._stat.fill(0.0)
        self._stepper.worst(self._f, self._ip, self._p, self._stat)
        if self._stat[0] <= self.max_velocity**2:
            return
        f = self.populations()
        rho = f.sum(axis=0)
        with np.errstate(all="ignore"):
            u = np.einsum("qd,q...->...d", self.lattice.c.astype(np.float64), f) / rho[..., None]
            speed = np.sqrt((u * u).sum(axis=-1))
        bad = ~np.isfinite(speed) | ~(rho > 0)
        if not bad.any() and speed.max() <= self.max_velocity:
            return  # the in-place STREAMED phase keeps stale slots at the faces: a false alarm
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
    def _off_faces(self, lo, hi) -> bool:
        """Whether the cells [lo, hi) keep a cell from every face: their streaming needs no boundary rule
        (the kernels then skip the face tests)."""
        return all(1 <= low and h <= n - 1 for low, h, n in zip(lo, hi, self.shape, strict=True))

    def _box(self, box) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Box (lo, hi) clipped to the grid, as int tuples; None: the whole grid."""
        if box is None:
            return (0,) * self.dim, self.shape
        lo, hi = (np.asarray(v).reshape(-1) for v in box)
        if lo.size != self.dim or hi.size != self.dim:
            raise ValueError(f"box corners need {self.dim} components, got {lo} and {hi}")
        lo = tuple(min(max(int(v), 0), n) for v, n in zip(lo, self.shape, strict=True))
        hi = tuple(min(max(int(v), a), n) for v, a, n in zip(hi, lo, self.shape, strict=True))
        return lo, hi

    def _gather(self) -> None:
        """Copy the force field inside force_box into the lane layout, zeroing first the box copied last
        (one launch); the force box also tells the sweep which rows read the force."""
        empty = ((0,) * self.dim,) * 2
        box = self._box(self.force_box) if self.force_box is not None else empty
        last = self._gathered if self._gathered not in (None, box) else empty  # a copy overwrites its box
        self._set_box(layout.I_GLO, layout.I_GHI, last)
        self._set_box(layout.I_FLO, layout.I_FHI, box)
        if self._ip[layout.I_FLO:].any():
            self._stepper.gather_force(self.force, self._fl, self._ip)
        self._gathered = box

    def _stored_shape(self) -> tuple[int, ...]:
        """Natural shape of the stored populations of one slot: the grid with its ghost layers."""
        return tuple(n + 2 * g for n, g in zip(self.shape, self._ghosts, strict=True))

    def _inner(self) -> tuple[slice, ...]:
        """Index of the grid's own cells in an array of `_stored_shape`."""
        return tuple(slice(g, g + n) for n, g in zip(self.shape, self._ghosts, strict=True))

    def _located(self, stored: np.ndarray, c: np.ndarray) -> np.ndarray:
        """(shape) values at x + c of one slot of `_stored_shape`: x and periodic axes wrap, the others
        reach into the ghosts."""
        out = np.roll(stored, -int(c[0]), axis=0)
        for a in range(1, self.dim):
            take = np.arange(self.shape[a]) + int(c[a])
            out = np.take(out, take + 1 if self._ghosts[a] else take % self.shape[a], axis=a)
        return out

    def _set_box(self, lo_slot: int, hi_slot: int, box) -> None:
        """Write box = (lo, hi) into the integer parameters at the given slots."""
        self._ip[lo_slot: lo_slot + self.dim], self._ip[hi_slot: hi_slot + self.dim] = box
