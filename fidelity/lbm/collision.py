"""Collision operators in lattice units, written once for any velocity set and for scalars or lane vectors.

- "bgk": single relaxation time, f' = f - omega (f - f_eq) + (1 - omega/2) S (for validation).
- "regularized": the non-equilibrium part is projected onto its Hermite moments up to second order before
  relaxation (Latt & Chopard 2006), f' = f_eq + (1 - omega) f_neq^(1,2) + (1 - omega/2) S, which removes the
  ghost modes that make BGK blow up at low viscosity. With Guo forcing f_neq has the first-order moment
  -F/2, which must be kept (w_i 3 c_i.(-F/2)) or the fluid receives only (3 - omega)/2 of the force.
- "recursive": recursive regularization (Malaspinas 2015): as "regularized", plus the third-order Hermite
  terms the lattice supports (H_aab, a != b: xxy, xyy in 2-D; the six of them in 3-D), for the
  equilibrium (rho u_a u_a u_b) and for the non-equilibrium, built recursively from the stress,
  a3_aab = 2 u_a Pi_ab + u_b Pi_aa.
Smagorinsky LES (optional, constant C): the relaxation time follows the local strain from the
non-equilibrium stress Pi, tau = (tau0 + sqrt(tau0^2 + 18 sqrt(2) C^2 |Pi| / rho)) / 2 (Hou et al. 1996).
Forcing: Guo et al. (2002); the velocity passed in already includes half the force, u = (sum c f + F/2)/rho,
and S_i = w_i [3 (c_i - u).F + 9 (c_i.u)(c_i.F)].
All populations are shifted (g = f - w), see lattice.py.
"""

import taichi as ti

from fidelity.lbm.lattice import dot_c, equilibrium

OPERATORS = ("bgk", "regularized", "recursive")


def check_operator(name: str) -> str:
    """Validate a collision operator name."""
    if name not in OPERATORS:
        raise ValueError(f"unknown collision operator {name!r}; choose one of {OPERATORS}")
    return name


def _pairs(dim: int) -> list[tuple[int, int]]:
    return [(a, b) for a in range(dim) for b in range(a, dim)]


def _triples(dim: int) -> list[tuple[int, int, int, int]]:
    """Third-order Hermite terms H_aab (a != b) as (a, b, index of Pi_ab, index of Pi_aa)."""
    pairs = _pairs(dim)
    return [(a, b, pairs.index((min(a, b), max(a, b))), pairs.index((a, a)))
            for a in range(dim) for b in range(dim) if a != b]


def n_moments(dim: int) -> int:
    """Values describing a cell up to second order: drho, u (dim), the stress Pi (dim (dim + 1) / 2)."""
    return 1 + dim + len(_pairs(dim))


@ti.func
def stress(lat: ti.template(), g, drho, u):
    """Non-equilibrium stress Pi_ab = sum c_a c_b g - rho u_a u_b - (drho / 3) delta_ab of shifted
    populations g, as a list over the pairs a <= b (xx, xy[, xz], yy[, yz, zz])."""
    pairs = ti.static(_pairs(lat.dim))
    pi = [drho * 0.0 for _ in ti.static(pairs)]
    for k in ti.static(range(len(pairs))):
        a, b = ti.static(pairs[k])
        for i in ti.static(range(lat.q)):
            cc = ti.static(int(lat.c[i][a] * lat.c[i][b]))
            if ti.static(cc == 1):
                pi[k] += g[i]
            elif ti.static(cc == -1):
                pi[k] -= g[i]
        uab = u[a] * u[b]
        pi[k] -= uab + drho * uab
        if ti.static(a == b):
            pi[k] -= (1.0 / 3.0) * drho
    return pi


@ti.func
def hermite2(lat: ti.template(), i: ti.template(), pi):
    """H_i : Pi = sum_ab (c_ia c_ib - delta_ab / 3) Pi_ab for the stress list pi (pairs a <= b)."""
    pairs = ti.static(_pairs(lat.dim))
    proj = pi[0] * 0.0
    for k in ti.static(range(len(pairs))):
        a, b = ti.static(pairs[k])
        h = ti.static(float(lat.c[i][a] * lat.c[i][b]) - (1.0 / 3.0 if a == b else 0.0))
        if ti.static(h != 0.0):
            proj += (h * (1.0 if a == b else 2.0)) * pi[k]
    return proj


@ti.func
def stress_norm(lat: ti.template(), pi):
    """|Pi| = sqrt(Pi : Pi) of the stress list pi (pairs a <= b)."""
    pairs = ti.static(_pairs(lat.dim))
    norm2 = pi[0] * 0.0
    for k in ti.static(range(len(pairs))):
        a, b = ti.static(pairs[k])
        norm2 += pi[k] * pi[k] * (1.0 if a == b else 2.0)
    return ti.sqrt(norm2)


@ti.func
def les_tau(lat: ti.template(), pi, drho, tau0, les_coef):
    """Smagorinsky relaxation time of a cell with stress pi (Hou et al. 1996, module doc)."""
    return 0.5 * (tau0 + ti.sqrt(tau0 * tau0 + les_coef * stress_norm(lat, pi) / (1.0 + drho)))


@ti.func
def collide(lat: ti.template(), op: ti.template(), les: ti.template(), g, drho, u, force: ti.template(), tau0,
            les_coef):
    """Post-collision shifted populations. op: "bgk" or "regularized"; les: Smagorinsky on (Python bool);
    force: list of dim components, or [] for no force; tau0: molecular relaxation time;
    les_coef: 18 sqrt(2) C^2 for the Smagorinsky constant C.

    The non-equilibrium stress is taken from the second moments of g directly,
    Pi_neq = sum c c g - rho u u - (drho / 3) I, so the regularized update needs no per-direction
    non-equilibrium list (fewer live vectors, no register spills).
    """
    geq = equilibrium(lat, drho, u)
    pi = stress(lat, g, drho, u)  # unused by BGK without LES: the compiler drops it
    omega = drho * 0.0 + 1.0 / tau0
    if ti.static(les):
        omega = 1.0 / les_tau(lat, pi, drho, tau0, les_coef)
    triples = ti.static(_triples(lat.dim) if op == "recursive" else [])
    a3neq = [pi[t[2]] * u[t[0]] * 2.0 + pi[t[3]] * u[t[1]] for t in ti.static(triples)]
    a3eq = [u[t[0]] * u[t[0]] * u[t[1]] * (1.0 + drho) for t in ti.static(triples)]
    out = [geq[i] for i in ti.static(range(lat.q))]
    for i in ti.static(range(lat.q)):
        if ti.static(op == "bgk"):
            out[i] = g[i] - omega * (g[i] - geq[i])
        else:
            proj = hermite2(lat, i, pi)
            if ti.static(len(force) > 0):  # first-order part of f_neq: sum c f_neq = -F/2 (Guo)
                proj -= (1.0 / 3.0) * dot_c(lat, i, force)
            eq3 = drho * 0.0
            for t in ti.static(range(len(triples))):
                a, b = ti.static(triples[t][0], triples[t][1])
                h3 = ti.static(float(lat.c[i][b]) * (float(lat.c[i][a] ** 2) - 1.0 / 3.0))
                if ti.static(h3 != 0.0):
                    proj += (3.0 * h3) * a3neq[t]
                    eq3 += h3 * a3eq[t]
            out[i] = geq[i] + (1.0 - omega) * (ti.static(4.5 * float(lat.w[i])) * proj)
            if ti.static(len(triples) > 0):
                out[i] += ti.static(13.5 * float(lat.w[i])) * eq3
    if ti.static(len(force) > 0):
        uf = u[0] * force[0]
        for a in ti.static(range(1, lat.dim)):
            uf += u[a] * force[a]
        for i in ti.static(range(lat.q)):
            wi = ti.static(float(lat.w[i]))
            cf = dot_c(lat, i, force)
            cu = dot_c(lat, i, u)
            out[i] += (1.0 - 0.5 * omega) * (wi * (3.0 * (cf - uf) + 9.0 * cu * cf))
    return out
