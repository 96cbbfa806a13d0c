"""Lattice velocity sets (D2Q9, D3Q19) and the second-order equilibrium, in lattice units (dx = dt = 1).

One dimension-generic description: `Lattice.c` (Q, dim) integer velocities, `w` (Q,) weights, `opposite`
(Q,) index of -c_i, `cs2` = 1/3. The Taichi functions below unroll over the velocity set with `ti.static`,
so the same code serves both lattices and works on scalars or on 8-wide lane vectors alike.

Populations are stored *shifted*: g_i = f_i - w_i (the deviation from the rest state rho = 1, u = 0), which
keeps fp32 round-off small at low Mach number; rho = 1 + sum g_i and rho u = sum c_i g_i. The kernels never
form rho = 1 + drho where it multiplies or divides a small quantity: its fp32 rounding (6e-8) is
correlated with the flow and biased the Taylor-Green decay by ~4e-4 over 10^4 steps; products are written
x + drho x and quotients as in `velocity`.
"""

import itertools
from dataclasses import dataclass, field

import numpy as np
import taichi as ti

CS2 = 1.0 / 3.0


@dataclass(frozen=True)
class Lattice:
    """A DdQq velocity set. Arrays are numpy; `c[i]` is the velocity of direction i in cells per step."""

    name: str
    c: np.ndarray
    w: np.ndarray
    opposite: np.ndarray = field(init=False)
    cs2 = CS2

    def __post_init__(self):
        index = {tuple(ci): i for i, ci in enumerate(self.c)}
        object.__setattr__(self, "opposite", np.array([index[tuple(-ci)] for ci in self.c], dtype=np.int64))

    @property
    def dim(self) -> int:
        return int(self.c.shape[1])

    @property
    def q(self) -> int:
        return int(self.c.shape[0])

    def mirror(self, axis: int) -> np.ndarray:
        """Index of the direction with the `axis` component of c negated (specular reflection)."""
        index = {tuple(ci): i for i, ci in enumerate(self.c)}
        flip = np.ones(self.dim, dtype=np.int64)
        flip[axis] = -1
        return np.array([index[tuple(ci * flip)] for ci in self.c], dtype=np.int64)

    def equilibrium(self, rho: np.ndarray | float, u: np.ndarray) -> np.ndarray:
        """Unshifted f_eq, numpy float64: rho (...) and u (..., dim) -> (Q, ...)."""
        u = np.asarray(u, dtype=np.float64)
        rho = np.broadcast_to(np.asarray(rho, dtype=np.float64), u.shape[:-1])
        cu = np.einsum("qd,...d->q...", self.c.astype(np.float64), u)
        uu = np.sum(u * u, axis=-1)
        return self.w.reshape((-1,) + (1,) * uu.ndim) * rho * (1 + 3 * cu + 4.5 * cu**2 - 1.5 * uu)


def _velocity_set(dim: int, max_norm2: int) -> tuple[np.ndarray, np.ndarray]:
    """All c in {-1,0,1}^dim with |c|^2 <= max_norm2, ordered by |c|^2, with the standard weights."""
    cs = [c for c in itertools.product((0, 1, -1), repeat=dim) if sum(x * x for x in c) <= max_norm2]
    cs.sort(key=lambda c: (sum(x * x for x in c), [-abs(x) for x in c], [-x for x in c]))
    weights = {2: {0: 4 / 9, 1: 1 / 9, 2: 1 / 36}, 3: {0: 1 / 3, 1: 1 / 18, 2: 1 / 36}}[dim]
    c = np.array(cs, dtype=np.int64)
    w = np.array([weights[int(sum(x * x for x in ci))] for ci in cs], dtype=np.float64)
    return c, w


D2Q9 = Lattice("D2Q9", *_velocity_set(2, 2))
D3Q19 = Lattice("D3Q19", *_velocity_set(3, 2))
LATTICES = {"D2Q9": D2Q9, "D3Q19": D3Q19}


def get_lattice(name: str) -> Lattice:
    """The velocity set called `name` ("D2Q9" or "D3Q19")."""
    try:
        return LATTICES[name.upper()]
    except KeyError:
        raise ValueError(f"unknown lattice {name!r}; choose one of {sorted(LATTICES)}") from None


@ti.func
def dot_c(lat: ti.template(), i: ti.template(), v):
    """c_i . v for a list `v` of dim components (scalars or lane vectors); zero terms are skipped."""
    s = v[0] * 0.0
    for a in ti.static(range(lat.dim)):
        if ti.static(lat.c[i][a] == 1):
            s += v[a]
        elif ti.static(lat.c[i][a] == -1):
            s -= v[a]
    return s


@ti.func
def moments(lat: ti.template(), g):
    """(drho, [j_a]) of shifted populations g: drho = sum g_i = rho - 1, j = sum c_i g_i."""
    drho = g[0] * 0.0
    for i in ti.static(range(lat.q)):
        drho += g[i]
    j = [g[0] * 0.0 for _ in ti.static(range(lat.dim))]
    for a in ti.static(range(lat.dim)):
        for i in ti.static(range(lat.q)):
            if ti.static(lat.c[i][a] == 1):
                j[a] += g[i]
            elif ti.static(lat.c[i][a] == -1):
                j[a] -= g[i]
    return drho, j


@ti.func
def velocity(j, drho):
    """The list j (momenta) divided by rho = 1 + drho without rounding 1 + drho: j - j drho / rho."""
    q = drho / (1.0 + drho)
    return [j[a] - j[a] * q for a in ti.static(range(len(j)))]


@ti.func
def equilibrium(lat: ti.template(), drho, u):
    """Shifted second-order equilibrium g_eq_i = f_eq_i - w_i for density 1 + drho and velocity list u."""
    uu = u[0] * u[0]
    for a in ti.static(range(1, lat.dim)):
        uu += u[a] * u[a]
    base = -1.5 * uu  # no "1 -" here: fp32 would lose the small velocity terms to cancellation
    geq = [drho for _ in ti.static(range(lat.q))]
    for i in ti.static(range(lat.q)):
        wi = ti.static(float(lat.w[i]))
        if ti.static(i == 0):
            geq[i] = wi * (drho + (base + drho * base))
        else:
            cu = dot_c(lat, i, u)
            x = base + cu * (3.0 + 4.5 * cu)
            geq[i] = wi * (drho + (x + drho * x))  # rho x, without rounding rho = 1 + drho
    return geq


@ti.func
def equilibrium_one(w, cu, uu, drho):
    """One shifted equilibrium population, as `equilibrium` writes it, for a direction known only at run
    time: weight w, cu = c_i . u, uu = u . u, density 1 + drho."""
    x = -1.5 * uu + cu * (3.0 + 4.5 * cu)
    return w * (drho + (x + drho * x))
