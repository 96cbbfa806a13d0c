"""A sharp body on an LBMSolver: link-wise interpolated bounce-back, momentum exchange and refill.

Lattice units of the solver (cells, steps), its natural grid coordinates. The body is a union of rigid
pieces (shapes.py). `apply(pieces)` runs before every solver step, with the pieces posed at the middle of
that step; it leaves the fused sweep untouched and works on the post-collision populations that the step
will stream (stepper.py's `_own_post` / `_post_loc` find them in either streaming phase):

1. Classify the cells of the pieces' boxes: solid (phi < 0), fluid near the skin ("band": phi < 3 cells
   or within 2 cells of a plate), and the changes since the last call: fluid covered by the body, solid
   uncovered, and fluid that a plate swept past (it changed sides: `shapes.plate_side`).
2. Refill the uncovered and swept nodes (Caiazzo 2008, "equilibrium + non-equilibrium extrapolation"):
   the equilibrium at the wall velocity and the mean density of the valid fluid neighbours (same side,
   not solid, not refilled), plus the non-equilibrium part of the neighbour most nearly along the normal
   into the fluid (the phi gradient; for a swept node the plate's normal towards its new side).
3. Reset solid nodes to the equilibrium at rest density and the body's velocity (their populations are
   never read by the fluid, so this only keeps them bounded and readable).
4. For every link from a band node x along c_i that crosses the skin (towards a solid node, through a part
   thinner than the link, or through a plate) at the fraction q: the population x will pull from
   x + c_i is replaced by the linear interpolated bounce-back of Bouzidi, Firdaouss & Lallemand (2001,
   Phys. Fluids 13:3452) with the moving-wall term of Lallemand & Luo (2003, JCP 184:406), rho_0 = 1:
       q <  1/2: f_ib(x) = 2q f_i(x) + (1 - 2q) f_i(x - c_i) - 6 w_i c_i.u_w
       q >= 1/2: f_ib(x) = [f_i(x) + (2q - 1) f_ib(x) - 6 w_i c_i.u_w] / (2q)
   (f post-collision, ib the opposite direction); where x - c_i is not a fluid node on the same side
   (thin gaps, both sides of a plate) q < 1/2 falls back to plain bounce-back (as waLBerla's CurvedLinear).
   All values are computed before any is written.
5. The momentum exchanged, Galilean invariant (Wen et al. 2014, JCP 266:161), per link
       F = c_i (f_i + f_ib) - u_w (f_i - f_ib)   (unshifted populations),
   plus the momentum of the nodes covered (to the body) and of the nodes refilled (from the body, minus
   what a swept node held before; Aidun, Lu & Ding 1998, JFM 373:287), summed per part as a force and a
   moment about the part's reference point in 64-bit fixed point: integer sums do not depend on the order
   of the atomic adds, so CPU and GPU runs are deterministic. `take_impulse()` returns the sums (momentum
   given to each part, lattice units) since the last call.

Cost: the classification walks the pieces' boxes (volume); the rest is proportional to the skin.
"""


import numpy as np
import taichi as ti

from fidelity.lbm import runtime
from fidelity.lbm import shapes as sh
from fidelity.lbm import stepper as st
from fidelity.lbm.lattice import dot_c, equilibrium, moments

SOLID, BAND, UNCOVERED, SWEPT, COVERED, CODE_BITS = 1, 2, 4, 8, 16, 5
BAND_WIDTH = 3.0  # cells: fluid nodes with phi below this test their links (phi's Lipschitz constant ~1.5)
THIN = 1.5  # cells: both ends of a link this close to the skin: test its midpoint for a thin part
NO_LINK = 1.0e30
FIXED = float(2**36)  # fixed-point scale of the impulse sums (lattice units)


class SharpBoundaryError(RuntimeError):
    """The body left the grid's interior or outgrew the boundary's capacity."""


@ti.data_oriented
class SharpBoundary:
    """The link-wise boundary of a body on `solver` (module doc); `n_parts` force buckets; `profile`: the
    section table of SECTION pieces (shapes.Profile); `capacity`: the most band, solid or refilled cells
    (default: every cell of the grid up to 2^20)."""

    def __init__(self, solver, n_parts: int, profile: "sh.Profile | None" = None, capacity: int | None = None):
        self.solver, self.st, self.lattice = solver, solver._stepper, solver.lattice
        self.dim, self.n_parts = solver.dim, int(n_parts)
        shape = solver.shape
        cap = int(capacity or min(int(np.prod(shape)), 1 << 20))
        self.capacity = cap
        self.mark = ti.field(ti.i32, shape)  # gen << CODE_BITS | code of the last classification
        self.side = ti.field(ti.i32, shape)  # gen << 2 | plate side code
        self.phi = ti.field(ti.f32, shape)
        self.band = ti.Vector.field(self.dim, ti.i32, cap)
        self.solid = ti.Vector.field(self.dim, ti.i32, cap)
        self.refill = ti.Vector.field(self.dim, ti.i32, cap)
        self.count = ti.field(ti.i32, 4)  # band, solid, refill, overflow
        self.links = ti.field(ti.f32, (cap, self.lattice.q))  # bounced populations of the band's links
        self.q = ti.field(ti.f32, (cap, self.lattice.q))  # where each link crosses the skin
        self.hit = ti.field(ti.i32, (cap, self.lattice.q))  # 2 piece + second fluid node
        self.c = ti.Vector.field(self.dim, ti.i32, self.lattice.q)
        self.c.from_numpy(self.lattice.c.astype(np.int32))
        self.impulse = ti.field(ti.i64, (self.n_parts, 6))
        self.sums = ti.field(ti.f64, 1 + self.dim)  # solid nodes' mass and momentum
        self.table = ti.field(ti.f32, (sh.TABLE, 2))
        if profile is not None:
            self.table.from_numpy(profile.table())
        self.periodic = tuple(solver.faces[2 * a].kind == "periodic" for a in range(self.dim))
        self.gen = 1
        self.serial = runtime.is_cpu()  # list building in cell order: deterministic lists on the CPU
        self.counts = (0, 0, 0)

    # ----------------------------------------------------------------------------------- public API
    def initialize(self, pieces: np.ndarray) -> None:
        """Classify the grid for the pieces without booking any change (after the fluid was set, or moved
        by whole cells with the body) and reset the solid nodes."""
        self._classify_all(pieces, init=True)
        s = self.solver
        refs = np.zeros((self.n_parts, 3), np.float32)
        self._reset(s._f, s._ip, s._p, s._phase, self._par, len(self._par), 0, refs)

    def apply(self, pieces: np.ndarray, refs: np.ndarray) -> None:
        """Before a solver step: steps 1-5 of the module doc for the pieces (rows of shapes, posed at the
        middle of the step); moments booked about refs (n_parts, 3) cells (2-D: z ignored)."""
        refs = np.ascontiguousarray(refs, dtype=np.float32).reshape(self.n_parts, -1)
        if refs.shape[1] < 3:
            refs = np.concatenate([refs, np.zeros((self.n_parts, 3 - refs.shape[1]), np.float32)], axis=1)
        self._classify_all(pieces, init=False)
        s, par, n = self.solver, self._par, len(self._par)
        self._refill(s._f, s._ip, s._p, s._phase, par, n, self.gen, refs)
        self._reset(s._f, s._ip, s._p, s._phase, par, n, 1, refs)
        self._geometry(par, n, self.gen)
        self._bounce(s._f, s._ip, s._p, s._phase, par, refs)
        self._write(s._f, s._ip, s._p, s._phase)

    def take_impulse(self) -> np.ndarray:
        """Momentum given to each part since the last call, (n_parts, 6): force x steps (3) and moment
        about its reference point (3; 2-D: only z), lattice units; the sums restart at zero."""
        out = self.impulse.to_numpy().astype(np.float64) / FIXED
        self.impulse.fill(0)
        counts = self.count.to_numpy()
        if counts[3]:
            raise SharpBoundaryError(f"the body needs more than {self.capacity} band, solid or refilled cells "
                                     "of the sharp boundary; pass a larger `capacity`")
        self.counts = tuple(int(v) for v in counts[:3])
        return out

    def solid_mass_momentum(self) -> tuple[float, np.ndarray]:
        """Mass and momentum (dim,) held by the solid nodes now (lattice units): not fluid, so subtract them
        from the solver's totals for the fluid's."""
        s = self.solver
        self.sums.fill(0.0)
        self._solid_sums(s._f, s._ip, s._p, s._phase)
        v = self.sums.to_numpy()
        return float(v[0]), v[1:]

    # ----------------------------------------------------------------------------------- internals
    def _classify_all(self, pieces: np.ndarray, init: bool) -> None:
        par = np.ascontiguousarray(pieces, dtype=np.float32).reshape(-1, sh.NPP)
        if not np.isfinite(par).all():
            raise ValueError("the body's pieces are not finite")
        lo = np.floor(par[:, sh.P_LO: sh.P_LO + self.dim].min(axis=0)).astype(np.int64)
        hi = np.ceil(par[:, sh.P_HI: sh.P_HI + self.dim].max(axis=0)).astype(np.int64)
        shape = np.asarray(self.solver.shape)
        wrap = np.asarray(self.periodic)
        lo, hi = np.where(wrap, np.maximum(lo, 0), lo), np.where(wrap, np.minimum(hi, shape), hi)
        if ((lo < 1) & ~wrap).any() or ((hi > shape - 1) & ~wrap).any():
            raise SharpBoundaryError(f"the body's cells {lo.tolist()}..{hi.tolist()} reach the grid's faces "
                                     f"(grid {shape.tolist()}, one cell kept free on each side); move or "
                                     "enlarge the grid")
        box = np.zeros(6, np.int32)
        box[: self.dim], box[3: 3 + self.dim] = lo, hi
        self.gen += 1
        self._par = par
        self._classify(par, len(par), box, self.gen, int(init))
        self._compact(box, self.gen)

    @ti.func
    def _wrap(self, cell):
        """A neighbour's cell index wrapped along the periodic axes."""
        out = cell
        for a in ti.static(range(self.dim)):
            if ti.static(self.periodic[a]):
                n = ti.static(self.solver.shape[a])
                out[a] = (cell[a] + n) % n
        return out

    @ti.func
    def _pos(self, cell):
        return [ti.cast(cell[a], ti.f32) for a in ti.static(range(self.dim))]

    @ti.kernel
    def _classify(self, par: ti.types.ndarray(), n: ti.i32, box: ti.types.ndarray(), gen: ti.i32,
                  init: ti.i32):
        for cell in ti.grouped(ti.ndrange(*[(box[a], box[3 + a]) for a in ti.static(range(self.dim))])):
            p = self._pos(cell)
            phi, _ = sh.body_phi(par, self.table, n, p)
            old = self.mark[cell]
            was_solid = (old >> CODE_BITS) == gen - 1 and (old & SOLID) != 0
            code = 0
            if phi < 0.0:
                code = SOLID
                if not was_solid and init == 0:
                    code |= COVERED
            else:
                if was_solid and init == 0:
                    code |= UNCOVERED
                if phi < BAND_WIDTH:
                    code |= BAND
            side = 0
            for k in range(n):
                if ti.cast(par[k, sh.P_KIND], ti.i32) == sh.PLATE and side == 0:
                    side = sh.plate_side(par, k, p)
            if side > 0 and phi >= 0.0:
                code |= BAND
                prev = self.side[cell]
                if init == 0 and (prev >> 2) == gen - 1 and (prev & 3) != 0 and (prev & 3) != side:
                    code |= SWEPT
            self.side[cell] = (gen << 2) | side
            self.mark[cell] = (gen << CODE_BITS) | code
            self.phi[cell] = phi

    @ti.func
    def _append(self, lst: ti.template(), slot: ti.template(), cell):
        idx = ti.atomic_add(self.count[slot], 1)
        if idx < self.capacity:
            lst[idx] = cell
        else:
            self.count[3] = 1

    @ti.kernel
    def _compact(self, box: ti.types.ndarray(), gen: ti.i32):
        for k in range(3):
            self.count[k] = 0
        ti.loop_config(serialize=self.serial)
        for cell in ti.grouped(ti.ndrange(*[(box[a], box[3 + a]) for a in ti.static(range(self.dim))])):
            code = self.mark[cell] & ((1 << CODE_BITS) - 1)
            if code & SOLID:
                self._append(self.solid, 1, cell)
            elif code & BAND:
                self._append(self.band, 0, cell)
            if code & (UNCOVERED | SWEPT):
                self._append(self.refill, 2, cell)

    @ti.func
    def _g(self, f: ti.template(), iv, p, ph: ti.template(), cell):
        """The post-collision (shifted) populations of a cell, a list of Q scalars."""
        pos = [cell[a] for a in ti.static(range(self.dim))]
        return [self.st._own_post(f, iv, p, ph, k, False, pos)[0] for k in ti.static(range(self.lattice.q))]

    @ti.func
    def _store(self, f: ti.template(), iv, p, ph: ti.template(), cell, g):
        pos = [cell[a] for a in ti.static(range(self.dim))]
        for k in ti.static(range(self.lattice.q)):
            self.st._write(f, iv, p, ti.static(self.st._slot(ph, k)), self.st._post_loc(iv, ph, k, False, pos),
                           g[k])

    @ti.func
    def _fluid(self, cell, gen):
        """A fluid node of this classification that keeps its populations (not solid, not refilled)."""
        m = self.mark[cell]
        return not ((m >> CODE_BITS) == gen and (m & (SOLID | UNCOVERED | SWEPT)) != 0)

    @ti.func
    def _crosses_plate(self, par: ti.template(), n, p0, p1):
        hit = False
        for k in range(n):
            if ti.cast(par[k, sh.P_KIND], ti.i32) == sh.PLATE:
                hit = hit or sh.plate_crossing(par, k, p0, p1) < 1.0
        return hit

    @ti.func
    def _book(self, par: ti.template(), refs: ti.template(), k, p, force):
        """Add `force` (list of dim) at point p to piece k's part (a JOINT's split with its front link)."""
        a = sh.blend(par, k, p)
        for s in ti.static(range(2)):
            part = ti.cast(par[k, sh.P_PART + s], ti.i32)
            share = a if s == 0 else 1.0 - a
            if part >= 0 and share > 0.0:
                r = [p[d] - refs[part, d] for d in ti.static(range(self.dim))]
                fv = [share * force[d] for d in ti.static(range(self.dim))]
                moment = [0.0, 0.0, r[0] * fv[1] - r[1] * fv[0]]
                if ti.static(self.dim == 3):
                    moment[0] = r[1] * fv[2] - r[2] * fv[1]
                    moment[1] = r[2] * fv[0] - r[0] * fv[2]
                for d in ti.static(range(self.dim)):
                    ti.atomic_add(self.impulse[part, d], ti.cast(fv[d] * FIXED, ti.i64))
                for d in ti.static(range(3)):
                    ti.atomic_add(self.impulse[part, 3 + d], ti.cast(moment[d] * FIXED, ti.i64))

    @ti.kernel
    def _refill(self, f: ti.template(), ip: ti.types.ndarray(), p: ti.i32, ph: ti.template(),
                par: ti.types.ndarray(), n: ti.i32, gen: ti.i32, refs: ti.types.ndarray()):
        for r in range(self.count[2]):
            iv = self.st._local(ip, st.N_IPARAMS, ti.i32)
            cell = self.refill[r]
            pf = self._pos(cell)
            swept = (self.mark[cell] & SWEPT) != 0
            _, k = sh.body_phi(par, self.table, n, pf)
            normal = ti.Vector.zero(ti.f32, self.dim)
            if swept:
                for j in range(n):
                    if ti.cast(par[j, sh.P_KIND], ti.i32) == sh.PLATE and sh.plate_side(par, j, pf) > 0:
                        k = j
                sign = ti.select(sh.plate_side(par, k, pf) == 1, 1.0, -1.0)
                normal[0], normal[1] = -sign * par[k, sh.P_SIN], sign * par[k, sh.P_COS]
            else:
                for a in ti.static(range(self.dim)):
                    e = ti.Vector.unit(self.dim, a, ti.i32)
                    normal[a] = self.phi[self._wrap(cell + e)] - self.phi[self._wrap(cell - e)]
            best, best_dot = -1, -2.0
            for j in range(1, self.lattice.q):
                nb = self._wrap(cell + self.c[j])
                nbf = self._pos(cell + self.c[j])
                if self._fluid(nb, gen) and not self._crosses_plate(par, n, pf, nbf):
                    if sh.body_phi(par, self.table, n, nbf)[0] >= 0.0:
                        cj = ti.cast(self.c[j], ti.f32)
                        along = normal.dot(cj) / cj.norm()
                        if along > best_dot:
                            best, best_dot = j, along
            uw = sh.wall_velocity(par, k, pf)
            g_new = ti.Vector(equilibrium(self.lattice, 0.0, uw))
            if best >= 0:  # the neighbour's density and non-equilibrium part
                g_nb = ti.Vector(self._g(f, iv, p, ph, self._wrap(cell + self.c[best])))
                d_nb, j_nb = moments(self.lattice, g_nb)
                u_nb = [j_nb[a] / (1.0 + d_nb) for a in ti.static(range(self.dim))]
                g_new = ti.Vector(equilibrium(self.lattice, d_nb, uw)) + g_nb - ti.Vector(equilibrium(self.lattice, d_nb, u_nb))
            _, j_new = moments(self.lattice, g_new)
            _, j_old = moments(self.lattice, self._g(f, iv, p, ph, cell))
            held = ti.select(swept, 1.0, 0.0)  # an uncovered node held no fluid
            self._book(par, refs, k, pf, [held * j_old[a] - j_new[a] for a in ti.static(range(self.dim))])
            self._store(f, iv, p, ph, cell, g_new)

    @ti.kernel
    def _reset(self, f: ti.template(), ip: ti.types.ndarray(), p: ti.i32, ph: ti.template(),
               par: ti.types.ndarray(), n: ti.i32, book: ti.i32, refs: ti.types.ndarray()):
        for r in range(self.count[1]):
            iv = self.st._local(ip, st.N_IPARAMS, ti.i32)
            cell = self.solid[r]
            pf = self._pos(cell)
            _, k = sh.body_phi(par, self.table, n, pf)
            if book != 0 and (self.mark[cell] & COVERED) != 0:
                _, j_old = moments(self.lattice, self._g(f, iv, p, ph, cell))
                self._book(par, refs, k, pf, j_old)
            self._store(f, iv, p, ph, cell, equilibrium(self.lattice, 0.0, sh.wall_velocity(par, k, pf)))

    @ti.func
    def _root(self, par: ti.template(), n, p0, c, f0, t1):
        """Where phi crosses zero on p0 + t c, t in (0, t1], phi(p0) = f0 > 0 > phi(p0 + t1 c): Illinois
        regula falsi, 4 iterations. Returns (t, the piece at the crossing)."""
        a, fa, b = 0.0, f0, t1
        fb, kb = sh.body_phi(par, self.table, n, [p0[d] + t1 * c[d] for d in ti.static(range(self.dim))])
        side = 0
        for _ in range(4):
            t = (a * fb - b * fa) / (fb - fa)
            ft, kt = sh.body_phi(par, self.table, n, [p0[d] + t * c[d] for d in ti.static(range(self.dim))])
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
        return t, kb

    @ti.kernel
    def _geometry(self, par: ti.types.ndarray(), n: ti.i32, gen: ti.i32):
        """For every link of every band node: the fraction q where it crosses the skin (NO_HIT: it does
        not) and hit = 2 piece + (the node behind, x - c_i, is fluid on the same side)."""
        for r, i in ti.ndrange(self.count[0], (1, self.lattice.q)):
            cell = self.band[r]
            pf = self._pos(cell)
            phi_x = self.phi[cell]
            ci = ti.cast(self.c[i], ti.f32)
            y = self._wrap(cell + self.c[i])
            yf = self._pos(cell + self.c[i])
            my = self.mark[y]
            here = (my >> CODE_BITS) == gen
            q, k = sh.NO_HIT, -1
            if here and (my & SOLID) != 0:
                q, k = self._root(par, n, pf, ci, phi_x, 1.0)
            elif here and phi_x < THIN and self.phi[y] < THIN:
                if sh.body_phi(par, self.table, n, [pf[a] + 0.5 * ci[a] for a in ti.static(range(self.dim))])[0] < 0.0:
                    q, k = self._root(par, n, pf, ci, phi_x, 0.5)
            for j in range(n):
                if ti.cast(par[j, sh.P_KIND], ti.i32) == sh.PLATE:
                    t = sh.plate_crossing(par, j, pf, yf)
                    if t < q:
                        q, k = t, j
            if k < 0:  # no piece at the crossing (a point beyond every piece's box): no wall
                q = sh.NO_HIT
            second = 0
            if q < 0.5:
                z = self._wrap(cell - self.c[i])
                mz = self.mark[z]
                if not ((mz >> CODE_BITS) == gen and (mz & SOLID) != 0):
                    if not self._crosses_plate(par, n, self._pos(cell - self.c[i]), pf):
                        second = 1
            self.q[r, i] = ti.max(q, 1.0e-4)
            self.hit[r, i] = 2 * k + second

    @ti.kernel
    def _bounce(self, f: ti.template(), ip: ti.types.ndarray(), p: ti.i32, ph: ti.template(),
                par: ti.types.ndarray(), refs: ti.types.ndarray()):
        """The bounced populations (into `links`, written later by _write) and the momentum exchanged."""
        for r in range(self.count[0]):
            iv = self.st._local(ip, st.N_IPARAMS, ti.i32)
            cell = self.band[r]
            pos = [cell[a] for a in ti.static(range(self.dim))]
            pf = self._pos(cell)
            for i in ti.static(range(1, self.lattice.q)):
                ci = ti.static(self.lattice.c[i].tolist())
                wi = ti.static(float(self.lattice.w[i]))
                self.links[r, i] = NO_LINK
                q = self.q[r, i]
                if q < 1.0:
                    k, second = self.hit[r, i] // 2, self.hit[r, i] % 2
                    xw = [pf[a] + q * ci[a] for a in ti.static(range(self.dim))]
                    uw = sh.wall_velocity(par, k, xw)
                    wall = ti.static(-6.0 * wi) * dot_c(self.lattice, i, uw)
                    out = self.st._own_post(f, iv, p, ph, i, False, pos)[0]
                    val = 0.0
                    if q >= 0.5:
                        back = self.st._own_post(f, iv, p, ph, ti.static(int(self.lattice.opposite[i])), False, pos)[0]
                        val = (out + (2.0 * q - 1.0) * back + wall) / (2.0 * q)
                    elif second == 1:
                        z = self._wrap(cell - ti.Vector(ci, dt=ti.i32))
                        behind = [z[a] for a in ti.static(range(self.dim))]
                        val = 2.0 * q * out + (1.0 - 2.0 * q) * self.st._own_post(f, iv, p, ph, i, False,
                                                                                 behind)[0] + wall
                    else:  # no fluid node behind: plain bounce-back
                        val = out + wall
                    self.links[r, i] = val
                    f_out, f_in = out + wi, val + wi
                    force = [ti.static(float(ci[a])) * (f_out + f_in) - uw[a] * (f_out - f_in)
                             for a in ti.static(range(self.dim))]
                    self._book(par, refs, k, xw, force)

    @ti.kernel
    def _write(self, f: ti.template(), ip: ti.types.ndarray(), p: ti.i32, ph: ti.template()):
        for r in range(self.count[0]):
            iv = self.st._local(ip, st.N_IPARAMS, ti.i32)
            cell = self.band[r]
            for i in ti.static(range(1, self.lattice.q)):
                v = self.links[r, i]
                if v < 0.5 * NO_LINK:
                    opp = ti.static(int(self.lattice.opposite[i]))
                    y = self._wrap(cell + ti.Vector(ti.static(self.lattice.c[i].tolist()), dt=ti.i32))
                    pos = [y[a] for a in ti.static(range(self.dim))]
                    self.st._write(f, iv, p, ti.static(self.st._slot(ph, opp)),
                                   self.st._post_loc(iv, ph, opp, False, pos), v)

    @ti.kernel
    def _solid_sums(self, f: ti.template(), ip: ti.types.ndarray(), p: ti.i32, ph: ti.template()):
        ti.loop_config(serialize=self.serial)
        for r in range(self.count[1]):
            iv = self.st._local(ip, st.N_IPARAMS, ti.i32)
            drho, j = moments(self.lattice, self._g(f, iv, p, ph, self.solid[r]))
            self.sums[0] += ti.cast(1.0 + drho, ti.f64)
            for a in ti.static(range(self.dim)):
                self.sums[1 + a] += ti.cast(j[a], ti.f64)
