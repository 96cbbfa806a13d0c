"""Lateral added mass of the straight fish (issue 13): the diffuse interface's extra fluid, by spacing.

The straight rigid fish, head along +x, starts at rest in still water and is moved sideways (+y) at a
constant acceleration `accel` for `duration` s: its root velocity is re-imposed before every physics step
(like the tow of `fish_towed`), joint targets 0. The fluid's force on it (`fluid_wrench`, the immersed
boundary's reaction plus the fluid inside the skin, summed over the links) is then
    F_y(t) = -m_a * accel - c * v(t) |v(t)|,   v(t) = accel * t,
added mass m_a (kg) plus a quadratic drag; both are fitted by least squares over the second half of the
run (the first half lets the weakly compressible lattice fluid set up the potential flow: sound crosses
the body's height in about 0.02 s at these lattice speeds). Reference: slender-body (strip) theory,
sum over the body of rho * pi * h(s)^2 ds, h the local half-height of the section (the caudal fin's
half-span over the fin), in unbounded fluid: `fidelity.fluid_config.lateral_added_mass`. Strip theory
neglects the flow round the ends, which lowers a body of this aspect ratio's added mass (length / height
2.3), and the tank's free-slip floor and top, 0.18 m above and below the fish's edges, raise it; the row
says how far the measured value is, per near-body spacing, so that an added mass that shrinks with the
cell shows the diffuse interface's extra layer of fluid. Pass: within 15 % (the issue's tolerance).
Histories go to out/fish_added_mass_<preset>_r<retraction>.csv.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fidelity.body import N_JOINTS
from fidelity.fluid_config import lateral_added_mass
from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.ib_flow import write_history
from fidelity.lbm.physics import BODY_BEFORE_SHARP, LBMFishPhysics

TOLERANCE = 0.15


def accelerate(preset: str, accel: float, duration: float, **options) -> dict[str, np.ndarray]:
    """Time (s), imposed lateral velocity (m/s) and the fluid's lateral force (N), every physics step;
    `options`: LBMConfig fields on top of the preset and the body of the case's rows (BODY_BEFORE_SHARP)."""
    from fidelity.lbm import runtime

    fish = LBMFishPhysics(preset, control_dt=0.004, physics_dt=0.004, arch=runtime.requested_arch(),
                          **{**BODY_BEFORE_SHARP, **options})
    zero = np.zeros(N_JOINTS)
    n = int(round(duration / fish.physics_dt))
    t, v, force = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        t[k], v[k] = k * fish.physics_dt, accel * k * fish.physics_dt
        fish.data.qvel[:3] = (0.0, v[k], 0.0)  # re-imposed: mj_step integrates the fluid force into it
        fish.step(zero)
        force[k] = fish.fluid_wrench[:, 1].sum()
    theory = float(lateral_added_mass(fish.model, fish.config.rho).sum())
    fish.close()
    return {"t": t, "v": v, "force": force, "theory": theory}


def fit(history: dict[str, np.ndarray], accel: float) -> tuple[float, float]:
    """Added mass (kg) and quadratic drag coefficient c (kg/m) of F = -m_a accel - c v|v|, second half."""
    late = history["t"] >= 0.5 * history["t"][-1]
    v = history["v"][late]
    design = np.column_stack([np.full(v.size, -accel), -v * np.abs(v)])
    (mass, drag), *_ = np.linalg.lstsq(design, history["force"][late], rcond=None)
    return float(mass), float(drag)


@register("fish_added_mass")
def added_mass(quick: bool, out: Path, presets: str | None = None, accel: float = 1.0,
               duration: float = 0.1, retraction: float = 0.0) -> list[dict]:
    """quick: "cpu" (dx 0.02 m) and "refined" (0.01 m near the body); full: also refined2 (0.005 m) and
    refined3 (0.0025 m). `presets`: comma-separated names of physics.RESOLUTIONS; `retraction`: the
    markers' retraction in near-body cells (LBMConfig.retraction)."""
    names = presets.split(",") if presets else (["cpu", "refined"] if quick else
                                                ["cpu", "refined", "refined2", "refined3"])
    rows = []
    for preset in names:
        history = accelerate(preset, accel, duration, retraction=retraction)
        mass, drag = fit(history, accel)
        write_history(Path(out) / f"fish_added_mass_{preset}_r{retraction:g}.csv",
                      {k: history[k] for k in ("t", "v", "force")})
        rows.append(row("fish_added_mass", f"lateral added mass (kg), {preset}", history["theory"], mass,
                        tol=TOLERANCE, note=f"accel {accel:g} m/s^2 for {duration:g} s; retraction "
                                            f"{retraction:g} cells; fitted drag "
                                            f"c = {drag:.3g} kg/m; reference: strip theory rho pi h^2"))
    return rows
