"""Schäfer & Turek (1996) cylinder benchmark, cylinder as an immersed boundary (D2Q9).

Channel [0, 2.2] × [0, 0.41] m with no-slip walls, cylinder D = 0.1 m centred at (0.2, 0.2) m, parabolic
inflow of mean speed U = Re ν / D (ν = 1e-3 m²/s; Re = 20 is test 2D-1 with U_max = 0.3 m/s, Re = 100 is
2D-2), pressure outlet. C_D = 2 F_x / (ρ U² D), C_L = 2 F_y / (ρ U² D), per unit depth.

Grid: cell (i, j) is centred at ((i + ½) dx, (j + ½) dx) m, so the halfway bounce-back walls lie exactly
on y = 0 and y = 0.41 and the inlet on x = 0. `resolution` is cells per D; the lattice mean speed is
`u_lattice` (acoustic scaling: Mach fixed, τ grows with resolution).

Markers: circle with spacing ≈ dx, retracted inwards by `retraction`·dx (default 0.3, Breugem 2012)
to compensate the thickening of a diffuse-interface body; not tuned to this benchmark.

Start: the channel holds the inflow profile everywhere and the cylinder is ramped in over `ramp`
seconds (its marker velocity goes smoothly from the local inflow velocity to 0): an impulsive start
rings the channel's weakly damped acoustic modes (inlet and outlet both reflect) for many seconds.

Re = 20: C_D and C_L are averaged over the last 20 % of `duration`; Re = 100: max C_D, max C_L and the
Strouhal number of the lift over the second half. The full C_D(t), C_L(t) history of every run is
written to out/cylinder_re<Re>_n<resolution>.csv.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fidelity.lbm import boundary as bc
from fidelity.lbm import geometry
from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.ib_flow import ramp_in, run_with_forces, tail_mean, write_history
from fidelity.lbm.immersed import ImmersedBoundary
from fidelity.lbm.refine import RefinedLBM
from fidelity.lbm.solver import LBMSolver
from fidelity.lbm.units import Units

H, LENGTH, D, XC, YC, NU = 0.41, 2.2, 0.1, 0.2, 0.2, 1.0e-3
# Schäfer & Turek (1996): reference value and accepted band per quantity
REFERENCE = {
    20: {"C_D": (5.5795, 5.50, 5.66), "C_L": (0.01062, 0.0095, 0.0117)},   # 2D-1 (bands of issue 3)
    100: {"C_D max": (3.23, 3.22, 3.24), "C_L max": (1.0, 0.99, 1.01), "St": (0.30, 0.295, 0.305)},  # 2D-2
}
FULL_RESOLUTIONS = (10, 20, 40)
QUICK_RESOLUTION, QUICK_DURATION = 10, 3.5
# Quick run (10 cells/D, Re = 20): relative tolerances from the measured trend, not from the quick result.
# Full runs (8 s) gave C_D +4.5 % / +1.4 % / +0.35 % at 10 / 20 / 40 cells/D (order ≈ 1.7-2) and C_L
# +27 % / +2.3 % / −1.8 % (the coarse lift is a small difference of large pressure forces). Allowed at
# 10 cells/D: the measured error plus about half of it again, for the shorter run (3.5 s) and the residual
# acoustic ringing of the channel (≈ ±0.5 % in C_D). The lift still rings by ±50 % of its tiny value at
# 3.5 s (C_L 0.006 there, 0.0135 at 8 s), so the quick run checks C_D only; C_L is checked in full runs.
QUICK_TOLERANCE = {"C_D": 0.07}
PATCH = ((0.08, 0.04), (0.60, 0.37))  # m: the refined box of cylinder_refined (cylinder and near wake)


def _channel_setup(resolution: int, re: float, u_lattice: float):
    """Units, grid shape, faces and inflow profile (ny, 2) of the channel at `resolution` cells per D."""
    if resolution < 4 or (resolution * 41) % 10:
        raise ValueError(f"resolution {resolution} cells per D must be >= 4 and make 0.41 m a whole number "
                         "of cells (a multiple of 10 works)")
    dx = D / resolution
    u_mean = re * NU / D
    units = Units.from_speed(dx, u_mean, lattice_speed=u_lattice, nu=NU, rho=1.0)
    units.check_mach(1.5 * u_mean)
    shape = (round(LENGTH / dx), round(H / dx))
    profile = np.zeros((shape[1], 2))
    profile[:, 0] = inflow(units, (np.arange(shape[1]) + 0.5) * dx, u_mean)
    faces = {"x-": bc.Face("velocity_inlet"), "x+": bc.Face("outflow"),
             "y-": "bounce_back", "y+": "bounce_back"}
    return units, shape, bc.Boundaries(faces=faces), profile


def inflow(units: Units, y: np.ndarray, u_mean: float) -> np.ndarray:
    """Parabolic inflow speed (lattice units) at heights y (m)."""
    return units.velocity_to_lattice(1.5 * u_mean) * 4 * y * (H - y) / H**2


def channel(resolution: int, re: float, u_lattice: float, retraction: float, kernel: str, iterations: int,
            collision: str):
    """Solver, immersed boundary, units, coefficient scale (½ ρ U² D, lattice) and the marker's inflow
    velocities (n, 2)."""
    units, shape, faces, profile = _channel_setup(resolution, re, u_lattice)
    solver = LBMSolver(shape, lattice="D2Q9", nu=units.nu_lattice, collision=collision, smagorinsky=None,
                       boundaries=faces)
    solver.set_wall_velocity("x-", profile)
    solver.initialize(1.0, np.broadcast_to(profile, shape + (2,)))
    centre = (XC / units.dx - 0.5, YC / units.dx - 0.5)
    markers = geometry.circle(centre, resolution / 2, 1.0, retraction=retraction)
    ib = ImmersedBoundary(solver, markers, kernel=kernel, iterations=iterations)
    rows_y = np.clip(np.round(ib.positions[:, 1]).astype(int), 0, len(profile) - 1)
    scale = 0.5 * units.velocity_to_lattice(re * NU / D) ** 2 * resolution
    return solver, ib, units, scale, profile[rows_y]


def refined_channel(resolution: int, re: float, u_lattice: float, retraction: float, kernel: str,
                    iterations: int, collision: str):
    """As `channel`, with the channel at resolution / 2 cells per D and the cylinder and its near wake
    (PATCH) in a refined patch at `resolution`, where the immersed boundary lives; units and scale are the
    patch's. Returns (RefinedLBM, ib, units, scale, marker inflow velocities)."""
    units, shape, faces, profile = _channel_setup(resolution // 2, re, u_lattice)
    dx = units.dx
    lo = tuple(int(round(v / dx)) for v in PATCH[0])
    hi = tuple(int(round(v / dx)) for v in PATCH[1])
    fluid = RefinedLBM(shape, lattice="D2Q9", nu=units.nu_lattice, collision=collision, smagorinsky=None,
                       boundaries=faces, patches=[(lo, hi)])
    fluid.root.set_wall_velocity("x-", profile)
    u_mean = re * NU / D
    for level in fluid.levels:
        y = (level.coordinates()[1] + 0.5) * dx
        vel = np.zeros(level.solver.shape + (2,))
        vel[..., 0] = inflow(units, y, u_mean)[None, :]
        level.solver.initialize(1.0, vel)
    fluid.sync()
    fine = Units(dx=dx / 2, dt=units.dt / 2, nu=NU, rho=1.0)
    centre = (2 * (XC / dx - 0.5 - lo[0]), 2 * (YC / dx - 0.5 - lo[1]))
    markers = geometry.circle(centre, resolution / 2, 1.0, retraction=retraction)
    ib = ImmersedBoundary(fluid.finest, markers, kernel=kernel, iterations=iterations)
    y_markers = (lo[1] + ib.positions[:, 1] / 2 + 0.5) * dx
    start = np.stack([inflow(units, y_markers, u_mean), np.zeros(len(y_markers))], axis=1)
    scale = 0.5 * fine.velocity_to_lattice(u_mean) ** 2 * resolution
    return fluid, ib, fine, scale, start


def strouhal(t: np.ndarray, signal: np.ndarray, u: float, d: float) -> float:
    """f d / u from the mean period between upward zero crossings of signal − mean (nan if < 2)."""
    s = signal - signal.mean()
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    if len(up) < 3:
        return float("nan")
    tc = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    return float(d / (u * np.mean(np.diff(tc))))


def measure(resolution: int, re: float, duration: float, out: Path, u_lattice: float = 0.04,
            retraction: float = geometry.BREUGEM_RETRACTION, kernel: str = "roma3", iterations: int = 3,
            collision: str = "regularized", ramp: float = 2.0, refined: bool = False) -> dict:
    """Run one resolution (refined: `resolution` in a patch around the cylinder, half of it elsewhere);
    returns the measured quantities and writes the force history."""
    build = refined_channel if refined else channel
    fluid, ib, units, scale, start = build(resolution, re, u_lattice, retraction, kernel, iterations,
                                           collision)
    per = 2 if refined else 1  # finest steps per level-0 step
    steps = per * units.steps(duration / per)
    move = ramp_in(ib, start, units.steps(ramp))  # from the local inflow velocity to rest
    every = per * max(1, steps // (1000 * per))
    n, coeff = run_with_forces(fluid, ib, steps, scale, every=every, move=move)
    t = n * units.dt
    write_history(Path(out) / f"cylinder{'_refined' if refined else ''}_re{re:g}_n{resolution}.csv",
                  {"t_s": t, "C_D": coeff[:, 0], "C_L": coeff[:, 1]})
    if re == 20:
        cd, cl = tail_mean(coeff, 0.2)
        return {"C_D": cd, "C_L": cl}
    half = t >= t[-1] / 2
    return {"C_D max": coeff[half, 0].max(), "C_L max": coeff[half, 1].max(),
            "St": strouhal(t[half], coeff[half, 1], re * NU / D, D)}


@register("cylinder_refined")
def run_refined(quick: bool, out: Path, duration: float | None = None, resolution: int | None = None,
                **options) -> list[dict]:
    """Schäfer–Turek 2D-1 with the cylinder in a refined patch (PATCH, `resolution` cells per D; the
    channel at half of it) against the uniform grid at `resolution`: C_D in the accepted band (full runs)
    and within 1 % of the uniform grid's."""
    n = int(resolution or (QUICK_RESOLUTION * 2 if quick else FULL_RESOLUTIONS[-1]))
    duration = duration or (QUICK_DURATION if quick else 8.0)
    cd = measure(n, 20, duration, out, refined=True, **options)["C_D"]
    cd_uniform = measure(n, 20, duration, out, **options)["C_D"]
    ref, lo, hi = REFERENCE[20]["C_D"]
    name = f"C_D Re=20, cylinder in a {n} cells/D patch, channel {n // 2}"
    rows = [row("cylinder_refined", f"{name} / uniform {n} cells/D ({duration:g} s)", cd_uniform, cd,
                tol=0.01)]
    if not quick:
        rows.append(row("cylinder_refined", name, ref, cd, passed=bool(lo <= cd <= hi),
                        note=f"band {lo}-{hi}"))
    return rows


@register("cylinder")
def run(quick: bool, out: Path, re: float = 20, duration: float | None = None, resolution: int | None = None,
        **options) -> list[dict]:
    """Schäfer–Turek 2D-1 (re=20) or 2D-2 (re=100); rows for the finest resolution and the trend.

    options: u_lattice, retraction, kernel, iterations, collision (see `measure`).
    """
    if re not in REFERENCE:
        raise ValueError(f"no reference numbers for re={re}; use re=20 (2D-1) or re=100 (2D-2)")
    resolutions = [int(resolution)] if resolution else [QUICK_RESOLUTION] if quick else list(FULL_RESOLUTIONS)
    if duration is None:
        duration = (QUICK_DURATION if quick else 8.0) if re == 20 else 12.0
    results = [measure(n, re, duration, out, **options) for n in resolutions]
    rows = []
    finest = resolutions[-1]
    for name, (ref, lo, hi) in REFERENCE[re].items():
        value = results[-1][name]
        trend = ", ".join(f"N={n}: {r[name]:.5g}" for n, r in zip(resolutions, results, strict=True))
        if quick and re == 20 and finest == QUICK_RESOLUTION:
            if name not in QUICK_TOLERANCE:
                continue
            rows.append(row("cylinder", f"{name} Re={re:g} quick ({finest} cells/D)", ref, value,
                            tol=QUICK_TOLERANCE[name], note=f"quick tolerance {QUICK_TOLERANCE[name]:.0%}"))
        else:
            rows.append(row("cylinder", f"{name} Re={re:g} ({finest} cells/D)", ref, value,
                            passed=bool(lo <= value <= hi), note=f"band {lo}-{hi}; {trend}"))
    name = "C_D" if re == 20 else "C_D max"
    ref = REFERENCE[re][name][0]
    for k in range(len(resolutions) - 1):
        err, finer = abs(results[k][name] - ref), abs(results[k + 1][name] - ref)
        rows.append(row("cylinder", f"{name} Re={re:g} ({resolutions[k]} cells/D)", ref, results[k][name],
                        passed=bool(finer < err),
                        note=f"trend: error {err / ref:.2%} here, {finer / ref:.2%} at "
                             f"{resolutions[k + 1]} cells/D"))
    return rows
