"""The compiled LBM sweep on the lane layout, shared by every solver with the same static configuration.

A `Stepper` holds only what must be known at compile time (velocity set, lane count, collision operator,
boundary kinds, sponge widths, ambient state); grid sizes, boxes, tau, the Smagorinsky constant and the
body force arrive at run time in two small parameter arrays. The state is in Taichi fields passed as
template arguments (Taichi 1.7 scalarizes vector ndarrays, a factor ~5 in speed); storage.py pools them
so that solvers of one configuration reuse the compiled kernels. Lattice units throughout.

Lane layout: the populations are one ndarray of L-wide fp32 vectors indexed (parity, direction, j).
Lane l of block b holds x = l * nb + b (nb = nx / L), so one loop iteration updates L cells along x with
vector instructions and the periodic wrap in x is a lane rotation; j = (b * ny + y) * nz + z (3-D) or
b * ny + y (2-D). The sweep is two flat parallel loops over (block, y[, z]): one over the cells that touch
no face, one over the rest.
Populations are stored shifted (g = f - w_i) and post-collision; a step pulls g from the neighbours with
the boundary rules of boundary.py, collides, and writes the other parity. Faces normal to y/z are handled
for whole vectors; the x faces touch only the first lane of block 0 and the last lane of block nb - 1,
which are recomputed cell by cell ("point mode") with the same rules.
"""

import math

import taichi as ti

from fidelity.lbm import boundary as bc
from fidelity.lbm.collision import collide
from fidelity.lbm.lattice import dot_c, moments, velocity

# integer parameters: nb, n1, n2, then four corners of 3 entries: the moments box (box_moments) lo, hi and
# the force box (sweep: rows that read the force) lo, hi
I_NB, I_N1, I_N2, I_LO, I_HI, I_FLO, I_FHI, N_IPARAMS = 0, 1, 2, 3, 6, 9, 12, 15
# float parameters: tau, Smagorinsky coefficient 18 sqrt(2) C^2, sponge strength, body force (3)
F_TAU, F_SMAG, F_SPONGE, F_BODY, N_FPARAMS = 0, 1, 2, 3, 6


def smagorinsky_coefficient(c: float) -> float:
    """The factor 18 sqrt(2) C^2 of the closed-form LES relaxation time."""
    return 18.0 * math.sqrt(2.0) * c * c


_CACHE: dict = {}


def get_stepper(lattice, lanes: int, collision: str, les: bool, faces: list, ambient_rho: float,
                ambient_u: tuple, body_force: bool) -> "Stepper":
    """The shared Stepper for this static configuration (created on first use)."""
    key = (lattice.name, lanes, collision, les, tuple((f.kind, f.moving, f.rho, f.sponge) for f in faces),
           float(ambient_rho), tuple(float(v) for v in ambient_u[: lattice.dim]), body_force)
    if key not in _CACHE:
        _CACHE[key] = Stepper(lattice, lanes, collision, les, faces, ambient_rho, ambient_u, body_force)
        _CACHE[key].key = key
    return _CACHE[key]


@ti.data_oriented
class Stepper:
    """Compiled kernels for one static configuration (see module doc)."""

    def __init__(self, lattice, lanes, collision, les, faces, ambient_rho, ambient_u, body_force):
        lat = self.lattice = lattice
        self.dim = dim = lat.dim
        self.L = lanes
        self.lane_ids = list(range(lanes))
        self.cint = lattice.c.tolist()  # velocities as Python ints, for compile-time use
        self.collision = collision
        self.les = les
        self.faces = faces
        self.has_body_force = body_force
        self.has_sponge = any(f.sponge > 0 for f in faces)
        self.periodic = all(f.kind == "periodic" for f in faces)
        amb = lat.equilibrium(ambient_rho, list(ambient_u[:dim]))
        self.g_ambient = [float(v) for v in amb - lat.w]
        self.tang = [[a for a in range(dim) if a != k // 2] for k in range(2 * dim)]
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
        j = b * ip[I_N1] + r[0]
        if ti.static(self.dim == 3):
            j = j * ip[I_N2] + r[1]
        return j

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
            if ti.static(self.faces[2 * a].kind == "periodic"):
                n = self._n(ip, a)
                s = ti.select(s < 0, s + n, ti.select(s >= n, s - n, s))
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
    def _load(self, f: ti.template(), ip: ti.template(), p, k, vec: ti.template(), cx: ti.template(), src):
        """Population k at source `src`: natural coordinates in point mode; in lane mode src[0] is the
        current block and the x shift -cx is applied as a block shift (lane rotation at the wrap)."""
        r = [src[a] for a in ti.static(range(1, self.dim))]
        nb = ip[I_NB]
        res = self._zero(vec)
        if ti.static(not vec):
            xs = src[0]
            res = ti.Vector([f[p, k, self._idx(ip, xs % nb, r)][xs // nb]])
        elif ti.static(cx == 0):
            res = f[p, k, self._idx(ip, src[0], r)]
        elif ti.static(cx == 1):  # source x - 1: previous block, or the last block rotated by one lane
            b = src[0]
            v = f[p, k, self._idx(ip, ti.select(b > 0, b - 1, nb - 1), r)]
            res = ti.select(b > 0, v, self._rotate(v, -1))
        else:  # source x + 1: next block, or the first block rotated by one lane
            b = src[0]
            v = f[p, k, self._idx(ip, ti.select(b < nb - 1, b + 1, 0), r)]
            res = ti.select(b < nb - 1, v, self._rotate(v, 1))
        return res

    @ti.func
    def _pull(self, f: ti.template(), wall: ti.template(), ip: ti.template(), p, i: ti.template(),
              vec: ti.template(), pos, interior: ti.template()):
        """Pre-collision population i of the cell(s) at pos, streamed with the boundary rules.
        vec: lane mode (pos[0] is the block; x faces are handled by the caller) or point mode (natural).
        interior: the row touches no y/z face (lane mode): plain streaming, no face tests."""
        cands = ti.static([] if interior else self.cands[i, vec])
        res = self._zero(vec)
        if ti.static(len(cands) == 0):
            res = self._stream_slip(f, ip, p, i, vec, pos, [], interior)
        else:
            outs = [self._outside(ip, pos, cd) for cd in ti.static(cands)]
            code = 0
            for k in ti.static(range(len(cands) - 1, -1, -1)):
                if ti.static(cands[k].kind != "free_slip"):
                    code = ti.select(outs[k], k + 1, code)
            if code == 0:
                res = self._stream_slip(f, ip, p, i, vec, pos, outs, False)
            for k in ti.static(range(len(cands))):
                if ti.static(cands[k].kind != "free_slip"):
                    if code == k + 1:
                        res = self._rule(f, wall, ip, p, i, vec, pos, cands[k])
        return res

    @ti.func
    def _stream_slip(self, f: ti.template(), ip: ti.template(), p, i: ti.template(), vec: ti.template(), pos,
                     outs, interior: ti.template()):
        """Streaming, with specular reflection on the free-slip faces the source lies beyond (none for an
        interior row)."""
        cands = ti.static(self.cands[i, vec])
        slip = ti.static([] if interior else self.slip[i, vec])
        direction = i
        for m in ti.static(range(0 if interior else len(self.mirrors[i, vec]))):
            sub, mirror = ti.static(self.mirrors[i, vec][m])
            hit = True
            for k in ti.static(slip):
                if ti.static(k in sub):
                    hit = hit and outs[k]
                else:
                    hit = hit and not outs[k]
            direction = ti.select(hit, mirror, direction)
        ci = ti.static(self.cint[i])
        src = [pos[0]] + [self._shift(ip, pos, a, ci[a], not interior) for a in ti.static(range(1, self.dim))]
        if ti.static(not vec):
            src[0] = self._shift(ip, pos, 0, ci[0], True)
        for k in ti.static(slip):
            a = ti.static(cands[k].axis)
            src[a] = ti.select(outs[k], pos[a], src[a])
        return self._load(f, ip, p, direction, vec, int(self.lattice.c[i][0]), src)

    @ti.func
    def _rule(self, f: ti.template(), wall: ti.template(), ip: ti.template(), p, i: ti.template(),
              vec: ti.template(), pos, cd: ti.template()):
        """Population i entering through the non-periodic, non-free-slip face cd."""
        wi = ti.static(float(self.lattice.w[i]))
        opp = ti.static(int(self.lattice.opposite[i]))
        res = self._zero(vec)
        if ti.static(cd.kind == "far_field"):
            res = self._zero(vec) + ti.static(self.g_ambient[i])
        elif ti.static(cd.kind in ("bounce_back", "velocity_inlet")):
            res = self._load(f, ip, p, opp, vec, 0, pos)
            if ti.static(cd.spec.moving):
                uw = self._wall_velocity(wall, ip, vec, pos, cd)
                res += ti.static(6.0 * wi) * dot_c(self.lattice, i, uw)
        else:  # outflow: anti-bounce-back at density rho_out, velocity of the boundary cell
            own = [self._load(f, ip, p, k, vec, 0, pos) for k in ti.static(range(self.lattice.q))]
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
    def _collide_store(self, f: ti.template(), ip: ti.template(), fp: ti.template(), p, b, r, g, drho, j,
                       force: ti.template()):
        """Collide the L cells of block b, row r, and store parity 1 - p."""
        out = self._relax(ip, fp, g, drho, j, force, [self._lane_x(ip, b)] + r)
        idx = self._idx(ip, b, r)
        for i in ti.static(range(self.lattice.q)):
            f[1 - p, i, idx] = out[i]

    @ti.func
    def _cell(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.template(),
              fp: ti.template(), p, b, r, xfaces: ti.template(), interior: ti.template()):
        """Update the L cells of block b, row r (rest coordinates); interior: the row touches no y/z face.
        With xfaces, the first lane of block 0 and the last of block nb - 1 take the x faces' rules, cell by
        cell; without, x is treated as periodic (blocks that touch no x face)."""
        nb = ip[I_NB]
        pos = [b] + r
        g = [self._pull(f, wall, ip, p, i, True, pos, interior) for i in ti.static(range(self.lattice.q))]
        if ti.static(xfaces):
            if b == 0:
                for i in ti.static(range(self.lattice.q)):
                    if ti.static(self.lattice.c[i][0] == 1):
                        g[i][0] = self._pull(f, wall, ip, p, i, False, [0] + r, False)[0]
            if b == nb - 1:
                for i in ti.static(range(self.lattice.q)):
                    if ti.static(self.lattice.c[i][0] == -1):
                        g[i][self.L - 1] = self._pull(f, wall, ip, p, i, False, [nb * self.L - 1] + r,
                                                             False)[0]
        drho, j = moments(self.lattice, g)
        if ti.static(self.has_body_force):
            self._collide_store(f, ip, fp, p, b, r, g, drho, j, self._read_force(fl, ip, fp, b, r))
        else:  # rows away from the force box skip the Guo terms (a uniform branch per row)
            if self._in_force_rows(ip, r):
                self._collide_store(f, ip, fp, p, b, r, g, drho, j, self._read_force(fl, ip, fp, b, r))
            else:
                self._collide_store(f, ip, fp, p, b, r, g, drho, j, [])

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
                fp: ti.template(), p, b, y, z, xfaces: ti.template(), interior: ti.template()):
        if ti.static(self.dim == 2):
            self._cell(f, fl, wall, ip, fp, p, b, [y], xfaces, interior)
        else:
            self._cell(f, fl, wall, ip, fp, p, b, [y, z], xfaces, interior)

    @ti.func
    def _rows(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.template(),
              fp: ti.template(), p, part: ti.template()):
        """One flat parallel loop over (block, row) of a part of the grid (see sweep):
        "all": every block and row, x periodic; "interior": the blocks away from non-periodic x faces on
        the rows that touch no y/z face (no boundary test); "boundary": the rest (the y/z face rows, and
        with non-periodic x faces blocks 0 and nb - 1 on every row)."""
        nb, ny, nz = ip[I_NB], ip[I_N1], ip[I_N2]
        xfaces = ti.static(self.faces[0].kind != "periodic")
        b0 = ti.static(1 if xfaces else 0)
        inner = ti.max(nb - 2 * b0, 0)  # blocks away from the x faces
        if ti.static(part == "all"):
            for t in range(nb * ny * nz):
                y, z = self._row(t % (ny * nz), 0, nz)
                self._update(f, fl, wall, ip, fp, p, t // (ny * nz), y, z, False, False)
        elif ti.static(part == "interior"):
            my, mz = ti.max(ny - 2, 0), nz
            if ti.static(self.dim == 3):
                mz = ti.max(nz - 2, 0)
            for t in range(inner * my * mz):
                y, z = self._row(t % (my * mz), 1, mz)
                self._update(f, fl, wall, ip, fp, p, b0 + t // (my * mz), y, z, False, True)
        else:
            shell = self._shell_rows(ip)
            edges = 0  # blocks 0 and nb - 1, when the x faces are not periodic
            if ti.static(xfaces):
                edges = ti.min(nb, 2)
            for t in range(edges * ny * nz + inner * shell):
                b, y, z = 0, 0, 0
                if t < edges * ny * nz:
                    b = (t // (ny * nz)) * (nb - 1)
                    y, z = self._row(t % (ny * nz), 0, nz)
                else:
                    u = t - edges * ny * nz
                    b = b0 + u // shell
                    y, z = self._shell_row(ip, u % shell)
                self._update(f, fl, wall, ip, fp, p, b, y, z, xfaces, False)

    @ti.kernel
    def sweep(self, f: ti.template(), fl: ti.template(), wall: ti.template(), ip: ti.types.ndarray(),
              fp: ti.types.ndarray(), p: ti.i32):
        """One step of the whole grid, parity p -> 1 - p. With any non-periodic face, two loops: the
        interior (rows and blocks that touch no face: plain streaming, which LLVM vectorizes cleanly; the
        bulk of the work) and the boundary (every face test; x faces cell by cell on the outer lanes of
        blocks 0 and nb - 1). Fully periodic grids take one loop."""
        if ti.static(self.periodic):
            self._rows(f, fl, wall, ip, fp, p, "all")
        else:
            self._rows(f, fl, wall, ip, fp, p, "interior")
            self._rows(f, fl, wall, ip, fp, p, "boundary")

    @ti.kernel
    def box_moments(self, f: ti.template(), wall: ti.template(), rho_out: ti.template(),
                    vel_out: ti.template(), ip: ti.types.ndarray(), p: ti.i32):
        """rho and u = sum c f / rho (without force) of the populations the next step collides, cell by
        cell (point mode) in the box [lo, hi) of ip, written to the natural fields rho_out/vel_out: a box
        narrower than the grid costs only its own cells (a lane-mode sweep would touch every x block)."""
        for I in ti.grouped(ti.ndrange(*[(ip[I_LO + a], ip[I_HI + a]) for a in ti.static(range(self.dim))])):
            pos = [I[a] for a in ti.static(range(self.dim))]
            g = [self._pull(f, wall, ip, p, i, False, pos, False)[0]
                 for i in ti.static(range(self.lattice.q))]
            drho, j = moments(self.lattice, g)
            u = velocity(j, drho)
            rho_out[I] = 1.0 + drho
            vel_out[I] = ti.Vector([u[a] for a in ti.static(range(self.dim))])

    @ti.kernel
    def worst(self, f: ti.template(), n: ti.i32, p: ti.i32, out: ti.types.ndarray()):
        """out[0] = max over the n stored vectors of |u|^2, or 1e30 where non-finite or rho <= 0."""
        for j in range(n):
            g = [f[p, i, j] for i in ti.static(range(self.lattice.q))]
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
