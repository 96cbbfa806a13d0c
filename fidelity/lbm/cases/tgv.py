"""Taylor-Green vortex validation: decay rate and grid convergence (lattice units throughout).

The planar vortex u = -U cos(kx) sin(ky), v = U sin(kx) cos(ky) (k = 2 pi / N, periodic box, in the x-y
plane; 3-D runs use D3Q19 with a few cells along z) is an exact Navier-Stokes solution whose velocity
amplitude decays as exp(-2 nu k^2 t). The populations start from the exact pressure, rho = 1 + 3 p with
p = -U^2/4 (cos 2kx + cos 2ky), and the exact velocity gradient: stored (post-collision) populations
f = f_eq - 3 (tau - 1) w_i rho Q_i : grad u with Q_i = c_i c_i - I/3, so there is no start-up transient.
- decay rate: fitted from the amplitude between 10 % and 60 % of one decay time, vs 2 nu k^2 (1 %).
- convergence: L2 velocity error at one decay time for N = 16..48 (quick: 16..32) in diffusive scaling
  (nu fixed, U proportional to 1/N, so Re and the physical time are fixed); the observed order (least
  squares over the resolutions) vs 2.0 (pass: >= 1.8). Finer grids need N^2 more steps, and from N = 64
  (> 2,600 steps) the fp32 round-off of the populations, ~2e-4 in the L2 error at one decay time, is as
  large as the truncation error (N = 64: 1.7e-4, N = 128: 2.1e-4 measured), so they are left out.
"""

import math

import numpy as np

from fidelity.lbm.cases import register, row
from fidelity.lbm.solver import LBMSolver


def tgv_fields(n: int, u0: float, dim: int, nz: int = 4):
    """Initial (rho, vel) of the planar vortex on an n x n (x nz) grid."""
    k = 2 * math.pi / n
    x = np.arange(n)[:, None]
    y = np.arange(n)[None, :]
    u = -u0 * np.cos(k * x) * np.sin(k * y)
    v = u0 * np.sin(k * x) * np.cos(k * y)
    p = -(u0**2) / 4 * (np.cos(2 * k * x) + np.cos(2 * k * y))
    vel = np.stack([u, v], axis=-1)
    rho = 1 + 3 * p
    if dim == 3:
        vel = np.concatenate([vel, np.zeros_like(u)[..., None]], axis=-1)
        vel = np.repeat(vel[:, :, None, :], nz, axis=2)
        rho = np.repeat(rho[:, :, None], nz, axis=2)
    return rho, vel


def tgv_gradient(n: int, u0: float) -> np.ndarray:
    """Exact velocity gradient G[..., a, b] = d u_b / d x_a of the planar vortex, (n, n, 2, 2)."""
    k = 2 * math.pi / n
    x = np.arange(n)[:, None]
    y = np.arange(n)[None, :]
    ss = u0 * k * np.sin(k * x) * np.sin(k * y)
    cc = u0 * k * np.cos(k * x) * np.cos(k * y)
    return np.stack([np.stack([ss, cc], -1), np.stack([-cc, -ss], -1)], -2)


def start_populations(lat, rho, vel, grad, tau):
    """Post-collision populations of a flow with velocity gradient grad (..., dim, dim), BGK/regularized
    first-order non-equilibrium: f = f_eq - 3 (tau - 1) w rho Q:grad u."""
    c = lat.c.astype(float)
    q = np.einsum("ia,ib->iab", c, c) - np.eye(lat.dim) / 3
    qg = np.einsum("iab,...ab->i...", q, grad)
    w = lat.w.reshape((-1,) + (1,) * rho.ndim)
    return lat.equilibrium(rho, vel) - 3 * (tau - 1) * w * rho * qg


def run_tgv(n: int, dim: int, nu: float, u0: float, collision: str, t_end: float, samples: int = 1):
    """Run the vortex to t_end (steps); return (times, amplitudes A(t)/U, final L2 error, k)."""
    lattice = "D2Q9" if dim == 2 else "D3Q19"
    shape = (n, n) if dim == 2 else (n, n, 4)
    solver = LBMSolver(shape, lattice=lattice, nu=nu, collision=collision, smagorinsky=None)
    solver.force_box = None
    rho, vel = tgv_fields(n, u0, dim, nz=shape[-1])
    grad = tgv_gradient(n, u0)
    if dim == 3:
        grad = np.repeat(np.pad(grad, ((0, 0), (0, 0), (0, 1), (0, 1)))[:, :, None], shape[-1], axis=2)
    solver.set_populations(start_populations(solver.lattice, rho, vel, grad, solver.tau))
    ref = vel.reshape(-1, dim)
    k = 2 * math.pi / n
    times = np.linspace(0, t_end, samples + 1).round().astype(int)
    amps = []
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        solver.step(int(t1 - t0))
        u = solver.velocity().reshape(-1, dim)
        amps.append(float((u * ref).sum() / (ref * ref).sum()))
    exact = ref * math.exp(-2 * nu * k * k * times[-1])
    err = float(np.sqrt(((u - exact) ** 2).sum() / (exact**2).sum()))
    return times[1:], np.array(amps), err, k


def tgv_case(name: str, dim: int, quick: bool, collision: str = "bgk", nu: float = 0.02, u0: float = 0.04):
    """Rows for the decay rate (at N) and the convergence order (N, 2N, 4N)."""
    rows = []
    n = 32 if quick else 64
    k = 2 * math.pi / n
    t_decay = 1 / (2 * nu * k * k)
    times, amps, _, _ = run_tgv(n, dim, nu, u0, collision, 0.6 * t_decay, samples=6)
    sel = times >= 0.1 * t_decay
    rate = -np.polyfit(times[sel], np.log(amps[sel]), 1)[0]
    rows.append(row(name, f"decay rate 2nu k^2, N={n}, {collision}", 2 * nu * k * k, rate, tol=0.01))
    sizes = [32, 24, 16] if quick else [48, 32, 24, 16]  # largest first: the smaller grids reuse its fields
    errs = []
    for m in sizes:
        km = 2 * math.pi / m
        u_m = 2 * u0 * min(sizes) / m  # diffusive scaling: 0.08 on the coarsest grid
        _, _, err, _ = run_tgv(m, dim, nu, u_m, collision, 1 / (2 * nu * km * km))
        errs.append(err)
    order = -np.polyfit(np.log(sizes), np.log(errs), 1)[0]
    note = "L2 errors " + ", ".join(f"N={m}: {e:.3g}" for m, e in zip(sizes, errs, strict=True))
    rows.append(row(name, f"convergence order (N={sizes[-1]}..{sizes[0]}), {collision}", 2.0, order,
                    passed=order >= 1.8, note=note))
    return rows


def _operators(collision: str | None, quick: bool) -> list[str]:
    """The operators to validate: the one asked for, else BGK (quick) or BGK, regularized, recursive."""
    if collision:
        return collision.split(",")
    return ["bgk"] if quick else ["bgk", "regularized", "recursive"]


@register("tgv2d")
def tgv2d(quick: bool = False, out=None, collision: str | None = None, nu: float = 0.02):
    """2-D Taylor-Green vortex on D2Q9 (collision: comma-separated operators)."""
    return [r for op in _operators(collision, quick) for r in tgv_case("tgv2d", 2, quick, op, nu)]


@register("tgv3d")
def tgv3d(quick: bool = False, out=None, collision: str | None = None, nu: float = 0.02):
    """The planar Taylor-Green vortex on D3Q19 (x-y plane, 4 cells along z)."""
    return [r for op in _operators(collision, quick) for r in tgv_case("tgv3d", 3, quick, op, nu)]
