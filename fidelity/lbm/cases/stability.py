"""Stability at water viscosity: 3-D decaying Taylor-Green vortex at lattice viscosity 1e-5.

u = U sin x cos y cos z, v = -U cos x sin y cos z, w = 0 (x = 2 pi i / N) on an N^3 periodic D3Q19 box
with the production collision (regularized + Smagorinsky C = 0.1), Re = U N / nu = 3.2e5 at N = 64.
Pass: the run completes its steps without LBMDivergenceError and the kinetic energy, sampled every
`every` steps, never increases. Lattice units.
"""

import math

import numpy as np

from fidelity.lbm.cases import register, row
from fidelity.lbm.solver import LBMDivergenceError, LBMSolver


def taylor_green_3d(n: int, u0: float) -> tuple[np.ndarray, np.ndarray]:
    """Density (n, n, n) and velocity (n, n, n, 3) of the classic 3-D Taylor-Green vortex, with its
    pressure p = U^2/16 (cos 2x + cos 2y)(cos 2z + 2), rho = 1 + 3 p (no start-up sound waves)."""
    k = 2 * math.pi / n
    x, y, z = np.meshgrid(*(k * np.arange(n),) * 3, indexing="ij")
    vel = np.stack([u0 * np.sin(x) * np.cos(y) * np.cos(z), -u0 * np.cos(x) * np.sin(y) * np.cos(z),
                    np.zeros_like(x)], axis=-1)
    p = u0**2 / 16 * (np.cos(2 * x) + np.cos(2 * y)) * (np.cos(2 * z) + 2)
    return 1 + 3 * p, vel


@register("stability")
def stability(quick: bool = False, out=None, n: int | None = None, steps: int | None = None,
              nu: float = 1e-5, smagorinsky: float = 0.1, u0: float = 0.05):
    """Run the vortex (full: 64^3, 5000 steps; quick: 16^3, 400 steps) and check KE decays monotonically."""
    n = n or (16 if quick else 64)
    steps = steps or (400 if quick else 5000)
    every = max(steps // 50, 1)
    solver = LBMSolver((n, n, n), lattice="D3Q19", nu=nu, collision="regularized", smagorinsky=smagorinsky,
                       check_every=every)
    solver.force_box = None
    solver.initialize(*taylor_green_3d(n, u0))
    energy = [0.5 * float(np.sum(solver.velocity() ** 2))]
    note = ""
    try:
        while solver.steps < steps:
            solver.step(every)
            energy.append(0.5 * float(np.sum(solver.velocity() ** 2)))
    except LBMDivergenceError as err:
        note = str(err)
    e = np.array(energy)
    rise = float(np.max(np.diff(e) / e[:-1])) if len(e) > 1 else float("nan")
    label = f"N={n}, nu={nu:g}, C={smagorinsky}"
    if out is not None:
        np.savetxt(f"{out}/stability_energy{'_quick' if quick else ''}.txt", e, header="KE every "
                   f"{every} steps, lattice units")
    return [row("stability", f"steps without divergence, {label}", steps, solver.steps,
                passed=solver.steps >= steps and not note, note=note),
            row("stability", f"largest relative KE increase between samples, {label}", 0.0, rise,
                passed=rise <= 0.0, note=f"KE(end)/KE(0) = {e[-1] / e[0]:.4f}")]
