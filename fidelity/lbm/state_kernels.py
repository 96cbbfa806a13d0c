"""The kernels beside the sweep that read or write the populations: the immersed boundary's box moments
and force gather, grid refinement's state transfer (read_state, write_state, write_state_faces), the
window shift and the stability check (lattice units; the layout of layout.py).

`StateKernels` is a mixin of `stepper.Stepper`: it reads populations through the Stepper's `_pull`
(streaming with the boundary rules) and rebuilds them with its `_relax` (collision), so that every cell
it touches is streamed and collided exactly as the sweep does it.
"""

import taichi as ti

from fidelity.lbm.boxes import B_HI, B_LO, N_BPARAMS, box_line, box_lines, hollow_cell, hollow_line
from fidelity.lbm.collision import hermite2, stress
from fidelity.lbm.lattice import equilibrium, moments, velocity
from fidelity.lbm.layout import I_FHI, I_FLO, I_GHI, I_GLO, I_HI, I_LO, I_NB, N_FPARAMS, N_IPARAMS, STREAMED


class StateKernels:
    """Population reads and writes outside the sweep (module doc)."""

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
