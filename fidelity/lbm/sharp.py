"""A sharp body on an LBMSolver: link-wise interpolated bounce-back, momentum exchange and refill.

Lattice units of the solver (cells, steps), its natural grid coordinates. The body is a union of rigid
pieces (shapes.py). `apply(pieces, refs)` runs before every solver step, with the pieces posed at the
middle of that step; it leaves the fused sweep untouched and works on the post-collision populations
that the step will stream (the stepper's `post_at` / `store_at` find them in either streaming phase):

1. Classify the cells of the pieces' boxes: solid (phi < 0), fluid near the skin ("band": phi < 2 cells,
   or within 2 cells of a plate), and the changes since the last call: fluid covered by the body, solid
   uncovered, and fluid that a plate swept past (it changed sides: `shapes.plate_side`).
2. Refill the uncovered and swept nodes (Caiazzo 2008, PCFD 8:3, equilibrium plus non-equilibrium
   extrapolation): the equilibrium at the wall velocity and the density of the fluid neighbour most
   nearly along the normal into the fluid (the phi gradient; for a swept node the plate's normal towards
   its new side; a valid neighbour is fluid, on the same side, not refilled), plus that neighbour's
   non-equilibrium part.
3. Reset solid nodes to the equilibrium at rest density and the body's velocity (their populations are
   never read by the fluid, so this only keeps them bounded and readable).
4. For every link from a band node x along c_i that crosses the skin at the fraction q (towards a solid
   node, through a part thinner than the link, or through a plate), the population x will pull from
   x + c_i is replaced by the linear interpolated bounce-back of Bouzidi, Firdaouss & Lallemand (2001,
   Phys. Fluids 13:3452) with the moving-wall term of Lallemand & Luo (2003, JCP 184:406), rho_0 = 1:
       q <  1/2: f_ib(x) = 2q f_i(x) + (1 - 2q) f_i(x - c_i) - 6 w_i c_i.u_w
       q >= 1/2: f_ib(x) = [f_i(x) + (2q - 1) f_ib(x) - 6 w_i c_i.u_w] / (2q)
   (f post-collision, ib the opposite direction); where x - c_i is not a fluid node on the same side
   (thin gaps, both sides of a plate) q < 1/2 falls back to plain bounce-back (as waLBerla's CurvedLinear).
   All values are computed before any is written. With `slip`, u_w is the wall's velocity along the
   skin's normal and the node's fluid velocity along the skin (a free-slip wall: no tangential stress);
   that velocity is the mean of this step's and the last one's, extrapolated by half a step (0.75 u_n +
   0.5 u_n-1 - 0.25 u_n-2: exact for a velocity linear in time, blind to a period-2 one). With the
   node's velocity of the step alone, the odd-even mode that the collision carries at tau -> 1/2 fed back
   through the wall and grew (a sphere held in an oscillating stream, D3Q19, nu = 1e-5, diverged).
   No-slip walls carry a layer of fluid about 0.8 (D2Q9) to 1.4 (D3Q19) cells thick where the Stokes
   layer is thinner than a cell (water on every preset): an oscillating sphere's added mass is too large
   by about 5.5 cells / R; with the slip wall the excess falls at order 1.4-1.5 (docs/validation.md,
   `sharp_added_mass`). A plate's edge acts about a cell further out with either wall.
5. The momentum exchanged, per link, in its conservative form
       F = c_i (g_i + g_ib)
   with the shifted populations g = f - w: the pressure about the rest state (the rest pressure sums to
   exactly zero over the links of a closed skin, but on one link of the fish, a part of the skin open at
   its joints, it would give hundreds of newtons that the joints carry). Not the Galilean-invariant form of
   Wen et al. (2014, JCP 266:161), which adds - u_w (g_i - g_ib): moving-wall bounce-back creates and
   destroys mass where the wall velocity varies along the skin, and that term books its momentum to the
   body, not to the fluid; measured in the fish's C-start (D3Q19, 0.02 m, closed box) it broke the fluid's
   momentum change against the body's impulse by 0.3 kg m/s by t = 0.4 s, the size of the body's momentum,
   where this form closes it to round-off (for a translating body the extra term cancels between the
   front and the back). Plus the momentum of the nodes covered (to the body) and of the nodes refilled
   (from the body, less what a swept node held before, if it was fluid, not also just uncovered;
   Aidun, Lu & Ding 1998, JFM 373:287), summed per part as a force and a moment about the part's
   reference point in 64-bit fixed point: integer sums do not depend on the order of the atomic adds, so
   CPU and GPU runs are deterministic. `take_impulse()` returns the sums (momentum given to each part,
   lattice units) since the last call.

Four kernel launches per step (the pieces' upload, classification, the rest, and at the end of a coupling
interval the sums' download), each stage a top-level loop of its own (Taichi runs a loop inside a run-time
`if` serially): a launch costs 40-70 us here and every ndarray argument adds 15-20 us, so the body's state
lives in fields of its own, the pieces are uploaded and the sums and counts downloaded in one array each
(Taichi compiles the kernels once per body, about 6 s in 3-D). Cost: the classification walks the pieces'
boxes (volume) and records per cell the pieces within BAND_WIDTH (`near`); the rest is proportional to the
skin and tests only those pieces (phi is Lipschitz with a constant below 2 / sqrt(2), so no other piece
reaches into a link) and the plates only from cells beside one. Steps 4 and 5 are one loop over the band
nodes: a node's links, its slip velocity and its bounced populations together, from its cell, phi and
piece mask read once (20 % less time than a loop per stage over (node, link) pairs, the same bits).
"""

import numpy as np
import taichi as ti

from fidelity.lbm import runtime
from fidelity.lbm import shapes as sh
from fidelity.lbm.lattice import equilibrium_one
from fidelity.lbm.layout import N_IPARAMS

SOLID, BAND, UNCOVERED, SWEPT, COVERED, CODE_BITS = 1, 2, 4, 8, 16, 5
BAND_WIDTH = 2.0  # cells: fluid nodes with phi below this test their links (|grad phi| <~ 1.2, links <= 1.5)
NO_LINK = 1.0e30
FIXED = float(2**36)  # fixed-point scale of the impulse sums (lattice units)
MAX_PIECES = 32  # bits of a cell's `near` mask


class SharpBoundaryError(RuntimeError):
    """The body left the grid's interior or outgrew the boundary's capacity."""


@ti.data_oriented
class SharpBoundary:
    """The link-wise boundary of a body on `solver` (module doc); `n_parts` force buckets; `profile`: the
    section table of SECTION pieces (shapes.Profile); `capacity`: the most band, solid or refilled cells
    (default: every cell of the grid up to 2^20); `slip`: a free-slip wall instead of no-slip (module doc,
    step 4)."""

    def __init__(self, solver, n_parts: int, profile: "sh.Profile | None" = None,
                 capacity: int | None = None, slip: bool = False):
        self.solver, self.st, self.lattice = solver, solver._stepper, solver.lattice
        self.slip = bool(slip)
        self.dim, self.n_parts = solver.dim, int(n_parts)
        shape, q = solver.shape, solver.lattice.q
        cap = int(capacity or min(int(np.prod(shape)), 1 << 20))
        self.capacity = cap
        self.periodic = tuple(solver.faces[2 * a].kind == "periodic" for a in range(self.dim))
        self.serial = runtime.is_cpu()  # list building in cell order: deterministic lists on the CPU
        self.mark = ti.field(ti.i32, shape)  # gen << CODE_BITS | code of the last classification
        self.side = ti.field(ti.i32, shape)  # gen << 2 | plate side code
        self.phi = ti.field(ti.f32, shape)
        self.near = ti.field(ti.i32, shape)  # bit mask of the pieces with phi < BAND_WIDTH at the cell
        self._scratch = ti.field(ti.i32, shape)  # shift()
        self.lists = ti.field(ti.i32, (3, cap, self.dim))  # band, solid, refilled cells
        self.count = ti.field(ti.i32, 4)  # band, solid, refilled, overflow
        self.links = ti.field(ti.f32, (cap, q))  # bounced populations of the band's links
        self.impulse = ti.field(ti.i64, (self.n_parts, 6))
        self.sums = ti.field(ti.f64, 1 + self.dim)  # solid nodes' mass and momentum
        self.table = ti.field(ti.f32, (sh.TABLE, 2))
        if profile is not None:
            self.table.from_numpy(profile.table())
        self.par = ti.field(ti.f32, (MAX_PIECES, sh.NPP))
        self.refs = ti.field(ti.f32, (self.n_parts, 3))
        self.box = ti.field(ti.i32, 6)  # cells [lo, hi) the pieces may touch
        self.n_pieces = ti.field(ti.i32, ())
        self.ip = ti.field(ti.i32, N_IPARAMS)  # the solver's grid sizes (nb, n1, n2)
        self.ip.from_numpy(solver._ip)
        self.w = ti.field(ti.f32, q)
        self.w.from_numpy(self.lattice.w.astype(np.float32))
        if self.slip:  # the fluid velocity of each band node at its last step (slip wall, module doc)
            self.slip_u = ti.Vector.field(self.dim, ti.f32, shape)
            self.slip_mean = ti.Vector.field(self.dim, ti.f32, shape)  # and the mean of its last two
            self.slip_gen = ti.field(ti.i32, shape)  # the classification that wrote them
        self._host = np.zeros((MAX_PIECES + self.n_parts + 1, sh.NPP), np.float32)  # one upload
        self._taken = np.zeros(self.n_parts * 6 + 4, np.int64)  # one download: impulse sums, counts
        self.gen = 1
        self.counts = (0, 0, 0)

    # ----------------------------------------------------------------------------------- public API
    def initialize(self, pieces: np.ndarray) -> None:
        """Classify the grid for the pieces without booking any change (after the fluid was set) and reset
        the solid nodes."""
        self._upload(pieces, np.zeros((self.n_parts, 3)))
        self._classify(self.gen, 1)
        s = self.solver
        self._boundary(s._f, s._p, s._phase, self.gen, 0)

    def apply(self, pieces: np.ndarray, refs: np.ndarray) -> None:
        """Before a solver step: steps 1-5 of the module doc for the pieces (rows of shapes, posed at the
        middle of the step); moments booked about refs (n_parts, dim or 3) cells."""
        self._upload(pieces, refs)
        self._classify(self.gen, 0)
        s = self.solver
        self._boundary(s._f, s._p, s._phase, self.gen, 1)

    def take_impulse(self) -> np.ndarray:
        """Momentum given to each part since the last call, (n_parts, 6): force x steps (3) and moment
        about its reference point (3; 2-D: only z), lattice units; the sums restart at zero."""
        taken = self._taken
        self._take(taken)  # one launch: the sums, zeroed behind, and the list counts
        out = taken[: self.n_parts * 6].reshape(self.n_parts, 6).astype(np.float64) / FIXED
        counts = taken[self.n_parts * 6:]
        if counts[3]:
            raise SharpBoundaryError(f"the body needs more than {self.capacity} band, solid or refilled "
                                     "cells of the sharp boundary; pass a larger `capacity`")
        self.counts = tuple(int(v) for v in counts[:3])
        return out

    def shift(self, offset) -> None:
        """The grid's populations moved by whole cells (LBMSolver.shift: the cell I took those of
        I + offset): move the classification with them, so that the next apply() sees the changes of the
        body, not of the grid."""
        off = np.zeros(3, np.int32)
        off[: self.dim] = np.asarray(offset, dtype=np.int64).reshape(-1)[: self.dim]
        if off.any():
            for field in (self.mark, self.side):
                self._shifted(field, off)
            if self.slip:  # the last velocities belong to other cells now: this step's alone next
                self.slip_gen.fill(0)

    def solid_mass_momentum(self) -> tuple[float, np.ndarray]:
        """Mass and momentum (dim,) held by the solid nodes now (lattice units): not fluid, so subtract them
        from the solver's totals for the fluid's."""
        s = self.solver
        self._solid_sums(s._f, s._p, s._phase)
        v = self.sums.to_numpy()
        return float(v[0]), v[1:]

    # ----------------------------------------------------------------------------------- host side
    def _upload(self, pieces: np.ndarray, refs: np.ndarray) -> None:
        """Pieces, reference points and the cell box they span into the fields (one copy); next gen."""
        par = np.asarray(pieces, dtype=np.float32).reshape(-1, sh.NPP)
        if len(par) > MAX_PIECES or not np.isfinite(par).all():
            raise ValueError(f"a body needs 1 to {MAX_PIECES} finite pieces, got {len(par)}")
        lo = np.floor(par[:, sh.P_LO: sh.P_LO + self.dim].min(axis=0)).astype(np.int64)
        hi = np.ceil(par[:, sh.P_HI: sh.P_HI + self.dim].max(axis=0)).astype(np.int64)
        shape = np.asarray(self.solver.shape)
        wrap = np.asarray(self.periodic)
        lo, hi = np.where(wrap, np.maximum(lo, 0), lo), np.where(wrap, np.minimum(hi, shape), hi)
        if ((lo < 1) & ~wrap).any() or ((hi > shape - 1) & ~wrap).any():
            raise SharpBoundaryError(f"the body's cells {lo.tolist()}..{hi.tolist()} reach the grid's faces "
                                     f"(grid {shape.tolist()}, one cell kept free on each side); move or "
                                     "enlarge the grid")
        host = self._host
        host[:] = 0.0
        host[: len(par)] = par
        r = np.asarray(refs, dtype=np.float32).reshape(self.n_parts, -1)
        host[MAX_PIECES: MAX_PIECES + self.n_parts, : r.shape[1]] = r
        host[-1, : self.dim], host[-1, 3: 3 + self.dim], host[-1, 6] = lo, hi, len(par)
        self._load(host)
        self.gen += 1

    @ti.kernel
    def _load(self, host: ti.types.ndarray()):
        for k, j in ti.ndrange(MAX_PIECES, sh.NPP):
            self.par[k, j] = host[k, j]
        for k, j in ti.ndrange(self.n_parts, 3):
            self.refs[k, j] = host[MAX_PIECES + k, j]
        for a in range(6):
            self.box[a] = ti.cast(host[MAX_PIECES + self.n_parts, a], ti.i32)
        self.n_pieces[None] = ti.cast(host[MAX_PIECES + self.n_parts, 6], ti.i32)

    @ti.kernel
    def _take(self, out: ti.types.ndarray()):
        for k, j in ti.ndrange(self.n_parts, 6):
            out[k * 6 + j] = self.impulse[k, j]
            self.impulse[k, j] = 0
        for a in range(4):
            out[self.n_parts * 6 + a] = ti.cast(self.count[a], ti.i64)

    # ----------------------------------------------------------------------------------- helpers
    @ti.func
    def _cell(self, which, r):
        return ti.Vector([self.lists[which, r, a] for a in ti.static(range(self.dim))], dt=ti.i32)

    @ti.func
    def _c(self, k):
        return ti.Vector([self.st.c_table[k, a] for a in ti.static(range(self.dim))], dt=ti.i32)

    @ti.func
    def _wrap(self, cell):
        """A neighbour's cell index (within a cell of the grid) wrapped along the periodic axes."""
        out = cell
        for a in ti.static(range(self.dim)):
            out[a] = self.st._wrap(self.ip, cell[a], a, False)
        return out

    @ti.func
    def _pos(self, cell):
        return [ti.cast(cell[a], ti.f32) for a in ti.static(range(self.dim))]

    @ti.func
    def _body_phi(self, p):
        return sh.body_phi(self.par, self.table, self.n_pieces[None], p)

    @ti.func
    def _near_phi(self, near, p):
        """(phi, piece) at p of the pieces of the mask `near` (a cell's, classified this step: all that a
        link from the cell can reach)."""
        return sh.masked_phi(self.par, self.table, self.n_pieces[None], p, near)

    @ti.func
    def _phi_gradient(self, cell):
        """2 grad phi at a cell by central differences (its neighbours are classified with it)."""
        g = ti.Vector.zero(ti.f32, self.dim)
        for a in ti.static(range(self.dim)):
            e = ti.Vector.unit(self.dim, a, ti.i32)
            g[a] = self.phi[self._wrap(cell + e)] - self.phi[self._wrap(cell - e)]
        return g

    @ti.func
    def _plate_normal(self, k):
        """Plate k's unit normal towards its + side (local +y)."""
        n = ti.Vector.zero(ti.f32, self.dim)
        n[0], n[1] = -self.par[k, sh.P_SIN], self.par[k, sh.P_COS]
        return n

    @ti.func
    def _slip_average(self, f: ti.template(), p, ph: ti.template(), gen, cell):
        """A band node's fluid velocity for the slip wall (module doc): the mean m_n of this step's and the
        last step's, plus half its change (1.5 m_n - 0.5 m_n-1); a node that was not in the band at the
        last step (or the step before) uses this step's velocity for those."""
        drho, j = self._moments(f, p, ph, cell)
        u = j / (1.0 + drho)
        mean, wall = u, u
        if self.slip_gen[cell] == gen - 1:
            mean = 0.5 * (u + self.slip_u[cell])
            wall = 1.5 * mean - 0.5 * self.slip_mean[cell]
        self.slip_u[cell] = u
        self.slip_mean[cell] = mean
        self.slip_gen[cell] = gen
        return wall

    @ti.func
    def _slip_velocity(self, k, uw, gradient, fluid):
        """The velocity a slip wall imposes on a link of a band node: the wall's own (uw) along the skin's
        normal (phi's gradient at the node; a plate's own normal), the node's fluid velocity (`fluid`,
        _slip_average) along the skin, so that the wall takes no tangential stress."""
        normal = gradient
        if ti.cast(self.par[k, sh.P_KIND], ti.i32) == sh.PLATE:
            normal = self._plate_normal(k)
        res = uw
        size = normal.norm()
        if size > 1e-6:
            normal /= size
            rel = fluid - uw
            res = uw + rel - rel.dot(normal) * normal
        return res

    @ti.func
    def _moments(self, f: ti.template(), p, ph: ti.template(), cell):
        """(drho, j) of the post-collision populations of a cell (j a dim-vector)."""
        drho, j = 0.0, ti.Vector.zero(ti.f32, self.dim)
        for k in range(self.lattice.q):
            g = self.st.post_at(f, self.ip, p, ph, k, cell)
            drho += g
            j += g * ti.cast(self._c(k), ti.f32)
        return drho, j

    @ti.func
    def _eq(self, k, drho, u):
        """Shifted equilibrium population k (run-time index) of density 1 + drho, velocity u (dim-vector)."""
        return equilibrium_one(self.w[k], ti.cast(self._c(k), ti.f32).dot(u), u.dot(u), drho)

    @ti.func
    def _fluid(self, cell, gen):
        """A fluid node of this classification that keeps its populations (not solid, not refilled)."""
        m = self.mark[cell]
        return not ((m >> CODE_BITS) == gen and (m & (SOLID | UNCOVERED | SWEPT)) != 0)

    @ti.func
    def _solid(self, cell, gen):
        m = self.mark[cell]
        return (m >> CODE_BITS) == gen and (m & SOLID) != 0

    @ti.func
    def _crosses_plate(self, p0, p1):
        hit = False
        for k in range(self.n_pieces[None]):
            if ti.cast(self.par[k, sh.P_KIND], ti.i32) == sh.PLATE:
                if sh.plate_crossing(self.par, k, p0, p1) < 1.0:
                    hit = True
        return hit

    @ti.func
    def _book(self, k, p, force):
        """Add `force` (dim values) at point p to piece k's part (a JOINT's split with its front link)."""
        a = sh.blend(self.par, k, p)
        for s in ti.static(range(2)):
            part = ti.cast(self.par[k, sh.P_PART + s], ti.i32)
            share = a if s == 0 else 1.0 - a
            if part >= 0 and share > 0.0:
                r = [p[d] - self.refs[part, d] for d in ti.static(range(self.dim))]
                fv = [share * force[d] for d in ti.static(range(self.dim))]
                moment = [0.0, 0.0, r[0] * fv[1] - r[1] * fv[0]]
                if ti.static(self.dim == 3):
                    moment[0] = r[1] * fv[2] - r[2] * fv[1]
                    moment[1] = r[2] * fv[0] - r[0] * fv[2]
                for d in ti.static(range(self.dim)):
                    ti.atomic_add(self.impulse[part, d], ti.cast(fv[d] * FIXED, ti.i64))
                for d in ti.static(range(3)):
                    ti.atomic_add(self.impulse[part, 3 + d], ti.cast(moment[d] * FIXED, ti.i64))

    @ti.func
    def _append(self, which: ti.template(), cell):
        idx = ti.atomic_add(self.count[which], 1)
        if idx < self.capacity:
            for a in ti.static(range(self.dim)):
                self.lists[which, idx, a] = cell[a]
        else:
            self.count[3] = 1

    @ti.func
    def _listed(self, which: ti.template()):
        return ti.min(self.count[which], self.capacity)

    @ti.func
    def _root(self, near, p0, c, f0, t1, f1):
        """Where phi crosses zero on p0 + t c, t in (0, t1], from phi(p0) = f0 > 0 > phi(p0 + t1 c) = f1
        (p0 a cell's position, `near` its mask of pieces): the secant of the two, then two steps of
        Illinois regula falsi on the phi of those pieces (phi is smooth on the scale of a cell, so the
        error is far below a cell). Returns (t, the piece there)."""
        a, fa, b, fb = 0.0, f0, t1, f1
        kb, side = -1, 0
        for _ in range(2):
            t = (a * fb - b * fa) / (fb - fa)
            ft, kt = self._near_phi(near, [p0[d] + t * c[d] for d in ti.static(range(self.dim))])
            if ft < 0.0:
                b, fb, kb = t, ft, kt
                if side == -1:
                    fa *= 0.5
                side = -1
            else:
                a, fa = t, ft
                if side == 1:
                    fb *= 0.5
                side = 1
        t = (a * fb - b * fa) / (fb - fa)
        if kb < 0:  # every step landed outside: the piece at the far end
            _, kb = self._near_phi(near, [p0[d] + t1 * c[d] for d in ti.static(range(self.dim))])
        return t, kb

    # ----------------------------------------------------------------------------------- kernels
    @ti.kernel
    def _classify(self, gen: ti.i32, init: ti.i32):
        """Step 1: classify the cells of the box, then list them (in cell order on the CPU)."""
        for cell in ti.grouped(ti.ndrange(*[(self.box[a], self.box[3 + a])
                                            for a in ti.static(range(self.dim))])):
            p = self._pos(cell)
            value, _, near_pieces = sh.body_phi_near(self.par, self.table, self.n_pieces[None], p, BAND_WIDTH)
            old = self.mark[cell]
            was_solid = (old >> CODE_BITS) == gen - 1 and (old & SOLID) != 0
            code = 0
            if value < 0.0:
                code = SOLID
                if not was_solid and init == 0:
                    code |= COVERED
            else:
                if was_solid and init == 0:
                    code |= UNCOVERED
                if value < BAND_WIDTH:
                    code |= BAND
            near = 0
            for k in range(self.n_pieces[None]):
                if ti.cast(self.par[k, sh.P_KIND], ti.i32) == sh.PLATE and near == 0:
                    near = sh.plate_side(self.par, k, p)
            if near > 0 and value >= 0.0:
                code |= BAND
                prev = self.side[cell]
                if init == 0 and (prev >> 2) == gen - 1 and (prev & 3) != 0 and (prev & 3) != near:
                    code |= SWEPT
            self.side[cell] = (gen << 2) | near
            self.mark[cell] = (gen << CODE_BITS) | code
            self.phi[cell] = value
            self.near[cell] = near_pieces
        for k in range(3):
            self.count[k] = 0
        ti.loop_config(serialize=self.serial)
        for cell in ti.grouped(ti.ndrange(*[(self.box[a], self.box[3 + a])
                                            for a in ti.static(range(self.dim))])):
            code = self.mark[cell] & ((1 << CODE_BITS) - 1)
            if code & SOLID:
                self._append(1, cell)
            elif code & BAND:
                self._append(0, cell)
            if code & (UNCOVERED | SWEPT):
                self._append(2, cell)

    @ti.kernel
    def _boundary(self, f: ti.template(), p: ti.i32, ph: ti.template(), gen: ti.i32, book: ti.template()):
        """Steps 2-5 (book = 0: only reset the solid nodes, nothing booked). `book` is a compile-time
        branch: Taichi parallelizes only a kernel's top-level loops, and a loop inside a run-time `if` runs
        serially (on a GPU, in one thread)."""
        if ti.static(book):
            for r in range(self._listed(2)):
                self._refill(f, p, ph, gen, r)
        for r in range(self._listed(1)):
            self._reset(f, p, ph, book, r)
        if ti.static(book):
            for r in range(self._listed(0)):
                self._band_node(f, p, ph, gen, r)
            for r, i in ti.ndrange(self._listed(0), (1, self.lattice.q)):
                v = self.links[r, i]
                if v < 0.5 * NO_LINK:
                    y = self._wrap(self._cell(0, r) + self._c(i))
                    self.st.store_at(f, self.ip, p, ph, self.st.opp_table[i], y, v)

    @ti.func
    def _refill(self, f: ti.template(), p, ph: ti.template(), gen, r):
        """Step 2 for the r-th refilled node."""
        cell = self._cell(2, r)
        pf = self._pos(cell)
        swept = (self.mark[cell] & SWEPT) != 0
        _, k = self._body_phi(pf)
        normal = ti.Vector.zero(ti.f32, self.dim)
        if swept:
            for j in range(self.n_pieces[None]):
                if ti.cast(self.par[j, sh.P_KIND], ti.i32) == sh.PLATE and sh.plate_side(self.par, j, pf) > 0:
                    k = j
            sign = ti.select(sh.plate_side(self.par, k, pf) == 1, 1.0, -1.0)
            normal = sign * self._plate_normal(k)
        else:
            normal = self._phi_gradient(cell)
        best, best_dot = -1, -2.0
        for j in range(1, self.lattice.q):
            nb = self._wrap(cell + self._c(j))
            nbf = self._pos(cell + self._c(j))
            if self._fluid(nb, gen) and not self._crosses_plate(pf, nbf):
                if self._body_phi(nbf)[0] >= 0.0:
                    cj = ti.cast(self._c(j), ti.f32)
                    along = normal.dot(cj) / cj.norm()
                    if along > best_dot:
                        best, best_dot = j, along
        uw = ti.Vector(sh.wall_velocity(self.par, k, pf))
        d_nb, u_nb = 0.0, ti.Vector.zero(ti.f32, self.dim)
        nb = self._wrap(cell + self._c(ti.max(best, 0)))
        if best >= 0:  # the neighbour's density and non-equilibrium part
            d_nb, j_nb = self._moments(f, p, ph, nb)
            u_nb = j_nb / (1.0 + d_nb)
        j_new, j_old = ti.Vector.zero(ti.f32, self.dim), ti.Vector.zero(ti.f32, self.dim)
        for i in range(self.lattice.q):
            c = ti.cast(self._c(i), ti.f32)
            g = self._eq(i, d_nb, uw)
            if best >= 0:
                g += self.st.post_at(f, self.ip, p, ph, i, nb) - self._eq(i, d_nb, u_nb)
            j_old += c * self.st.post_at(f, self.ip, p, ph, i, cell)
            j_new += c * g
            self.st.store_at(f, self.ip, p, ph, i, cell, g)
        if (self.mark[cell] & UNCOVERED) != 0:  # it was solid (uncovered, perhaps swept too): no fluid
            j_old *= 0.0
        self._book(k, pf, j_old - j_new)

    @ti.func
    def _reset(self, f: ti.template(), p, ph: ti.template(), book, r):
        """Step 3 for the r-th solid node (and the momentum of a covered one, step 5)."""
        cell = self._cell(1, r)
        pf = self._pos(cell)
        _, k = self._near_phi(self.near[cell], pf)
        if book != 0 and (self.mark[cell] & COVERED) != 0:
            _, j_old = self._moments(f, p, ph, cell)
            self._book(k, pf, j_old)
        uw = ti.Vector(sh.wall_velocity(self.par, k, pf))
        for i in range(self.lattice.q):
            self.st.store_at(f, self.ip, p, ph, i, cell, self._eq(i, 0.0, uw))

    @ti.func
    def _band_node(self, f: ti.template(), p, ph: ti.template(), gen, r):
        """Steps 4 and 5 for the r-th band node: for each of its links that crosses the skin (`_link`), the
        bounced population into `links` (written after all nodes are done) and the momentum exchanged."""
        cell = self._cell(0, r)
        pf = self._pos(cell)
        near, phi_x = self.near[cell], self.phi[cell]
        near_plate = (self.side[cell] & 3) != 0  # only then can a link from the cell cross a plate
        gradient, fluid = ti.Vector.zero(ti.f32, self.dim), ti.Vector.zero(ti.f32, self.dim)
        if ti.static(self.slip):
            fluid = self._slip_average(f, p, ph, gen, cell)
            gradient = self._phi_gradient(cell)
        for i in range(1, self.lattice.q):
            self.links[r, i] = NO_LINK
            q, k, second = self._link(gen, cell, pf, near, phi_x, near_plate, i)
            if q < 1.0:
                ci = ti.cast(self._c(i), ti.f32)
                xw = [pf[a] + q * ci[a] for a in ti.static(range(self.dim))]
                uw = ti.Vector(sh.wall_velocity(self.par, k, xw))
                if ti.static(self.slip):
                    uw = self._slip_velocity(k, uw, gradient, fluid)
                wall = -6.0 * self.w[i] * ci.dot(uw)
                out = self.st.post_at(f, self.ip, p, ph, i, cell)
                val = 0.0
                if q >= 0.5:
                    back = self.st.post_at(f, self.ip, p, ph, self.st.opp_table[i], cell)
                    val = (out + (2.0 * q - 1.0) * back + wall) / (2.0 * q)
                elif second == 1:
                    behind = self.st.post_at(f, self.ip, p, ph, i, self._wrap(cell - self._c(i)))
                    val = 2.0 * q * out + (1.0 - 2.0 * q) * behind + wall
                else:  # no fluid node behind: plain bounce-back
                    val = out + wall
                self.links[r, i] = val
                self._book(k, xw, ci * (out + val))

    @ti.func
    def _link(self, gen, cell, pf, near, phi_x, near_plate, i):
        """Link i of a band node (its cell, position, mask of near pieces, phi, whether it lies beside a
        plate): (q where it crosses the skin, at least 1e-4; NO_HIT: it does not), the piece there, and
        whether the node behind, x - c_i, is fluid on the same side (1) or not (0)."""
        ci = ti.cast(self._c(i), ti.f32)
        y = self._wrap(cell + self._c(i))
        yf = self._pos(cell + self._c(i))
        here = (self.mark[y] >> CODE_BITS) == gen
        q, k = sh.NO_HIT, -1
        if self._solid(y, gen):
            q, k = self._root(near, pf, ci, phi_x, 1.0, self.phi[y])
        elif here and phi_x + self.phi[y] < ci.norm():  # both ends fluid: a part thinner than the link?
            mid = [pf[a] + 0.5 * ci[a] for a in ti.static(range(self.dim))]
            f_mid, _ = self._near_phi(near, mid)
            if f_mid < 0.0:
                q, k = self._root(near, pf, ci, phi_x, 0.5, f_mid)
        if near_plate:
            for j in range(self.n_pieces[None]):
                if ti.cast(self.par[j, sh.P_KIND], ti.i32) == sh.PLATE:
                    t = sh.plate_crossing(self.par, j, pf, yf)
                    if t < q:
                        q, k = t, j
        if k < 0:  # no piece at the crossing (a point beyond every piece's box): no wall
            q = sh.NO_HIT
        second = 0
        if q < 0.5:
            z = self._wrap(cell - self._c(i))
            if not self._solid(z, gen) and not (near_plate and
                                                self._crosses_plate(self._pos(cell - self._c(i)), pf)):
                second = 1
        return ti.max(q, 1.0e-4), k, second

    @ti.kernel
    def _shifted(self, field: ti.template(), off: ti.types.ndarray()):
        for cell in ti.grouped(self._scratch):
            src = cell
            inside = True
            for a in ti.static(range(self.dim)):
                src[a] = cell[a] + off[a]
                inside = inside and 0 <= src[a] and src[a] < ti.static(self.solver.shape[a])
            self._scratch[cell] = field[src] if inside else 0
        for cell in ti.grouped(field):
            field[cell] = self._scratch[cell]

    @ti.kernel
    def _solid_sums(self, f: ti.template(), p: ti.i32, ph: ti.template()):
        for a in range(1 + self.dim):
            self.sums[a] = 0.0
        ti.loop_config(serialize=self.serial)
        for r in range(self._listed(1)):
            drho, j = self._moments(f, p, ph, self._cell(1, r))
            self.sums[0] += ti.cast(1.0 + drho, ti.f64)
            for a in ti.static(range(self.dim)):
                self.sums[1 + a] += ti.cast(j[a], ti.f64)
