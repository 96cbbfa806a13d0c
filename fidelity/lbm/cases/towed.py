"""Moving-body check: a cylinder towed through still fluid against the same cylinder fixed in a stream.

Both runs (D2Q9, lattice units) use the same box: `length` × `height` diameters, free-slip walls at
y = −½ and ny − ½ (Galilean invariant along x), far-field faces at x with a sponge, Re = U D / ν.
- fixed: cylinder at rest 10 D from the x− face, fluid and far field moving at +U, started impulsively;
- towed: fluid and far field at rest, cylinder started impulsively at −U from 10 D + `travel` and
  ending, like the fixed one, 10 D from the x− face (markers move every step).
The two are the same flow seen from two frames, except for the moving discretisation and the faces.
C_D = F_x / (½ ρ U² D) is averaged over the same window of convective time t U / D for both; the
towed value must be within 3 % of the fixed one. Histories go to out/towed_<run>_n<resolution>.csv.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fidelity.lbm import boundary as bc
from fidelity.lbm import geometry
from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.ib_flow import run_with_forces, write_history
from fidelity.lbm.immersed import ImmersedBoundary
from fidelity.lbm.solver import LBMSolver

TOLERANCE = 0.03  # issue 3: towed C_D within 3 % of the fixed body's


def cylinder_run(towed: bool, resolution: int, re: float, length: float, height: float, travel: float,
                 u: float, retraction: float, sponge: int) -> tuple[np.ndarray, np.ndarray]:
    """Convective times t U / D and C_D(t) of one run."""
    d = float(resolution)
    shape = (int(round(length * d)), int(round(height * d)))
    ambient = (0.0, 0.0) if towed else (u, 0.0)
    faces = {"x-": bc.Face("far_field", sponge=sponge), "x+": bc.Face("far_field", sponge=sponge),
             "y-": "free_slip", "y+": "free_slip"}
    solver = LBMSolver(shape, lattice="D2Q9", nu=u * d / re, collision="regularized", smagorinsky=None,
                       boundaries=bc.Boundaries(faces=faces, ambient_u=ambient))
    solver.initialize(1.0, np.broadcast_to(np.array(ambient), shape + (2,)))
    x0 = (10 + travel) * d if towed else 10 * d  # both end 10 D from the x- face
    circle = geometry.circle((x0, (shape[1] - 1) / 2), d / 2, 1.0, retraction=retraction)
    velocity = np.tile([-u if towed else 0.0, 0.0], (len(circle), 1))
    ib = ImmersedBoundary(solver, circle, velocities=velocity)
    steps = int(round(travel * d / u))

    def move(n: int) -> None:
        ib.set_markers(circle.positions + [-u * (n - 1), 0.0], velocity)

    n, coeff = run_with_forces(solver, ib, steps, 0.5 * u * u * d, every=max(1, steps // 2000),
                               move=move if towed else None)
    return n * u / d, coeff[:, 0]


@register("towed")
def run(quick: bool, out: Path, re: float = 20, resolution: int | None = None, travel: float | None = None,
        u: float | None = None, retraction: float = geometry.BREUGEM_RETRACTION) -> list[dict]:
    """Towed vs fixed cylinder at the same Re and resolution; C_D averaged over the last quarter of travel.

    quick: 8 cells/D, U = 0.08, 10 D travel in a 22 D × 12 D box; full: 16 cells/D, U = 0.05, 20 D travel
    in 32 D × 20 D. The quick tolerance is the full one (3 %): the quick pair agreed to 0.1 %.
    """
    resolution = int(resolution or (8 if quick else 16))
    travel = float(travel or (10.0 if quick else 20.0))
    u = float(u or (0.08 if quick else 0.05))
    length, height = (travel + 12.0, 12.0) if quick else (travel + 12.0, 20.0)
    sponge = max(4, resolution)
    cds = {}
    for name in ("fixed", "towed"):
        t, cd = cylinder_run(name == "towed", resolution, re, length, height, travel, u, retraction, sponge)
        write_history(Path(out) / f"towed_{name}_n{resolution}.csv", {"t_U_over_D": t, "C_D": cd})
        cds[name] = cd[t >= 0.75 * travel].mean()
    return [row("towed", f"C_D towed / fixed cylinder Re={re:g} ({resolution} cells/D)", cds["fixed"],
                cds["towed"], tol=TOLERANCE,
                note=f"fixed C_D {cds['fixed']:.4f}, towed {cds['towed']:.4f}, mean over t U/D in "
                     f"[{0.75 * travel:g}, {travel:g}]; box {length:g} D x {height:g} D, free-slip walls "
                     f"(blockage {1 / height:.1%})")]
