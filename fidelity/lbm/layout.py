"""Where a population lives: the lane layout of the populations and the in-place scheme's phases, as
Taichi functions of `Layout`, the base of every stepper (lattice units).

Lane layout: the populations are one ndarray of L-wide fp32 vectors indexed (parity, direction, j).
Lane l of block b holds x = l * nb + b (nb = nx / L), so one loop iteration updates L cells along x with
vector instructions and the periodic wrap in x is a lane rotation; j = (b * ny' + y') * nz' + z' (3-D) or
b * ny' + y' (2-D), where a non-periodic y/z axis has a ghost cell on each side (ny' = ny + 2, y' = y + 1).

Populations are stored shifted (g = f - w_i) and post-collision. Two streaming schemes share the pull and
the boundary rules (streaming.py); `_post_loc` and `_own_post` locate a post-collision population in
either:

- two-lattice: parity p holds post_k(x) in slot k of x; a step pulls from parity p, collides and writes
  parity 1 - p (its stores first read their cache lines: 1.5x the traffic of the in-place scheme).
- in place (AA pattern, one array): in the SWAPPED phase post_k(x) sits in slot opp(k) of x; a step from
  it pulls from the neighbours and pushes post_i(x) to slot i of x + c_i, giving the STREAMED phase, where
  slot k of x holds post_k(x - c_k) (populations pushed out through a wall wait in its ghost cells). A
  step from STREAMED reads and writes only the cell's own slots (and the ghosts, for the wall rules) and
  gives SWAPPED again. Each cell reads and writes the same memory locations, so the in-place update is
  race-free; it needs x faces periodic or far-field (x has no ghosts: pushes out through an x face wrap
  into slots the far-field rule ignores) and no outflow face (its rule reads all of the cell's own
  populations, which STREAMED keeps in the neighbours' slots). `supports_inplace` says when.
"""

import numpy as np
import taichi as ti

from fidelity.lbm import storage

# integer parameters: nb, n1, n2, then six corners of 3 entries: the moments box (box_moments) lo, hi, the
# force box (sweep: rows that read the force; gather_force: the box copied) lo, hi, and the box gathered
# before it (gather_force: zeroed first) lo, hi
I_NB, I_N1, I_N2, I_LO, I_HI, I_FLO, I_FHI, I_GLO, I_GHI, N_IPARAMS = 0, 1, 2, 3, 6, 9, 12, 15, 18, 21
# float parameters: tau, Smagorinsky coefficient 18 sqrt(2) C^2, sponge strength, body force (3)
F_TAU, F_SMAG, F_SPONGE, F_BODY, N_FPARAMS = 0, 1, 2, 3, 6
# storage phases of the in-place scheme (module doc); the two-lattice scheme always passes STREAMED
STREAMED, SWAPPED = 0, 1


class Layout:
    """Addressing of the lane layout and the storage phases for one lattice, lane count, set of faces and
    streaming scheme (compile-time constants: `cint`, `opp`, `ghosts`; run-time sizes in `ip`)."""

    def __init__(self, lattice, lanes: int, faces: list, inplace: bool):
        self.inplace = inplace  # the solver checked supports_inplace
        self.lattice = lattice
        self.opp = [int(o) for o in lattice.opposite]
        self.dim = lattice.dim
        self.L = lanes
        self.lane_ids = list(range(lanes))
        self.cint = lattice.c.tolist()  # velocities as Python ints, for compile-time use
        # the same as tables, for directions known only at run time (post_at, store_at)
        self.c_table = ti.field(ti.i32, (lattice.q, lattice.dim))
        self.c_table.from_numpy(lattice.c.astype(np.int32))
        self.opp_table = ti.field(ti.i32, lattice.q)
        self.opp_table.from_numpy(lattice.opposite.astype(np.int32))
        self.faces = faces
        self.ghosts = storage.ghost_layers(faces, lattice.dim)

    @ti.func
    def _n(self, ip: ti.template(), a: ti.template()):
        """Size of axis a (a = 0: nx = nb * L)."""
        res = 0
        if ti.static(a == 0):
            res = ip[I_NB] * self.L
        else:
            res = ip[I_NB + a]
        return res

    @ti.func
    def _idx(self, ip: ti.template(), b, r):
        """Index of block b, row r (rest coordinates) in the force array."""
        j = b * ip[I_N1] + r[0]
        if ti.static(self.dim == 3):
            j = j * ip[I_N2] + r[1]
        return j

    @ti.func
    def _fidx(self, ip: ti.template(), b, r):
        """Index of block b, row r in the populations: rest coordinates along a non-periodic axis run from
        -1 to n (the ghosts), along a periodic one from 0 to n - 1."""
        g = ti.static(self.ghosts)
        j = b * (ip[I_N1] + 2 * g[1]) + r[0] + g[1]
        if ti.static(self.dim == 3):
            j = j * (ip[I_N2] + 2 * g[2]) + r[1] + g[2]
        return j

    @ti.func
    def _wrap(self, ip: ti.template(), s, a: ti.template(), always: ti.template()):
        """Coordinate s (within one cell of the axis) wrapped onto axis a when it is periodic, or
        `always` (x in point mode: x has no ghosts, a push out through an x face wraps in the lanes)."""
        res = s
        if ti.static(always or self.faces[2 * a].kind == "periodic"):
            n = self._n(ip, a)
            res = ti.select(s < 0, s + n, ti.select(s >= n, s - n, s))
        return res

    @ti.func
    def _lane_x(self, ip: ti.template(), b):
        return ti.Vector(self.lane_ids, dt=ti.i32) * ip[I_NB] + b

    @ti.func
    def _zero(self, vec: ti.template()):
        return ti.Vector([0.0] * (self.L if ti.static(vec) else 1), dt=ti.f32)

    @ti.func
    def _shift(self, ip: ti.template(), pos, a: ti.template(), c: ti.template(), wrap: ti.template()):
        """Coordinate pos[a] - c, wrapped when axis a is periodic (and `wrap`: rows away from the faces
        never need it)."""
        s = pos[a] - c
        if ti.static(c != 0 and wrap):
            s = self._wrap(ip, s, a, False)
        return s

    @ti.func
    def _outside(self, ip: ti.template(), pos, cd: ti.template()):
        """True when the source of a population entering through face cd lies beyond it."""
        res = pos[cd.axis] == 0
        if ti.static(cd.face % 2 == 1):
            res = pos[cd.axis] == self._n(ip, cd.axis) - 1
        return res

    @ti.func
    def _lane_pos(self, ip: ti.template(), vec: ti.template(), pos, lane: ti.template()):
        """Natural (scalar) coordinates of lane `lane` of the cell(s) pos."""
        if ti.static(vec):
            return [pos[0] + lane * ip[I_NB]] + [pos[a] for a in ti.static(range(1, self.dim))]
        else:
            return [pos[a] for a in ti.static(range(self.dim))]

    @ti.func
    def _rotate(self, v, shift: ti.template()):
        """Lane l of the result is lane (l + shift) mod L of v."""
        return ti.Vector([v[(lane + shift) % self.L] for lane in ti.static(range(self.L))])

    @ti.func
    def _block(self, ip: ti.template(), b, d: ti.template()):
        """(block holding x + d for the cells of block b, whether that crosses the wrap: then the lanes
        shift by one, lane l of the cells meeting lane l + d of the block), d = -1, 0 or 1."""
        nb = ip[I_NB]
        res, wraps = b, False
        if ti.static(d == 1):
            res, wraps = ti.select(b < nb - 1, b + 1, 0), b == nb - 1
        elif ti.static(d == -1):
            res, wraps = ti.select(b > 0, b - 1, nb - 1), b == 0
        return res, wraps

    @ti.func
    def _read(self, f: ti.template(), ip: ti.template(), p, k, vec: ti.template(), cx: ti.template(), src):
        """Stored slot k of array p at location `src`: natural coordinates in point mode; in lane mode
        src[0] is the current block and the x shift -cx is applied as a block shift (lane rotation at the
        wrap). Rest coordinates may be -1 or n (the ghosts)."""
        r = [src[a] for a in ti.static(range(1, self.dim))]
        res = self._zero(vec)
        if ti.static(not vec):
            nb, xs = ip[I_NB], src[0]
            res = ti.Vector([f[p, k, self._fidx(ip, xs % nb, r)][xs // nb]])
        else:
            b, wraps = self._block(ip, src[0], -cx)
            res = f[p, k, self._fidx(ip, b, r)]
            if ti.static(cx != 0):
                res = ti.select(wraps, self._rotate(res, -cx), res)
        return res

    def _slot(self, ph, k: int) -> int:
        """Slot holding post_k at its own cell: opp(k) in the SWAPPED phase, else k (compile time)."""
        return self.opp[k] if self.inplace and ph == SWAPPED else k

    def _post_cx(self, ph, k: int) -> int:
        """x shift at which `_read` finds post_k of a cell (compile time): -c_kx in the STREAMED phase."""
        return -self.cint[k][0] if self.inplace and ph == STREAMED else 0

    @ti.func
    def _post_coord(self, ip: ti.template(), s, a: ti.template(), c: ti.template(), vec: ti.template()):
        """Coordinate s + c along axis a, wrapped where the layout wraps (lane mode: x is left to the block
        shift of `_read`)."""
        res = s
        if ti.static(c != 0 and not (vec and a == 0)):
            res = self._wrap(ip, s + c, a, a == 0)
        return res

    @ti.func
    def _post_loc(self, ip: ti.template(), ph: ti.template(), k: ti.template(), vec: ti.template(), pos):
        """Where post_k of the cell(s) pos is stored, in slot _slot(ph, k): pos itself, or pos + c_k in the
        STREAMED phase (a neighbour, or the ghost beyond a wall it was pushed through; lane mode: the x
        part is the block shift _post_cx)."""
        ck = ti.static(self.cint[k] if self.inplace and ph == STREAMED else [0] * self.dim)
        return [self._post_coord(ip, pos[a], a, ck[a], vec) for a in ti.static(range(self.dim))]

    @ti.func
    def _own_post(self, f: ti.template(), ip: ti.template(), p, ph: ti.template(), k: ti.template(),
                  vec: ti.template(), pos):
        """Post-collision population k of the cell(s) pos themselves (for the wall rules)."""
        return self._read(f, ip, p, ti.static(self._slot(ph, k)), vec, ti.static(self._post_cx(ph, k)),
                          self._post_loc(ip, ph, k, vec, pos))

    @ti.func
    def _post_dyn(self, ip: ti.template(), ph: ti.template(), k, pos):
        """(slot, location) of post_k of the cell at natural coordinates pos for a direction k known only
        at run time (point mode): `_slot` and `_post_loc` with k read from the velocity tables."""
        slot = k
        loc = ti.Vector([pos[a] for a in ti.static(range(self.dim))], dt=ti.i32)
        if ti.static(self.inplace and ph == SWAPPED):
            slot = self.opp_table[k]
        if ti.static(self.inplace and ph == STREAMED):
            for a in ti.static(range(self.dim)):
                loc[a] = self._wrap(ip, pos[a] + self.c_table[k, a], a, a == 0)
        return slot, loc

    @ti.func
    def post_at(self, f: ti.template(), ip: ti.template(), p, ph: ti.template(), k, pos):
        """Post-collision population k (run-time index) of the cell pos (natural coordinates, point mode)."""
        slot, loc = self._post_dyn(ip, ph, k, pos)
        nb, xs = ip[I_NB], loc[0]
        return f[p, slot, self._fidx(ip, xs % nb, [loc[a] for a in ti.static(range(1, self.dim))])][xs // nb]

    @ti.func
    def store_at(self, f: ti.template(), ip: ti.template(), p, ph: ti.template(), k, pos, v):
        """Overwrite post_k (run-time index) of the cell pos with the scalar v (see post_at)."""
        slot, loc = self._post_dyn(ip, ph, k, pos)
        nb, xs = ip[I_NB], loc[0]
        f[p, slot, self._fidx(ip, xs % nb, [loc[a] for a in ti.static(range(1, self.dim))])][xs // nb] = v

    @ti.func
    def _local(self, params: ti.template(), n: ti.template(), dtype: ti.template()):
        """The first n parameters as a local vector, kept in registers (loads from the parameter array
        would be repeated after every population store, which the compiler cannot prove apart)."""
        return ti.Vector([params[k] for k in ti.static(range(n))], dt=dtype)

    @ti.func
    def _rest(self, y, z):
        """Rest coordinates of row (y, z): [y] in 2-D."""
        return [y] if ti.static(self.dim == 2) else [y, z]

    @ti.func
    def _write(self, f: ti.template(), ip: ti.template(), p, k: ti.template(), pos, v):
        """Store the scalar v in slot k of array p at natural coordinates pos (rest ones may be ghosts)."""
        nb, xs = ip[I_NB], pos[0]
        f[p, k, self._fidx(ip, xs % nb, [pos[a] for a in ti.static(range(1, self.dim))])][xs // nb] = v
