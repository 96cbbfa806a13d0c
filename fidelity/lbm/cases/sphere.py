"""Sphere at Re = 100 in a uniform stream, as an immersed boundary (D3Q19, lattice units).

Box `length` × `width` × `width` diameters, sphere centre `upstream` diameters from the x− face and on
the axis; every face is far field at the free stream (ρ = 1, u = (U, 0, 0)) with an absorbing sponge
(2 D deep at the outlet, D/2 on the others), approximating an unbounded stream. Blockage = sphere
frontal area / box cross-section. The sphere is ramped in over the first 2 convective times (marker
velocity from U to 0) so the start does not ring the box. C_D = F_x / (½ ρ U² π D²/4), averaged over
the last 20 % of `duration` (convective times t U / D); reference 1.09 (issue 3; Schiller–Naumann
1.087). History: out/sphere_re<Re>_n<resolution>.csv.

`sphere_refined`: the same stream with the sphere inside nested refined boxes (`RefinedLBM`, each level
2x finer in space and time, the same lattice speed U on every level); the box, its faces and sponges are
on the coarsest level, the immersed boundary and the force on the finest. History:
out/sphere_refined_re<Re>_n<resolution>.csv (resolution: cells per D at the sphere).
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
from fidelity.lbm.refine import RefinedLBM, round_patch

REFERENCE_CD, TOLERANCE = 1.09, 0.05


def measure(resolution: int, re: float, duration: float, length: float, width: float, upstream: float,
            u: float, retraction: float, out: Path, boxes=()) -> tuple[float, float]:
    """C_D (tail mean) and blockage of one run; writes the history.

    resolution: cells per D at the sphere. boxes: refined boxes ((lo), (hi)) in D from the sphere centre,
    outermost first, each level 2x finer than its parent (`RefinedLBM`, acoustic scaling: the lattice
    speed u is the same on every level); the box, its faces and sponges then have resolution /
    2^len(boxes) cells per D and the sphere lives on the finest level. No boxes: the uniform grid.
    """
    if resolution % 2 ** len(boxes):
        raise ValueError(f"resolution {resolution} must be a multiple of 2^{len(boxes)} (one per box)")
    d0 = resolution / 2 ** len(boxes)  # cells per D of level 0
    shape = tuple(int(round(v * d0)) for v in (length, width, width))
    faces = {name: bc.Face("far_field", sponge=int(round(d0 / 2))) for name in bc.face_names(3)}
    faces["x+"] = bc.Face("far_field", sponge=int(round(2 * d0)))
    centre = np.array([upstream * d0, (shape[1] - 1) / 2, (shape[2] - 1) / 2])  # level-0 cells
    fluid = RefinedLBM(shape, lattice="D3Q19", nu=u * d0 / re, collision="regularized", smagorinsky=None,
                       boundaries=bc.Boundaries(faces=faces, ambient_u=(u, 0.0, 0.0)),
                       patches=refined_patches(centre, d0, boxes))
    for level in fluid.levels:
        level.solver.initialize(1.0, np.broadcast_to(np.array([u, 0.0, 0.0]), level.solver.shape + (3,)))
    fluid.sync()
    finest = fluid.levels[-1]
    markers = geometry.sphere((centre - finest.origin) / finest.spacing, resolution / 2, 1.0,
                              retraction=retraction)
    ib = ImmersedBoundary(fluid.finest, markers)
    per = 2 ** len(boxes)  # finest steps per level-0 step
    steps = per * int(round(duration * d0 / u))
    move = ramp_in(ib, np.tile([u, 0.0, 0.0], (len(markers), 1)), int(round(2 * resolution / u)))
    n, coeff = run_with_forces(fluid, ib, steps, 0.5 * u * u * math.pi * resolution**2 / 4,
                               every=per * max(1, steps // (1000 * per)), move=move)
    name = "sphere_refined" if boxes else "sphere"
    write_history(Path(out) / f"{name}_re{re:g}_n{resolution}.csv",
                  {"t_U_over_D": n * u / resolution, "C_D": coeff[:, 0], "C_Fy": coeff[:, 1],
                   "C_Fz": coeff[:, 2]})
    return float(tail_mean(coeff, 0.2)[0]), math.pi / 4 / width**2


def refined_patches(centre: np.ndarray, d0: float, boxes) -> list:
    """`RefinedLBM` patches, each in its parent's cells, of the boxes (D from `centre`, level-0 cells at
    d0 cells per D), widened outwards to whole cells (x as `round_patch`)."""
    out, origin, spacing = [], np.zeros(3), 1.0
    for lo, hi in boxes:
        lo = np.floor((centre + d0 * np.asarray(lo) - origin) / spacing).astype(int)
        hi = np.ceil((centre + d0 * np.asarray(hi) - origin) / spacing).astype(int)
        lo, hi = round_patch(lo, hi)
        out.append((lo, hi))
        origin, spacing = origin + spacing * np.asarray(lo), spacing / 2
    return out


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


# sphere_refined: level 0 has FAR_RESOLUTION cells per D in a 24 D × 16 D × 16 D box (sphere 8 D from the
# inlet, blockage 0.3 %); each box of BOXES (D from the sphere centre, outermost first) doubles it, as many
# as `resolution` needs: the wake, the sphere and its near wake (recirculation ≈ 1.4 D behind the centre),
# the sphere. Measured (regularized, Breugem retraction; wall time on 2 shared cores): C_D 1.1197 at
# 6/12/24 cells/D over 10 D/U (+2.7 %, 9 min) and 1.1090 at 6/12/24/48 (+1.7 %, 22 min); C_D still fell by
# ≈ 0.3 % per D/U at 10 D/U, 0.04 % at 16, so the case runs 16 D/U: 1.1116 at 6/12/24 (+2.0 %, 9 min; about
# 0.1 % above steady). In the uniform case's 12 x 8 x 8 D box, BOXES[1] alone (12/24 cells/D, 10 D/U) gave
# 1.1405, 0.07 % from that box's uniform 24-cells/D grid (1.1414): the refinement costs no accuracy, and
# the larger box removes ≈ 1.9 % of the bias.
FAR_RESOLUTION, REFINED_RESOLUTION, REFINED_TOLERANCE = 6, 24, 0.03  # tolerance: issue 13
BOXES = (((-3.0, -3.0, -3.0), (8.0, 3.0, 3.0)), ((-1.5, -1.5, -1.5), (4.0, 1.5, 1.5)),
         ((-0.9, -0.9, -0.9), (2.0, 0.9, 0.9)))
# Quick (tests): QUICK_RESOLUTION cells/D in QUICK_BOX, half of it in a 7 D × 5 D × 5 D box, 6 D/U, and the
# uniform grid of the same spacing in the same box. Measured: C_D 1.519 (+39 %; the uniform grid 1.555,
# +43 %: the small box and the coarse grid, see QUICK_TOLERANCE), refined / uniform −2.3 % (3 cells per D
# outside the box). Allowed: 50 % against 1.09 and 4 % against the uniform grid, the measured errors plus
# a margin.
QUICK_BOX = ((-1.25, -1.25, -1.25), (2.0, 1.25, 1.25))
QUICK_REFINED_TOLERANCE, QUICK_AGREEMENT = 0.5, 0.04


@register("sphere_refined")
def run_refined(quick: bool, out: Path, re: float = 100, resolution: int | None = None,
                duration: float | None = None, u: float = 0.06,
                retraction: float = geometry.BREUGEM_RETRACTION) -> list[dict]:
    """The sphere in refined boxes: C_D at `resolution` cells per D at the sphere (full: 24, levels of
    6 / 12 / 24 cells per D, 16 D/U) within 3 % of 1.09; quick: 6 cells/D in QUICK_BOX and 3 outside,
    6 D/U, and C_D against the uniform grid of the same spacing."""
    n = int(resolution or (QUICK_RESOLUTION if quick else REFINED_RESOLUTION))
    duration = float(duration or (6.0 if quick else 16.0))
    if quick:
        boxes, (length, width, upstream) = [QUICK_BOX], (7.0, 5.0, 2.0)
    else:
        levels = int(round(math.log2(n / FAR_RESOLUTION)))
        if n != FAR_RESOLUTION * 2**levels or not 1 <= levels <= len(BOXES):
            raise ValueError(f"resolution {n} must be {FAR_RESOLUTION} times 2, 4 or 8 (one level per box)")
        boxes, (length, width, upstream) = BOXES[:levels], (24.0, 16.0, 8.0)
    cd, blockage = measure(n, re, duration, length, width, upstream, u, retraction, out, boxes=boxes)
    spacing = "/".join(str(n >> k) for k in range(len(boxes), -1, -1))  # level 0 first
    note = (f"blockage {blockage:.1%} (far-field faces with sponges), box {length:g}x{width:g}x{width:g} D, "
            f"{spacing} cells/D from the box to the sphere, refined boxes {boxes} D from the centre; mean "
            f"over the last 20% of {duration:g} D/U")
    name = f"C_D sphere Re={re:g}, refined box ({n} cells/D at the sphere, {n >> len(boxes)} far)"
    if not quick:
        return [row("sphere_refined", name, REFERENCE_CD, cd, tol=REFINED_TOLERANCE, note=note)]
    cd_uniform, _ = measure(n, re, duration, length, width, upstream, u, retraction, out)
    return [row("sphere_refined", f"{name}, quick", REFERENCE_CD, cd, tol=QUICK_REFINED_TOLERANCE, note=note),
            row("sphere_refined", f"{name} / uniform {n} cells/D, quick", cd_uniform, cd, tol=QUICK_AGREEMENT,
                note=f"same box and duration; uniform C_D {cd_uniform:.4f}")]
