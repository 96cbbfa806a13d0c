"""Streaming with the boundary rules: the pull of one population into a cell (lane or point mode), the
free-slip reflections, and the rule of each non-periodic face kind of boundary.py (`_rule`: far field,
bounce-back and moving walls or inlets, outflow), as Taichi functions of `Streaming` (lattice units).

A population entering a cell through a face takes that face's rule; where it leaves through several faces
at once (edges, corners) boundary.candidates orders them by priority. A new face kind is its spec in
boundary.py (KINDS and its priority) and its branch of `_rule` here.
"""

import taichi as ti

from fidelity.lbm import boundary as bc
from fidelity.lbm.lattice import dot_c, moments
from fidelity.lbm.layout import STREAMED, Layout


class Streaming(Layout):
    """The pull of populations with the faces' rules (static tables per direction built here)."""

    def __init__(self, lattice, lanes: int, faces: list, inplace: bool, ambient_rho: float, ambient_u):
        super().__init__(lattice, lanes, faces, inplace)
        dim = lattice.dim
        amb = lattice.equilibrium(ambient_rho, list(ambient_u[:dim]))
        self.g_ambient = [float(v) for v in amb - lattice.w]
        self.tang = [[a for a in range(dim) if a != k // 2] for k in range(2 * dim)]
        # static boundary tables per (direction, lane mode): candidate faces, free-slip ones, mirror subsets
        self.cands, self.slip, self.mirrors = {}, {}, {}
        for i in range(lattice.q):
            for vec in (True, False):
                cands = bc.candidates(lattice, faces, i, range(1, dim) if vec else range(dim))
                slip = [k for k, cd in enumerate(cands) if cd.kind == "free_slip"]
                self.cands[i, vec], self.slip[i, vec] = cands, slip
                self.mirrors[i, vec] = [(sub, bc.mirrored(lattice, i, [cands[k].axis for k in sub]))
                                        for sub in bc.subsets(slip)]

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
