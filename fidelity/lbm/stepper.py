"""The compiled LBM sweep on the lane layout, shared by every solver with the same static configuration.

A `Stepper` holds only what must be known at compile time (velocity set, lane count, collision operator,
boundary kinds, sponge widths, ambient state); grid sizes, boxes, tau, the Smagorinsky constant and the
body force arrive at run time in two small parameter arrays. The state is in Taichi fields passed as
template arguments (Taichi 1.7 scalarizes vector ndarrays, a factor ~5 in speed); storage.py pools them
so that solvers of one configuration reuse the compiled kernels. Lattice units throughout.

A Stepper is
layout.Layout (where each population lives) < streaming.Streaming (the pull with the boundary rules) <
Stepper (collision, the cell update, the loops), with state_kernels.StateKernels beside the sweep.

The sweep is two parallel loops: one over the cells that touch no face, one over the rest (one loop for a
fully periodic grid); large 3-D grids on the CPU run z serially inside (`serial_lines`).
Faces normal to y/z are handled for whole vectors; the x faces touch only the first lane of block 0 and the
last lane of block nb - 1, which are recomputed cell by cell ("point mode") with the same rules. Far-field
x faces, whose rule is a constant, are set by a lane mask instead on the rows that touch no other face, so
blocks 0 and nb - 1 of those rows run in the interior loop (the env's window sweep: 7-11 % faster).
"""

import math

import taichi as ti

from fidelity.lbm import boundary as bc
from fidelity.lbm import runtime
from fidelity.lbm.collision import collide
from fidelity.lbm.lattice import moments, velocity
from fidelity.lbm.layout import (
    F_BODY,
    F_SMAG,
    F_SPONGE,
    F_TAU,
    I_FHI,
    I_FLO,
    I_N1,
    I_N2,
    I_NB,
    N_FPARAMS,
    N_IPARAMS,
    STREAMED,
)
from fidelity.lbm.state_kernels import StateKernels
from fidelity.lbm.streaming import Streaming


def smagorinsky_coefficient(c: float) -> float:
    """The factor 18 sqrt(2) C^2 of the closed-form LES relaxation time."""
    return 18.0 * math.sqrt(2.0) * c * c


def supports_inplace(faces: list) -> bool:
    """True when the in-place (AA) scheme can stream with these faces: x faces periodic or far-field, no
    outflow face (layout.py's module doc)."""
    return faces[0].kind in ("periodic", "far_field") and all(f.kind != "outflow" for f in faces)


SERIAL_MIN_LINES = 1024


def serial_lines(shape: tuple, lanes: int) -> bool:
    """Loop structure for a grid: serial lines along z (one parallel task per (block, y) row) for 3-D
    grids of at least SERIAL_MIN_LINES rows on the CPU, else one flat parallel loop over (block, row).
    Measured on the 2-core VM, alternating both in one process (BGK): 128x96x32 (1,536 rows) 167-241
    MLUPS serial against 125-166 flat; 64x56x24 (448 rows) 84-120 against 101-149; D2Q9 512x256 125-161
    against 181-200."""
    return runtime.is_cpu() and len(shape) == 3 and (shape[0] // lanes) * shape[1] >= SERIAL_MIN_LINES


_CACHE: dict = {}


def get_stepper(lattice, lanes: int, collision: str, les: bool, faces: list, ambient_rho: float,
                ambient_u: tuple, body_force: bool, inplace: bool, serial: bool) -> "Stepper":
    """The shared Stepper for this static configuration (created on first use)."""
    key = (lattice.name, lanes, collision, les, tuple((f.kind, f.moving, f.rho, f.sponge) for f in faces),
           float(ambient_rho), tuple(float(v) for v in ambient_u[: lattice.dim]), body_force, inplace, serial)
    if key not in _CACHE:
        _CACHE[key] = Stepper(lattice, lanes, collision, les, faces, ambient_rho, ambient_u, body_force,
                              inplace, serial)
        _CACHE[key].key = key
    return _CACHE[key]


@ti.data_oriented
class Stepper(StateKernels, Streaming):
    """Compiled kernels for one static configuration (see module doc)."""

    def __init__(self, lattice, lanes, collision, les, faces, ambient_rho, ambient_u, body_force, inplace,
                 serial):
        super().__init__(lattice, lanes, faces, inplace, ambient_rho, ambient_u)
        self.collision = collision
        self.les = les
        self.has_body_force = body_force
        self.has_sponge = any(f.sponge > 0 for f in faces)
        self.periodic = all(f.kind == "periodic" for f in faces)
        self.x_far = faces[0].kind == faces[1].kind == "far_field"  # x faces by lane masks (_pulled)
        self.serial = serial  # loop structure (_tasks, serial_lines)

    # ------------------------------------------------------------------------- the cell update
    @ti.func
    def _in_force_rows(self, ip: ti.template(), r):
        """True when row r (rest coordinates) crosses the force box."""
        inside = True
        for a in ti.static(range(1, self.dim)):
            inside = inside and ip[I_FLO + a] <= r[a - 1] and r[a - 1] < ip[I_FHI + a]
        return inside

    @ti.func
    def _read_force(self, fl: ti.template(), ip: ti.template(), fp: ti.template(), b, r):
        """Force components (lane vectors): the gathered force (zero outside the force box) where row r
        crosses the box, plus the constant body force."""
        comps = [self._zero(True) for _ in ti.static(range(self.dim))]
        if self._in_force_rows(ip, r):
            idx = self._idx(ip, b, r)
            for a in ti.static(range(self.dim)):
                comps[a] = fl[a, idx]
        if ti.static(self.has_body_force):
            for a in ti.static(range(self.dim)):
                comps[a] += fp[F_BODY + a]
        return comps

    @ti.func
    def _relax(self, ip: ti.template(), fp: ti.template(), g, drho, j, force: ti.template(), nat):
        """Post-collision populations (force list, or [] for none; then the sponge) of the cell(s) at
        natural coordinates nat (entries scalars or lane vectors)."""
        jf = [j[a] for a in ti.static(range(self.dim))]
        if ti.static(len(force) > 0):  # Guo: u = (sum c f + F/2) / rho
            for a in ti.static(range(self.dim)):
                jf[a] = j[a] + 0.5 * force[a]
        u = velocity(jf, drho)
        out = collide(self.lattice, self.collision, self.les, g, drho, u, force, fp[F_TAU], fp[F_SMAG])
        if ti.static(self.has_sponge):
            shape = [self._n(ip, a) for a in ti.static(range(self.dim))]
            sigma = bc.sponge_sigma(self.faces, shape, fp[F_SPONGE], nat)
            for i in ti.static(range(self.lattice.q)):
                out[i] -= sigma * (out[i] - ti.static(self.g_ambient[i]))
        return out

    @ti.func
    def _collide_store(self, f: ti.template(), ip: ti.template(), fp: ti.template(), p, ph: ti.template(), b,
                       r, g, drho, j, force: ti.template(), interior: ti.template()):
        """Collide the L cells of block b, row r, and store them: two-lattice, in parity 1 - p; in place,
        from STREAMED into the cells' own slots swapped, from SWAPPED pushed to slot i of x + c_i."""
        out = self._relax(ip, fp, g, drho, j, force, [self._lane_x(ip, b)] + r)
        idx = self._fidx(ip, b, r)
        if ti.static(not self.inplace):
            for i in ti.static(range(self.lattice.q)):
                f[1 - p, i, idx] = out[i]
        elif ti.static(ph == STREAMED):
            for i in ti.static(range(self.lattice.q)):
                f[p, self.opp[i], idx] = out[i]
        else:
            for i in ti.static(range(self.lattice.q)):
                ci = ti.static(self.cint[i])
                # rows on a face push into the ghosts beyond it (or wrap, periodic)
                loc = [r[a - 1] + ci[a] if ti.static(interior) else self._wrap(ip, r[a - 1] + ci[a], a, False)
                       for a in ti.static(range(1, self.dim))]
                dest, wraps = self._block(ip, b, ci[0])
                v = out[i]
                if ti.static(ci[0] != 0):
                    v = ti.select(wraps, self._rotate(v, -ci[0]), v)
                f[p, i, self._fidx(ip, dest, loc)] = v

    @ti.func
    def _pulled(self, f: ti.template(), wall: ti.template(), ip: ti.template(), p, ph: ti.template(), b, r,
                xfaces: ti.template(), interior: ti.template()):
        """Pre-collision populations (lane vectors) of the L cells of block b, row r (see _cell). Far-field
        x faces on an interior row (no other face to compete with) need no point mode: the populations
        entering the first lane of block 0 and the last of block nb - 1 are the ambient ones."""
        nb = ip[I_NB]
        pos = [b] + r
        g = [self._pull(f, wall, ip, p, ph, i, True, pos, interior) for i in ti.static(range(self.lattice.q))]
        if ti.static(interior and self.x_far):
            for i in ti.static(range(self.lattice.q)):
                cx = ti.static(self.lattice.c[i][0])
                if ti.static(cx == 1):
                    g[i][0] = ti.select(b == 0, ti.static(self.g_ambient[i]), g[i][0])
                elif ti.static(cx == -1):
                    g[i][self.L - 1] = ti.select(b == nb - 1, ti.static(self.g_ambient[i]), g[i][self.L - 1])
        if ti.static(xfaces):
            if b == 0:
                for i in ti.static(range(self.lattice.q)):
                    if ti.static(self.lattice.c[i][0] == 1):
                        g[i][0] = self._pull(f, wall, ip, p, ph, i, False, [0] + r, False)[0]
            if b == nb - 1:
                for i in ti.static(range(self.lattice.q)):
                    if ti.static(self.lattice.c[i][0] == -1):
                        g[i][self.L - 1] = self._pull(f, wall, ip, p, ph, i, False, [nb * self.L - 1] + r,
                                                      False)[0]
        return g

    @ti.func
    def _cell(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.template(),
              fp: ti.template(), p, ph: ti.template(), b, r, xfaces: ti.template(), interior: ti.template()):
        """Update the L cells of block b, row r (rest coordinates); interior: the row touches no y/z face.
        With xfaces, the first lane of block 0 and the last of block nb - 1 take the x faces' rules, cell by
        cell; without, x is treated as periodic (blocks that touch no x face)."""
        g = self._pulled(f, wall, ip, p, ph, b, r, xfaces, interior)
        drho, j = moments(self.lattice, g)
        if ti.static(self.has_body_force):
            self._collide_store(f, ip, fp, p, ph, b, r, g, drho, j, self._read_force(fl, ip, fp, b, r),
                                interior)
        else:  # rows away from the force box skip the Guo terms (a uniform branch per row)
            if self._in_force_rows(ip, r):
                self._collide_store(f, ip, fp, p, ph, b, r, g, drho, j, self._read_force(fl, ip, fp, b, r),
                                    interior)
            else:
                self._collide_store(f, ip, fp, p, ph, b, r, g, drho, j, [], interior)

    @ti.func
    def _row(self, u, lo: ti.template(), mz):
        """(y, z) of row u (< my * mz) of the box of rows [lo, n1 - lo) x [lo, n2 - lo), mz = its z size."""
        return lo + u // mz, lo + u % mz

    @ti.func
    def _shell_row(self, ip: ti.template(), u):
        """(y, z) of row u of the shell: the rows on the y faces (all z), then those on the z faces (3-D).
        A row on two faces of a 1-cell-wide axis comes twice (updated twice, with the same result)."""
        ny, nz = ip[I_N1], ip[I_N2]
        y, z = (u // nz) * (ny - 1), u % nz
        if ti.static(self.dim == 3):
            if u >= 2 * nz:
                y, z = 1 + (u - 2 * nz) // 2, ((u - 2 * nz) % 2) * (nz - 1)
        return y, z

    @ti.func
    def _shell_rows(self, ip: ti.template()):
        n = 2 * ip[I_N2]
        if ti.static(self.dim == 3):
            n += 2 * ti.max(ip[I_N1] - 2, 0)
        return n

    @ti.func
    def _update(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.template(),
                fp: ti.template(), p, ph: ti.template(), b, y, z, xfaces: ti.template(),
                interior: ti.template()):
        if ti.static(self.dim == 2):
            self._cell(f, fl, wall, ip, fp, p, ph, b, [y], xfaces, interior)
        else:
            self._cell(f, fl, wall, ip, fp, p, ph, b, [y, z], xfaces, interior)

    @ti.func
    def _line(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.template(),
              fp: ti.template(), p, ph: ti.template(), b, y, lo, hi, interior: ti.template()):
        """Update row (b, y) of a 3-D grid from z = lo to hi, serially: consecutive rows, index arithmetic
        without divisions."""
        iv, fv = self._local(ip, N_IPARAMS, ti.i32), self._local(fp, N_FPARAMS, ti.f32)
        for z in range(lo, hi):
            self._update(f, fl, wall, iv, fv, p, ph, b, y, z, False, interior)

    # The parallel loops are written in the kernels themselves: a loop inside a ti.func received its
    # scalar arguments through memory and ran a third slower.
    def _b0(self) -> int:
        """First block the interior loop updates: 1 when the x faces need point mode (neither periodic nor
        both far-field), else 0."""
        return int(self.faces[0].kind != "periodic" and not self.x_far)

    @ti.func
    def _inner_blocks(self, ip: ti.template()):
        """Blocks of the interior loop: those away from x faces that need point mode (_b0)."""
        return ti.max(ip[I_NB] - 2 * ti.static(self._b0()), 0)

    @ti.func
    def _tasks(self, ip: ti.template(), interior: ti.template()):
        """Iterations of the main loop over the whole grid (all faces periodic) or its interior (the blocks
        of _inner_blocks, the rows that touch no y/z face): serial lines along z (`_line`), or single rows
        (see serial_lines)."""
        blocks, n1, n2 = ip[I_NB], ip[I_N1], ip[I_N2]
        if ti.static(interior):
            blocks, n1 = self._inner_blocks(ip), ti.max(ip[I_N1] - 2, 0)
            if ti.static(self.dim == 3):
                n2 = ti.max(ip[I_N2] - 2, 0)
        res = blocks * n1 * n2
        if ti.static(self.serial):
            res = blocks * n1
        return res

    @ti.func
    def _task(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.template(),
              fp: ti.template(), p, ph: ti.template(), t, interior: ti.template()):
        """Iteration t of the main loop (see _tasks)."""
        lo = ti.static(1 if interior else 0)
        b0 = ti.static(self._b0() if interior else 0)
        n1, n2 = ip[I_N1] - 2 * lo, ip[I_N2] - 2 * lo
        if ti.static(self.serial):
            self._line(f, fl, wall, ip, fp, p, ph, b0 + t // n1, lo + t % n1, lo, lo + n2, interior)
        else:
            iv, fv = self._local(ip, N_IPARAMS, ti.i32), self._local(fp, N_FPARAMS, ti.f32)
            mz = n2 if ti.static(self.dim == 3) else 1
            y, z = self._row(t % (n1 * mz), lo, mz)
            self._update(f, fl, wall, iv, fv, p, ph, b0 + t // (n1 * mz), y, z, False, interior)

    @ti.func
    def _edge_blocks(self, ip: ti.template()):
        """Blocks 0 and nb - 1 when the x faces need point mode (_b0; each on every row), else none."""
        res = 0
        if ti.static(self._b0()):
            res = ti.min(ip[I_NB], 2)
        return res

    @ti.func
    def _boundary_tasks(self, ip: ti.template()):
        """Rows of the boundary loop: blocks 0 and nb - 1 on every row (non-periodic x), then the y/z face
        rows of the other blocks."""
        return self._edge_blocks(ip) * ip[I_N1] * ip[I_N2] + self._inner_blocks(ip) * self._shell_rows(ip)

    @ti.func
    def _boundary_task(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.template(),
                       fp: ti.template(), p, ph: ti.template(), t):
        """Row t of the boundary loop (see _boundary_tasks); x faces cell by cell on the outer lanes."""
        iv, fv = self._local(ip, N_IPARAMS, ti.i32), self._local(fp, N_FPARAMS, ti.f32)
        rows = iv[I_N1] * iv[I_N2]
        edge = self._edge_blocks(iv) * rows
        b, y, z = 0, 0, 0
        if t < edge:
            b = (t // rows) * (iv[I_NB] - 1)
            y, z = self._row(t % rows, 0, iv[I_N2])
        else:
            shell = self._shell_rows(iv)
            b = ti.static(self._b0()) + (t - edge) // shell
            y, z = self._shell_row(iv, (t - edge) % shell)
        self._update(f, fl, wall, iv, fv, p, ph, b, y, z, ti.static(self.faces[0].kind != "periodic"), False)

    @ti.kernel
    def sweep(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.types.ndarray(),
              fp: ti.types.ndarray(), p: ti.i32, ph: ti.template()):
        """One step of the whole grid from array p in phase ph (layout.py). With any non-periodic face, two
        loops: the interior (rows and blocks that touch no face: plain streaming, which LLVM vectorizes
        cleanly; the bulk of the work) and the boundary (every face test; x faces cell by cell on the outer
        lanes of blocks 0 and nb - 1). Fully periodic grids take one loop."""
        if ti.static(self.periodic):
            for t in range(self._tasks(ip, False)):
                self._task(f, fl, wall, ip, fp, p, ph, t, False)
        else:
            for t in range(self._tasks(ip, True)):
                self._task(f, fl, wall, ip, fp, p, ph, t, True)
            for t in range(self._boundary_tasks(ip)):
                self._boundary_task(f, fl, wall, ip, fp, p, ph, t)
