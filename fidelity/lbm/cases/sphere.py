"""Sphere at Re = 100 in a uniform stream, as an immersed boundary (D3Q19, lattice units).

Box `length` × `width` × `width` diameters, sphere centre `upstream` diameters from the x− face and on
the axis; every face is far field at the free stream (ρ = 1, u = (U, 0, 0)) with an absorbing sponge
(2 D deep at the outlet, D/2 on the others), approximating an unbounded stream. Blockage = sphere
frontal area / box cross-section. The sphere is ramped in over the first 2 convective times (marker
velocity from U to 0) so the start does not ring the box. C_D = F_x / (½ ρ U² π D²/4), averaged over
the last 20 % of `duration` (convective times t U / D); reference 1.09 (issue 3; Schiller–Naumann
1.087). History: out/sphere_re<Re>_n<resolution>.csv.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fidelity.lbm import boundary as bc
from fidelity.lbm import geometry
from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.ib_flow import ramp_in, run_with_forces, tail_mean, write_history
from fidelity.lbm.immersed import ImmersedBoundary
from fidelity.lbm.solver import LBMSolver

REFERENCE_CD, TOLERANCE = 1.09, 0.05


def measure(resolution: int, re: float, duration: float, length: float, width: float, upstream: float,
            u: float, retraction: float, out: Path) -> tuple[float, float]:
    """C_D (tail mean) and blockage of one run; writes the history."""
    d = float(resolution)
    shape = tuple(int(round(v * d)) for v in (length, width, width))
    faces = {name: bc.Face("far_field", sponge=int(round(d / 2))) for name in bc.face_names(3)}
    faces["x+"] = bc.Face("far_field", sponge=int(round(2 * d)))
    solver = LBMSolver(shape, lattice="D3Q19", nu=u * d / re, collision="regularized", smagorinsky=None,
                       boundaries=bc.Boundaries(faces=faces, ambient_u=(u, 0.0, 0.0)))
    solver.initialize(1.0, np.broadcast_to(np.array([u, 0.0, 0.0]), shape + (3,)))
    centre = (upstream * d, (shape[1] - 1) / 2, (shape[2] - 1) / 2)
    markers = geometry.sphere(centre, d / 2, 1.0, retraction=retraction)
    ib = ImmersedBoundary(solver, markers)
    steps = int(round(duration * d / u))
    move = ramp_in(ib, np.tile([u, 0.0, 0.0], (len(markers), 1)), int(round(2 * d / u)))
    n, coeff = run_with_forces(solver, ib, steps, 0.5 * u * u * math.pi * d * d / 4,
                               every=max(1, steps // 1000), move=move)
    write_history(Path(out) / f"sphere_re{re:g}_n{resolution}.csv",
                  {"t_U_over_D": n * u / d, "C_D": coeff[:, 0], "C_Fy": coeff[:, 1], "C_Fz": coeff[:, 2]})
    return float(tail_mean(coeff, 0.2)[0]), math.pi / 4 / width**2


def extrapolate(resolutions, values) -> tuple[float, float]:
    """C(∞) and order p of C(N) = C(∞) + a N^-p through three (resolution, value) points (nan if not
    monotone)."""
    (n1, n2, n3), (c1, c2, c3) = resolutions, values
    if (c1 - c2) * (c2 - c3) <= 0:
        return float("nan"), float("nan")
    target = (c1 - c2) / (c2 - c3)

    def ratio(p):
        return (n1**-p - n2**-p) / (n2**-p - n3**-p)

    lo, hi = 0.05, 6.0
    for _ in range(100):  # ratio(p) is monotone in p
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (ratio(mid) - target) * (ratio(lo) - target) > 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    a = (c2 - c3) / (n2**-p - n3**-p)
    return float(c3 - a * n3**-p), float(p)


FULL_RESOLUTIONS, QUICK_RESOLUTION = (12, 16, 24), 6  # 24 cells/D: 10.6 M cells, ~15 min on 2 cores
# Quick tolerance (6 cells/D, 7 D × 4 D × 4 D box): in that box C_D was +50 % at 6 cells/D, +28 % at 10,
# +23 % at 16; about half of it is the small box (at 8 cells/D: 1.455 in 7x4x4 D, 1.282 in 10x6x6 D, 1.243
# in 12x8x8 D), the rest the coarse grid (boundary layer δ ≈ D/√Re ≈ 0.6 cells) and the diffuse
# interface. Allowed: 60 %, the measured 6-cell error plus a margin for the shorter run.
QUICK_TOLERANCE = 0.6


@register("sphere")
def run(quick: bool, out: Path, re: float = 100, resolution: int | None = None, duration: float | None = None,
        u: float = 0.06, retraction: float = geometry.BREUGEM_RETRACTION) -> list[dict]:
    """quick: 6 cells/D for 8 D/U in a 7 D × 4 D × 4 D box; full: 12, 16 and 24 cells/D for 10 D/U in
    12 D × 8 D × 8 D (at 8 cells/D the 10 D/U mean is 0.3 % above the 12 D/U one)."""
    resolutions = [int(resolution)] if resolution else [QUICK_RESOLUTION] if quick else list(FULL_RESOLUTIONS)
    duration = float(duration or (8.0 if quick else 10.0))
    length, width, upstream = (7.0, 4.0, 2.0) if quick else (12.0, 8.0, 4.0)
    results = [measure(n, re, duration, length, width, upstream, u, retraction, out) for n in resolutions]
    cds, blockage = [r[0] for r in results], results[0][1]
    trend = ", ".join(f"N={n}: {c:.4f}" for n, c in zip(resolutions, cds, strict=True))
    note = (f"blockage {blockage:.1%} (far-field faces with sponges), box {length:g}x{width:g}x{width:g} D, "
            f"mean over the last 20% of {duration:g} D/U; {trend}")
    quick_row = quick and resolutions == [QUICK_RESOLUTION]
    rows = [row("sphere", f"C_D sphere Re={re:g} ({resolutions[-1]} cells/D)", REFERENCE_CD, cds[-1],
                tol=QUICK_TOLERANCE if quick_row else TOLERANCE, note=note)]
    if len(resolutions) == 3:
        c_inf, order = extrapolate(resolutions, cds)
        rows.append(row("sphere", f"C_D sphere Re={re:g}, extrapolated N->inf", REFERENCE_CD, c_inf,
                        tol=TOLERANCE,
                        note=f"C(N) = C_inf + a N^-p through {trend}; observed order p = {order:.2f}; "
                             "same box and blockage"))
    return rows
