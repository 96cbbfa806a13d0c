"""The compiled LBM sweep on the lane layout, shared by every solver with the same static configuration.

A `Stepper` holds only what must be known at compile time (velocity set, lane count, collision operator,
boundary kinds, sponge widths, ambient state); grid sizes, boxes, tau, the Smagorinsky constant and the
body force arrive at run time in two small parameter arrays. The state is in Taichi fields passed as
template arguments (Taichi 1.7 scalarizes vector ndarrays, a factor ~5 in speed); storage.py pools them
so that solvers of one configuration reuse the compiled kernels. Lattice units throughout.

Lane layout: the populations are one ndarray of L-wide fp32 vectors indexed (parity, direction, j).
Lane l of block b holds x = l * nb + b (nb = nx / L), so one loop iteration updates L cells along x with
vector instructions and the periodic wrap in x is a lane rotation; j = (b * ny' + y') * nz' + z' (3-D) or
b * ny' + y' (2-D), where a non-periodic y/z axis has a ghost cell on each side (ny' = ny + 2, y' = y + 1).
The sweep is two parallel loops: one over the cells that touch no face, one over the rest (one loop for a
fully periodic grid); large 3-D grids on the CPU run z serially inside (`serial_lines`).
Populations are stored shifted (g = f - w_i) and post-collision. Two streaming schemes share the pull and
the boundary rules of boundary.py; `_stream_slip` and `_own_post` locate a post-collision population in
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

Faces normal to y/z are handled for whole vectors; the x faces touch only the first lane of block 0 and the
last lane of block nb - 1, which are recomputed cell by cell ("point mode") with the same rules. Far-field
x faces, whose rule is a constant, are set by a lane mask instead on the rows that touch no other face, so
blocks 0 and nb - 1 of those rows run in the interior loop (the env's window sweep: 7-11 % faster).
"""

import math

import numpy as np
import taichi as ti

from fidelity.lbm import boundary as bc
from fidelity.lbm import runtime, storage
from fidelity.lbm.collision import collide, hermite2, stress
from fidelity.lbm.lattice import dot_c, equilibrium, moments, velocity

# integer parameters: nb, n1, n2, then six corners of 3 entries: the moments box (box_moments) lo, hi, the
# force box (sweep: rows that read the force; gather_force: the box copied) lo, hi, and the box gathered
# before it (gather_force: zeroed first) lo, hi
I_NB, I_N1, I_N2, I_LO, I_HI, I_FLO, I_FHI, I_GLO, I_GHI, N_IPARAMS = 0, 1, 2, 3, 6, 9, 12, 15, 18, 21
# float parameters: tau, Smagorinsky coefficient 18 sqrt(2) C^2, sponge strength, body force (3)
F_TAU, F_SMAG, F_SPONGE, F_BODY, N_FPARAMS = 0, 1, 2, 3, 6
# storage phases of the in-place scheme (module doc); the two-lattice scheme always passes STREAMED
STREAMED, SWAPPED = 0, 1


def smagorinsky_coefficient(c: float) -> float:
    """The factor 18 sqrt(2) C^2 of the closed-form LES relaxation time."""
    return 18.0 * math.sqrt(2.0) * c * c


def supports_inplace(faces: list) -> bool:
    """True when the in-place (AA) scheme can stream with these faces: x faces periodic or far-field, no
    outflow face (module doc)."""
    return faces[0].kind in ("periodic", "far_field") and all(f.kind != "outflow" for f in faces)


SERIAL_MIN_LINES = 1024


def serial_lines(shape: tuple, lanes: int) -> bool:
    """Loop structure for a grid: serial lines along z (one parallel task per (block, y) row) for 3-D
    grids of at least SERIAL_MIN_LINES rows on the CPU, else one flat parallel loop over (block, row).
    Measured on the 2-core VM, alternating both in one process (BGK): 128x96x32 (1,536 rows) 167-241
    MLUPS serial against 125-166 flat; 64x56x24 (448 rows) 84-120 against 101-149; D2Q9 512x256 125-161
    against 181-200."""
    return runtime.is_cpu() and len(shape) == 3 and (shape[0] // lanes) * shape[1] >= SERIAL_MIN_LINES


# Boxes narrower than the grid (IB moments, force copy and clear) are walked cell by cell, one parallel
# task per (x, y) line and z serial inside: an ndrange over a box with run-time bounds divides at every cell
# (0.45 against 0.08 ms to write a 27^3 box), and lane mode would compute every block of the box's rows.
@ti.func
def box_lines(box: ti.template(), lo: ti.template(), hi: ti.template()):
    """Parallel tasks over the box [box[lo:lo + dim], box[hi:hi + dim]): its (x, y) lines (2-D: cells)."""
    return ti.max(box[hi] - box[lo], 0) * ti.max(box[hi + 1] - box[lo + 1], 0)


@ti.func
def box_line(box: ti.template(), lo: ti.template(), hi: ti.template(), dim: ti.template(), t):
    """x, y of task t of box_lines and the z range it covers (2-D: one pass)."""
    my = box[hi + 1] - box[lo + 1]
    z0, z1 = 0, 1
    if ti.static(dim == 3):
        z0, z1 = box[lo + 2], box[hi + 2]
    return box[lo] + t // my, box[lo + 1] + t % my, z0, z1


# Hollow boxes (grid refinement: a level's interface shell, a coarse grid's cells under a finer one), as an
# int32 parameter array of N_BPARAMS: the box [B_LO, B_HI) minus the inner box [B_ILO, B_IHI) (empty inner
# box: the whole box), in box coordinates X; the cells visited are pos = B_OFF + B_STRIDE X (a stride of 2
# walks a fine grid's nodes that coincide with coarse ones). Walked as box_lines, z serial.
B_LO, B_HI, B_ILO, B_IHI, B_OFF, B_STRIDE, N_BPARAMS = 0, 3, 6, 9, 12, 15, 16


def hollow_box(lo, hi, inner_lo=None, inner_hi=None, offset=None, stride: int = 1):
    """The parameter array of a hollow box (see B_LO): corners as sequences of dim ints (missing z: 0)."""
    out = np.zeros(N_BPARAMS, np.int32)
    for slot, v in ((B_LO, lo), (B_HI, hi), (B_ILO, inner_lo), (B_IHI, inner_hi), (B_OFF, offset)):
        if v is not None:
            v = np.asarray(v, dtype=np.int64).reshape(-1)
            out[slot: slot + v.size] = v
    out[B_STRIDE] = stride
    return out


@ti.func
def hollow_segments(box: ti.template(), dim: ti.template(), x, y):
    """z ranges [z0, z1) and [z2, z3) of line (x, y) of a hollow box that lie outside its inner box
    (2-D: the cell itself, [0, 1), or nothing)."""
    inside = box[B_ILO] <= x and x < box[B_IHI] and box[B_ILO + 1] <= y and y < box[B_IHI + 1]
    z0, z1, z2, z3 = 0, 1, 1, 1
    if ti.static(dim == 3):
        z0, z3 = box[B_LO + 2], box[B_HI + 2]
        z1, z2 = z3, z3
        if inside:
            z1 = ti.max(ti.min(box[B_ILO + 2], z3), z0)
            z2 = ti.min(ti.max(box[B_IHI + 2], z1), z3)
    elif inside:
        z1 = 0
    return z0, z1, z2, z3


@ti.func
def hollow_line(box: ti.template(), dim: ti.template(), t):
    """Task t of box_lines(box, B_LO, B_HI) of a hollow box: its line (x, y), the z segments of
    hollow_segments and the number of cells of the line outside the inner box."""
    x, y, _, _ = box_line(box, B_LO, B_HI, dim, t)
    z0, z1, z2, z3 = hollow_segments(box, dim, x, y)
    return x, y, z0, z1, z2, z1 - z0 + z3 - z2


@ti.func
def hollow_cell(box: ti.template(), dim: ti.template(), x, y, z0, z1, z2, s):
    """Cell pos = B_OFF + B_STRIDE X (list of dim) of the s-th z of line (x, y) (hollow_segments)."""
    z = ti.select(s < z1 - z0, z0 + s, z2 + s - (z1 - z0))
    X = [x, y, z]
    return [box[B_OFF + a] + box[B_STRIDE] * X[a] for a in ti.static(range(dim))]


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
class Stepper:
    """Compiled kernels for one static configuration (see module doc)."""

    def __init__(self, lattice, lanes, collision, les, faces, ambient_rho, ambient_u, body_force, inplace,
                 serial):
        self.inplace = inplace  # the solver checked supports_inplace
        lat = self.lattice = lattice
        self.opp = [int(o) for o in lattice.opposite]
        self.dim = dim = lat.dim
        self.L = lanes
        self.lane_ids = list(range(lanes))
        self.cint = lattice.c.tolist()  # velocities as Python ints, for compile-time use
        # the same as tables, for directions known only at run time (post_at, store_at)
        self.c_table = ti.field(ti.i32, (lat.q, lat.dim))
        self.c_table.from_numpy(lat.c.astype(np.int32))
        self.opp_table = ti.field(ti.i32, lat.q)
        self.opp_table.from_numpy(lat.opposite.astype(np.int32))
        self.collision = collision
        self.les = les
        self.faces = faces
        self.has_body_force = body_force
        self.has_sponge = any(f.sponge > 0 for f in faces)
        self.periodic = all(f.kind == "periodic" for f in faces)
        self.x_far = faces[0].kind == faces[1].kind == "far_field"  # x faces by lane masks (_pulled)
        amb = lat.equilibrium(ambient_rho, list(ambient_u[:dim]))
        self.g_ambient = [float(v) for v in amb - lat.w]
        self.tang = [[a for a in range(dim) if a != k // 2] for k in range(2 * dim)]
        self.ghosts = storage.ghost_layers(faces, dim)
        self.serial = serial  # loop structure (_tasks, serial_lines)
        # static boundary tables per (direction, lane mode): candidate faces, free-slip ones, mirror subsets
        self.cands, self.slip, self.mirrors = {}, {}, {}
        for i in range(lat.q):
            for vec in (True, False):
                cands = bc.candidates(lat, faces, i, range(1, dim) if vec else range(dim))
                slip = [k for k, cd in enumerate(cands) if cd.kind == "free_slip"]
                self.cands[i, vec], self.slip[i, vec] = cands, slip
                self.mirrors[i, vec] = [(sub, bc.mirrored(lat, i, [cands[k].axis for k in sub]))
                                        for sub in bc.subsets(slip)]

    # ------------------------------------------------------------------------- geometry helpers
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

    # ------------------------------------------------------------------------- streaming with boundaries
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
    def _pull(self, f: ti.template(), wall: ti.template(), ip: ti.template(), p, ph: ti.template(),
              i: ti.template(), vec: ti.template(), pos, interior: ti.template()):
        """Pre-collision population i of the cell(s) at pos, streamed with the boundary rules, from array p
        in phase ph. vec: lane mode (pos[0] is the block; x faces are handled by the caller) or point mode
        (natural). interior: the row touches no y/z face (lane mode; point mode: the cell touches no face):
        plain streaming, no face tests."""
        cands = ti.static([] if interior else self.cands[i, vec])
        res = self._zero(vec)
        if ti.static(len(cands) == 0):
            res = self._stream_slip(f, ip, p, ph, i, vec, pos, [], interior)
        else:
            outs = [self._outside(ip, pos, cd) for cd in ti.static(cands)]
            code = 0
            for k in ti.static(range(len(cands) - 1, -1, -1)):
                if ti.static(cands[k].kind != "free_slip"):
                    code = ti.select(outs[k], k + 1, code)
            if code == 0:
                res = self._stream_slip(f, ip, p, ph, i, vec, pos, outs, False)
            for k in ti.static(range(len(cands))):
                if ti.static(cands[k].kind != "free_slip"):
                    if code == k + 1:
                        res = self._rule(f, wall, ip, p, ph, i, vec, pos, cands[k])
        return res

    @ti.func
    def _stream_slip(self, f: ti.template(), ip: ti.template(), p, ph: ti.template(), i: ti.template(),
                     vec: ti.template(), pos, outs, interior: ti.template()):
        """post_i(pos - c_i), with specular reflection on the free-slip faces the source lies beyond (none
        for an interior row): post_m of the source clamped to pos along the reflected axes, m = i with those
        components negated."""
        cands = ti.static(self.cands[i, vec])
        slip = ti.static([] if interior else self.slip[i, vec])
        mirrors = ti.static([] if interior else self.mirrors[i, vec])
        slot = ti.cast(ti.static(self._slot(ph, i)), ti.i32)
        for m in ti.static(range(len(mirrors))):
            sub, mirror = ti.static(mirrors[m])
            hit = True
            for k in ti.static(slip):
                if ti.static(k in sub):
                    hit = hit and outs[k]
                else:
                    hit = hit and not outs[k]
            slot = ti.select(hit, ti.static(self._slot(ph, mirror)), slot)
        ci = ti.static(self.cint[i])
        res = self._zero(vec)
        if ti.static(self.inplace and ph == STREAMED):
            # post_k(x - c_k) is slot k of x itself; a reflected population waits in the ghost beyond
            # the face (x - c_i along the reflected axes), where its push put it
            loc = [pos[a] for a in ti.static(range(self.dim))]
            for k in ti.static(slip):
                a = ti.static(cands[k].axis)
                loc[a] = ti.select(outs[k], pos[a] - ci[a], pos[a])
            res = self._read(f, ip, p, slot, vec, 0, loc)
        else:
            src = [pos[0]] + [self._shift(ip, pos, a, ci[a], not interior)
                              for a in ti.static(range(1, self.dim))]
            if ti.static(not vec):
                src[0] = self._shift(ip, pos, 0, ci[0], True)
            for k in ti.static(slip):
                a = ti.static(cands[k].axis)
                src[a] = ti.select(outs[k], pos[a], src[a])
            res = self._read(f, ip, p, slot, vec, ci[0], src)
        return res

    @ti.func
    def _rule(self, f: ti.template(), wall: ti.template(), ip: ti.template(), p, ph: ti.template(),
              i: ti.template(), vec: ti.template(), pos, cd: ti.template()):
        """Population i entering through the non-periodic, non-free-slip face cd."""
        wi = ti.static(float(self.lattice.w[i]))
        opp = ti.static(self.opp[i])
        res = self._zero(vec)
        if ti.static(cd.kind == "far_field"):
            res = self._zero(vec) + ti.static(self.g_ambient[i])
        elif ti.static(cd.kind in ("bounce_back", "velocity_inlet")):
            res = self._own_post(f, ip, p, ph, opp, vec, pos)
            if ti.static(cd.spec.moving):
                uw = self._wall_velocity(wall, ip, vec, pos, cd)
                res += ti.static(6.0 * wi) * dot_c(self.lattice, i, uw)
        else:  # outflow (two-lattice only): anti-bounce-back at rho_out, velocity of the boundary cell
            own = [self._own_post(f, ip, p, ph, k, vec, pos) for k in ti.static(range(self.lattice.q))]
            drho, j = moments(self.lattice, own)
            u = [j[a] / (1.0 + drho) for a in ti.static(range(self.lattice.dim))]
            uu = u[0] * u[0]
            for a in ti.static(range(1, self.lattice.dim)):
                uu += u[a] * u[a]
            cu = dot_c(self.lattice, i, u)
            rho_out = ti.static(float(cd.spec.rho))
            res = -own[opp] - ti.static(2.0 * wi) + ti.static(2.0 * wi * rho_out) * (1.0 + 4.5 * cu * cu
                                                                                     - 1.5 * uu)
        return res

    @ti.func
    def _wall_velocity(self, wall: ti.template(), ip: ti.template(), vec: ti.template(), pos,
                       cd: ti.template()):
        """Wall velocity components (list of dim) of face cd at the cell(s) pos."""
        tang = ti.static(self.tang[cd.face])
        comps = [self._zero(vec) for _ in ti.static(range(self.dim))]
        for lane in ti.static(range(self.L if vec else 1)):
            nat = self._lane_pos(ip, vec, pos, lane)
            w = ti.Vector([0.0] * self.dim)
            if ti.static(self.dim == 2):
                w = wall[cd.face, nat[tang[0]]]
            else:
                w = wall[cd.face, nat[tang[0]], nat[tang[1]]]
            for a in ti.static(range(self.dim)):
                comps[a][lane] = w[a]
        return comps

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
    def _local(self, params: ti.template(), n: ti.template(), dtype: ti.template()):
        """The first n parameters as a local vector, kept in registers (loads from the parameter array
        would be repeated after every population store, which the compiler cannot prove apart)."""
        return ti.Vector([params[k] for k in ti.static(range(n))], dt=dtype)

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
        """One step of the whole grid from array p in phase ph (module doc). With any non-periodic face, two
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

    # ------------------------------------------------------------------------- boxes (IB moments, force)
    @ti.func
    def _rest(self, y, z):
        """Rest coordinates of row (y, z): [y] in 2-D."""
        return [y] if ti.static(self.dim == 2) else [y, z]

    @ti.kernel
    def box_moments(self, f: ti.template(), wall: ti.template(), rho_out: ti.template(),
                    vel_out: ti.template(), ip: ti.types.ndarray(), p: ti.i32, ph: ti.template(),
                    off_faces: ti.template()):
        """rho and u = sum c f / rho (without force) of the populations the next step collides, in the box
        [lo, hi) of ip, written to the natural fields rho_out/vel_out (only the box's cells); off_faces:
        the box keeps a cell from every face (no face tests)."""
        for t in range(box_lines(ip, I_LO, I_HI)):
            iv = self._local(ip, N_IPARAMS, ti.i32)
            x, y, z0, z1 = box_line(iv, I_LO, I_HI, self.dim, t)
            for z in range(z0, z1):
                pos = [x] + self._rest(y, z)
                g = [self._pull(f, wall, iv, p, ph, i, False, pos, off_faces)[0]
                     for i in ti.static(range(self.lattice.q))]
                drho, j = moments(self.lattice, g)
                u = velocity(j, drho)
                cell = ti.Vector(pos)
                rho_out[cell] = 1.0 + drho
                vel_out[cell] = ti.Vector([u[a] for a in ti.static(range(self.dim))])

    @ti.kernel
    def gather_force(self, force: ti.template(), fl: ti.template(), ip: ti.types.ndarray()):
        """Lane-layout force array fl: zero in the box last gathered (I_GLO, I_GHI), then the natural field
        `force` copied in the force box (I_FLO, I_FHI)."""
        for part in ti.static(range(2)):
            lo, hi = ti.static((I_GLO, I_GHI) if part == 0 else (I_FLO, I_FHI))
            for t in range(box_lines(ip, lo, hi)):
                iv = self._local(ip, N_IPARAMS, ti.i32)
                x, y, z0, z1 = box_line(iv, lo, hi, self.dim, t)
                b, lane = x % iv[I_NB], x // iv[I_NB]
                for z in range(z0, z1):
                    r = self._rest(y, z)
                    v = ti.Vector.zero(ti.f32, self.dim)
                    if ti.static(part == 1):
                        v = force[ti.Vector([x] + r)]
                    idx = self._idx(iv, b, r)
                    for a in ti.static(range(self.dim)):
                        fl[a, idx][lane] = v[a]

    @ti.func
    def _write(self, f: ti.template(), ip: ti.template(), p, k: ti.template(), pos, v):
        """Store the scalar v in slot k of array p at natural coordinates pos (rest ones may be ghosts)."""
        nb, xs = ip[I_NB], pos[0]
        f[p, k, self._fidx(ip, xs % nb, [pos[a] for a in ti.static(range(1, self.dim))])][xs // nb] = v

    @ti.kernel
    def read_state(self, f: ti.template(), wall: ti.template(), out: ti.template(), ip: ti.types.ndarray(),
                   box: ti.types.ndarray(), p: ti.i32, ph: ti.template(), slot: ti.i32,
                   off_faces: ti.template()):
        """out[slot, pos] = (drho, u, Pi) of the populations the next step collides (streamed with the
        boundary rules, without force: u = sum c f / rho, Pi = collision.stress) at the cells pos of the
        hollow box `box` (B_LO); off_faces as box_moments."""
        for t in range(box_lines(box, B_LO, B_HI)):
            iv, bv = self._local(ip, N_IPARAMS, ti.i32), self._local(box, N_BPARAMS, ti.i32)
            x, y, z0, z1, z2, n = hollow_line(bv, self.dim, t)
            for s in range(n):
                pos = hollow_cell(bv, self.dim, x, y, z0, z1, z2, s)
                g = [self._pull(f, wall, iv, p, ph, i, False, pos, off_faces)[0]
                     for i in ti.static(range(self.lattice.q))]
                drho, j = moments(self.lattice, g)
                u = velocity(j, drho)
                pi = stress(self.lattice, g, drho, u)
                out[ti.Vector([slot] + pos)] = ti.Vector([drho] + u + pi)

    @ti.kernel
    def write_state(self, f: ti.template(), src: ti.template(), ip: ti.types.ndarray(),
                    fp: ti.types.ndarray(), box: ti.types.ndarray(), p: ti.i32, ph: ti.template(),
                    slot: ti.i32):
        """Overwrite the stored populations of the cells pos of the hollow box `box` (B_LO) with those the
        sweep would store for a cell whose pre-collision state is src[slot, pos] = (drho, u, Pi): the
        regularized populations g = g_eq + 4.5 w H:Pi, collided (no force) and stored in phase ph."""
        for t in range(box_lines(box, B_LO, B_HI)):
            iv, bv = self._local(ip, N_IPARAMS, ti.i32), self._local(box, N_BPARAMS, ti.i32)
            fv = self._local(fp, N_FPARAMS, ti.f32)
            x, y, z0, z1, z2, n = hollow_line(bv, self.dim, t)
            for s in range(n):
                pos = hollow_cell(bv, self.dim, x, y, z0, z1, z2, s)
                m = src[ti.Vector([slot] + pos)]
                out = self._rebuilt(iv, fv, [m[k] for k in ti.static(range(m.n))], pos)
                for k in ti.static(range(self.lattice.q)):
                    self._write(f, iv, p, ti.static(self._slot(ph, k)), self._post_loc(iv, ph, k, False, pos),
                                out[k])

    @ti.kernel
    def write_state_faces(self, f: ti.template(), src: ti.template(), ip: ti.types.ndarray(),
                          fp: ti.types.ndarray(), p: ti.i32, ph: ti.template(), slot: ti.i32, x_end: ti.i32):
        """write_state on every cell of the grid's y and z faces with x < x_end (the others keep their
        populations), row by row in lane mode: the L cells of a row of block b at once, as the sweep's
        boundary loop walks them (_shell_row)."""
        for t in range(ip[I_NB] * self._shell_rows(ip)):
            iv, fv = self._local(ip, N_IPARAMS, ti.i32), self._local(fp, N_FPARAMS, ti.f32)
            shell = self._shell_rows(iv)
            b = t // shell
            y, z = self._shell_row(iv, t % shell)
            r = [y, z] if ti.static(self.dim == 3) else [y]
            xs = self._lane_x(iv, b)
            cells = [src[ti.Vector([slot, xs[lane]] + r)] for lane in ti.static(self.lane_ids)]
            m = [ti.Vector([cells[lane][k] for lane in ti.static(self.lane_ids)])
                 for k in ti.static(range(cells[0].n))]
            out = self._rebuilt(iv, fv, m, [xs] + r)
            keep = xs >= x_end
            masked = keep.any()  # only rows of the last blocks hold cells to keep
            for k in ti.static(range(self.lattice.q)):
                cx = ti.static(self._post_cx(ph, k))
                loc = self._post_loc(iv, ph, k, True, [b] + r)
                dest, wraps = self._block(iv, b, -cx)
                v, kept = out[k], keep
                if ti.static(cx != 0):  # the inverse of _read's lane rotation at the wrap
                    v = ti.select(wraps, self._rotate(v, cx), v)
                    kept = ti.select(wraps, self._rotate(keep, cx), keep)
                idx = self._fidx(iv, dest, [loc[a] for a in ti.static(range(1, self.dim))])
                slot_k = ti.static(self._slot(ph, k))
                if masked:
                    v = ti.select(kept, f[p, slot_k, idx], v)
                f[p, slot_k, idx] = v

    @ti.func
    def _rebuilt(self, ip: ti.template(), fp: ti.template(), m, nat):
        """Post-collision populations (no force) of the cell(s) at natural coordinates nat whose
        pre-collision state is m = [drho, u, Pi] (entries scalars or lane vectors): the regularized
        populations g = g_eq + 4.5 w H:Pi, collided."""
        drho = m[0]
        u = [m[1 + a] for a in ti.static(range(self.dim))]
        pi = [m[1 + self.dim + k] for k in ti.static(range(len(m) - 1 - self.dim))]
        geq = equilibrium(self.lattice, drho, u)
        g = [geq[i] + ti.static(4.5 * float(self.lattice.w[i])) * hermite2(self.lattice, i, pi)
             for i in ti.static(range(self.lattice.q))]
        j = [u[a] + drho * u[a] for a in ti.static(range(self.dim))]
        return self._relax(ip, fp, g, drho, j, [], nat)

    @ti.kernel
    def shift(self, f: ti.template(), ip: ti.types.ndarray(), p: ti.i32, ph: ti.template(),
              offset: ti.types.ndarray()):
        """Array 1 - p <- array p translated: the cell I takes the populations of the cell I + offset, the
        ambient ones where that cell lies beyond a non-periodic face; periodic axes roll. Covers the ghosts
        (in the STREAMED phase they hold populations pushed out through a wall)."""
        nb = ip[I_NB]
        ghost = ti.static(self.ghosts)
        for I in ti.grouped(ti.ndrange(*[(-ghost[a], self._n(ip, a) + ghost[a])
                                         for a in ti.static(range(self.dim))])):
            for k in ti.static(range(self.lattice.q)):
                # the slot holds post_k of cell I (two-lattice), post_opp(k) of I (SWAPPED), post_k of
                # I - c_k (STREAMED; wrapped in x, which has no ghosts); it moves with that cell
                ck = ti.static(self.cint[k] if self.inplace and ph == STREAMED else [0] * self.dim)
                inside = True
                src = I
                for a in ti.static(range(self.dim)):
                    n = self._n(ip, a)
                    if ti.static(self.faces[2 * a].kind == "periodic"):
                        src[a] = (I[a] + offset[a]) % n
                    else:
                        cell = I[a] - ck[a]
                        if ti.static(a == 0):
                            cell = self._wrap(ip, cell, 0, True)
                        cell += offset[a]
                        inside = inside and 0 <= cell and cell < n
                        src[a] = cell + ck[a]
                        if ti.static(a == 0):
                            src[a] = self._wrap(ip, src[a], 0, True)
                v = ti.cast(ti.static(self.g_ambient[self._slot(ph, k)]), ti.f32)
                if inside:
                    v = self._read(f, ip, p, k, False, 0, [src[a] for a in ti.static(range(self.dim))])[0]
                f[1 - p, k, self._fidx(ip, I[0] % nb, [I[a] for a in ti.static(range(1, self.dim))])][
                    I[0] // nb] = v

    @ti.kernel
    def worst(self, f: ti.template(), ip: ti.types.ndarray(), p: ti.i32, out: ti.types.ndarray()):
        """out[0] = max over the cells of |u|^2 of their stored slots, or 1e30 where non-finite or rho <= 0
        (in the STREAMED phase a face cell's entering slots are stale: a trigger that check() confirms)."""
        for I in ti.grouped(ti.ndrange(*[(0, ip[a]) for a in ti.static(range(self.dim))])):
            g = [f[p, i, self._fidx(ip, I[0], [I[a] for a in ti.static(range(1, self.dim))])]
                 for i in ti.static(range(self.lattice.q))]
            drho, mom = moments(self.lattice, g)
            rho = 1.0 + drho
            m2 = mom[0] * mom[0]
            for a in ti.static(range(1, self.lattice.dim)):
                m2 += mom[a] * mom[a]
            u2 = m2 / (rho * rho)
            w = 0.0
            for lane in ti.static(range(self.L)):
                bits = ti.bit_cast(u2[lane], ti.u32) & ti.u32(0x7F800000)
                bad = bits == ti.u32(0x7F800000) or rho[lane] <= 0.0
                w = ti.max(w, ti.select(bad, 1.0e30, u2[lane]))
            ti.atomic_max(out[0], w)
