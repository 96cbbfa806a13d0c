"""Taylor-Green vortex validation: decay rate and grid convergence (lattice units throughout).

The planar vortex u = -U cos(kx) sin(ky), v = U sin(kx) cos(ky) (k = 2 pi / N, periodic box, in the x-y
plane; 3-D runs use D3Q19 with a few cells along z) is an exact Navier-Stokes solution whose velocity
amplitude decays as exp(-2 nu k^2 t). Density starts from the exact pressure, rho = 1 + 3 p with
p = -U^2/4 (cos 2kx + cos 2ky).
- decay rate: fitted from the amplitude between 10 % and 60 % of one decay time, vs 2 nu k^2 (1 %).
- convergence: L2 velocity error at one decay time for N, 2N, 4N in diffusive scaling (nu fixed,
  U proportional to 1/N, so Re and the physical time are fixed); the observed order vs 2.0.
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


def run_tgv(n: int, dim: int, nu: float, u0: float, collision: str, t_end: float, samples: int = 1):
    """Run the vortex to t_end (steps); return (times, amplitudes A(t)/U, final L2 error, k)."""
    lattice = "D2Q9" if dim == 2 else "D3Q19"
    shape = (n, n) if dim == 2 else (n, n, 4)
    solver = LBMSolver(shape, lattice=lattice, nu=nu, collision=collision, smagorinsky=None)
    solver.force_box = None
    rho, vel = tgv_fields(n, u0, dim, nz=shape[-1])
    solver.initialize(rho, vel)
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
    sizes = [8, 16, 32] if quick else [16, 32, 64, 128]
    errs = []
    for m in sizes:
        km = 2 * math.pi / m
        _, _, err, _ = run_tgv(m, dim, nu, u0 * sizes[0] / m * 2, collision, 1 / (2 * nu * km * km))
        errs.append(err)
    order = -np.polyfit(np.log(sizes), np.log(errs), 1)[0]
    note = "L2 errors " + ", ".join(f"N={m}: {e:.3g}" for m, e in zip(sizes, errs, strict=True))
    rows.append(row(name, f"convergence order (N={sizes[0]}..{sizes[-1]}), {collision}", 2.0, order,
                    passed=order >= 1.8, note=note))
    return rows


@register("tgv2d")
def tgv2d(quick: bool = False, out=None, collision: str = "bgk", nu: float = 0.02):
    """2-D Taylor-Green vortex on D2Q9."""
    return tgv_case("tgv2d", 2, quick, collision, nu)


@register("tgv3d")
def tgv3d(quick: bool = False, out=None, collision: str = "bgk", nu: float = 0.02):
    """The planar Taylor-Green vortex on D3Q19 (x-y plane, 4 cells along z)."""
    return tgv_case("tgv3d", 3, quick, collision, nu)
