"""Grid refinement validation: the interface between levels (refine.py) against uniform grids.

- refine_tgv: the Taylor-Green vortex (tgv.py) on a periodic grid of N cells with a refined patch over
  its middle half (x rounded up to 4 k + 3 cells), against the uniform grid of 2N cells (the patch's
  spacing) at the same time: the L2 velocity difference over the whole domain (each node weighted by the
  volume it owns, RefinedLBM.weights) and the kinetic energy ratio, both within 1 %.
  A second run moves the window (RefinedLBM.shift) by one level-0 cell halfway through.
  Regularized collision (the production operator): the interface carries a cell's state up to second
  order, which the regularized operators collide exactly; with BGK the dropped higher-order
  (non-hydrodynamic) content gave a 0.5-0.9 % difference that did not shrink with N (measured).
- refine_pulse: a closed box (bounce-back walls, D2Q9, regularized + Smagorinsky, water-like nu = 1e-3)
  with a Gaussian density pulse beside a refined patch. Mass: the composite total (RefinedLBM.total_mass)
  over 1,000 steps, within 1e-6 relative. Reflection: the largest deviation from the same run on the
  uniform grid, over the parent nodes outside the patch on the pulse's side, after the wave crossed the
  interface, relative to the incident amplitude at the interface: <= 1 %.
All lattice units (level 0).
"""

import math

import numpy as np

from fidelity.lbm import boundary as bc
from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.tgv import start_populations
from fidelity.lbm.refine import RefinedLBM
from fidelity.lbm.solver import LBMSolver


def _vortex(coords, u0: float, k: float, dim: int, spacing: float):
    """(rho, vel, grad) of the planar vortex at the level-0 coordinates `coords` (per axis), the gradient
    per cell of a level of that spacing."""
    grids = np.meshgrid(*coords, indexing="ij")
    x, y = grids[0], grids[1]
    u, v = -u0 * np.cos(k * x) * np.sin(k * y), u0 * np.sin(k * x) * np.cos(k * y)
    rho = 1 - 0.75 * u0**2 * (np.cos(2 * k * x) + np.cos(2 * k * y))
    ss, cc = u0 * k * np.sin(k * x) * np.sin(k * y), u0 * k * np.cos(k * x) * np.cos(k * y)
    grad = np.zeros(x.shape + (dim, dim))
    grad[..., 0, 0], grad[..., 0, 1], grad[..., 1, 0], grad[..., 1, 1] = ss, cc, -cc, -ss
    vel = np.zeros(x.shape + (dim,))
    vel[..., 0], vel[..., 1] = u, v
    return rho, vel, grad * spacing


def _start(solver, coords, u0, k, spacing):
    rho, vel, grad = _vortex(coords, u0, k, solver.dim, spacing)
    solver.set_populations(start_populations(solver.lattice, rho, vel, grad, solver.tau))


def refined_tgv(n: int, dim: int, nu: float = 0.02, u0: float = 0.04, decay_times: float = 1.0,
                nz: int = 8, move: bool = False) -> tuple[float, float, int]:
    """(L2 velocity difference, kinetic energy ratio, steps) of the refined run against the uniform grid
    of twice the resolution (module doc); move: halfway, both move by one level-0 cell along x (the
    refined one through RefinedLBM.shift, as a moving window: nodes enter the patch from its parent)."""
    lattice = "D2Q9" if dim == 2 else "D3Q19"
    shape = (n, n) if dim == 2 else (n, n, nz)
    lo = tuple([n // 4, n // 4] + ([2] if dim == 3 else []))
    hi = tuple([3 * n // 4 - 1, 3 * n // 4] + ([nz - 3] if dim == 3 else []))
    k = 2 * math.pi / n
    refined = RefinedLBM(shape, lattice=lattice, nu=nu, collision="regularized", smagorinsky=None,
                         patches=[(lo, hi)])
    for level in refined.levels:
        _start(level.solver, level.coordinates(), u0, k, level.spacing)
    refined.sync()
    fine = LBMSolver(tuple(2 * s for s in shape), lattice=lattice, nu=2 * nu, collision="regularized",
                     smagorinsky=None)
    fine.force_box = None
    _start(fine, [np.arange(2 * s) / 2 for s in shape], u0, k, 0.5)
    steps = int(round(decay_times / (2 * nu * k * k)))
    half = steps // 2 if move else steps
    refined.step(half)
    fine.step(2 * half)
    if move:
        refined.shift((1,) + (0,) * (dim - 1))
        fine.shift((2,) + (0,) * (dim - 1))
        refined.step(steps - half)
        fine.step(2 * (steps - half))
    u_fine = fine.velocity()
    diff2 = norm2 = energy = energy_fine = 0.0
    for index, level in enumerate(refined.levels):
        w = refined.weights(index)
        origin = (2 * level.origin).astype(int)
        step = int(round(2 * level.spacing))
        sel = tuple(slice(o, o + step * (s - 1) + 1, step)
                    for o, s in zip(origin, level.solver.shape, strict=True))
        u, ref = level.solver.velocity(), _pad_to(u_fine[sel], level.solver.shape)
        diff2 += float((w * ((u - ref) ** 2).sum(-1)).sum())
        norm2 += float((w * (ref**2).sum(-1)).sum())
        energy += float((w * (u**2).sum(-1)).sum())
        energy_fine += float((w * (ref**2).sum(-1)).sum())
    return math.sqrt(diff2 / norm2), energy / energy_fine, steps


def _pad_to(a: np.ndarray, shape: tuple) -> np.ndarray:
    """a cut or zero-padded to `shape` along the grid axes (a refined level's unused last x layer)."""
    out = np.zeros(tuple(shape) + a.shape[len(shape):])
    sel = tuple(slice(0, min(n, m)) for n, m in zip(shape, a.shape, strict=False))
    out[sel] = a[sel]
    return out


@register("refine_tgv")
def refine_tgv(quick: bool = False, out=None):
    """Taylor-Green vortex with a refined patch against the uniform fine grid (D2Q9; full: also D3Q19)."""
    runs = [(2, 16, 0.5, True)] if quick else [(2, 32, 1.0, False), (2, 32, 1.0, True), (3, 16, 1.0, False)]
    rows = []
    for dim, n, decay, move in runs:
        l2, energy, steps = refined_tgv(n, dim, decay_times=decay, move=move)
        name = f"D{dim}Q{9 if dim == 2 else 19} N={n}, patch 2x, {steps} steps"
        name += ", moved halfway" if move else ""
        rows.append(row("refine_tgv", f"L2 velocity difference vs uniform 2N grid, {name}", 0.0, l2,
                        passed=l2 <= 0.01))
        rows.append(row("refine_tgv", f"kinetic energy / uniform 2N grid, {name}", 1.0, energy, tol=0.01))
    return rows


def pulse_box(steps: int, reflection_until: int = 80, shape=(96, 64), patch=((32, 16), (63, 47))):
    """(largest relative mass change, reflection ratio) of the closed-box pulse (module doc)."""
    walls = bc.Boundaries.all("bounce_back", dim=2)
    amp, sigma, x0, y0, nu = 1e-3, 3.0, 14.0, 32.0, 1e-3

    def rho(coords):
        x, y = np.meshgrid(*coords, indexing="ij")
        return 1 + amp * np.exp(-((x - x0) ** 2 + (y - y0) ** 2) / (2 * sigma**2))

    opts = dict(lattice="D2Q9", nu=nu, collision="regularized", smagorinsky=0.1, boundaries=walls)
    refined = RefinedLBM(shape, patches=[patch], **opts)
    for level in refined.levels:
        level.solver.initialize(rho(level.coordinates()))
    refined.sync()
    uniform = LBMSolver(shape, **opts)
    uniform.force_box = None
    uniform.initialize(rho([np.arange(n) for n in shape]))
    level = refined.levels[1]
    lo, hi = level.lo, level.hi
    upstream = np.zeros(shape, bool)
    upstream[: lo[0]] = True  # parent nodes outside the patch on the pulse's side
    mass0, drift, incident, reflected = refined.total_mass(), 0.0, 0.0, 0.0
    for t in range(1, steps + 1):
        refined.step()
        if t <= reflection_until:
            uniform.step()
            d_uniform = uniform.density() - 1
            incident = max(incident, float(np.abs(d_uniform[lo[0], lo[1] + 1: hi[1]]).max()))
            if t >= 30:  # the incident wave has reached the interface and its front has left the pulse's side
                dev = refined.root.density() - 1 - d_uniform
                reflected = max(reflected, float(np.abs(dev[upstream]).max()))
        if t % 50 == 0 or t == steps:
            drift = max(drift, abs(refined.total_mass() / mass0 - 1))
    return drift, reflected / incident


@register("refine_pulse")
def refine_pulse(quick: bool = False, out=None):
    """Closed box with a refined patch: mass conservation and the reflection of a pressure pulse."""
    steps = 100 if quick else 1000
    drift, reflection = pulse_box(steps)
    return [row("refine_pulse", f"relative mass change over {steps} steps (closed box, refined patch)", 0.0,
                drift, passed=drift <= 1e-6),
            row("refine_pulse", "pulse reflected at the interface / incident amplitude", 0.0, reflection,
                passed=reflection <= 0.01)]
