"""Validation of the sharp (link-wise) body boundary, sharp.py, against analytic and benchmark numbers.

Lattice units inside; SI where a benchmark is in SI (Schäfer–Turek). Cases:
- `sharp_channel`: plane channel (D2Q9, periodic in x) between walls at off-grid positions, the bottom wall
  q = 0.3 below the first fluid node (the q < 1/2 branch), the top one q = 0.7 above the last (q >= 1/2).
  Couette (top wall moving) is linear, which the scheme represents exactly; Poiseuille (body force, walls
  at rest) must converge at second order in H. A zero-thickness plate spanning the channel must block it:
  the flux through it against the open channel's.
- `sharp_cylinder`: Schäfer–Turek 2D-1 (cylinder.py's channel, the cylinder a sharp circle) at 10 and 20
  cells per D, against C_D = 5.5795, beside the immersed boundary at the same cells.
- `sharp_towed`: Galilean invariance of the moving boundary (links, refill, covered nodes): the C_D of a
  cylinder towed through fluid at rest against that of the fixed cylinder in a uniform stream, Re = 20.
- `sharp_added_mass`: added mass of a sphere and of a zero-thickness disk oscillating along y in a
  periodic D3Q19 box, far below the box's acoustic frequency (incompressible) and at a small amplitude
  (linear): the in-phase part of the force against the sphere's exact oscillating Stokes flow (Landau &
  Lifshitz, Fluid Mechanics §24: m_a (1 + 9 delta / 2R), delta = sqrt(2 nu / omega) the Stokes layer)
  and the disk's potential-flow (8/3) rho a^3 (the Stokes layer 1 % of the radius or less for both); with
  the slip wall the sphere's reference is potential flow's (2/3) pi rho R^3.
- `sharp_stokes`: steady Stokes drag of a sphere in a periodic cubic array (body-force driven, Re < 0.01)
  against Hasimoto's factor: the 3-D no-slip wall where the flow is resolved.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fidelity.lbm import boundary as bc
from fidelity.lbm import shapes as sh
from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.cylinder import NU, REFERENCE, XC, YC, D, _channel_setup
from fidelity.lbm.cases.cylinder import measure as ib_measure
from fidelity.lbm.cases.ib_flow import tail_mean, write_history
from fidelity.lbm.sharp import SharpBoundary
from fidelity.lbm.solver import LBMSolver

CHANNEL_NU = 0.1  # lattice viscosity of the channel flows
# sharp_cylinder: the tolerance of C_D at 10 and 20 cells per D is the immersed boundary's measured error
# there in full runs (cylinder.py: +4.5 % and +1.4 %), the "closer than the immersed boundary";
# the quick run (3.5 s) adds the channel's acoustic ringing: at 10 cells/D the sharp circle's C_D was
# +3.82 % at 3.5 s and +3.00 % at 8 s (20 cells/D: +1.45 % and +0.66 %), so 1 % is allowed for it
TOLERANCE, QUICK_RINGING = {10: 0.045, 20: 0.014}, 0.01
Q_BOTTOM = 0.3  # the bottom wall lies this far below the first fluid node (cells)


_CHANNEL_GRIDS: dict[tuple[int, bool], tuple[LBMSolver, SharpBoundary]] = {}


def _channel_grid(h: int, slip: bool) -> tuple[LBMSolver, SharpBoundary]:
    """The solver and boundary of the channel of height h, made once per process and wall: every
    SharpBoundary compiles its own kernels (seconds), and the channel runs of one height differ only in
    their walls and force, which `channel` sets anew."""
    if (h, slip) not in _CHANNEL_GRIDS:
        solver = LBMSolver((16, h + 6), lattice="D2Q9", nu=CHANNEL_NU, collision="regularized",
                           smagorinsky=None, body_force=(0.0, 0.0))
        solver.force_box = None
        _CHANNEL_GRIDS[h, slip] = solver, SharpBoundary(solver, 2, slip=slip)
    return _CHANNEL_GRIDS[h, slip]


def channel(h: int, u_top: float = 0.0, force: float = 0.0, plate: bool = False, steps: int | None = None,
            slip: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Steady flow between sharp walls H = h cells apart (module doc), 16 cells long; returns the node
    heights y, the x-mean velocity profile u(y), the exact profile (nan outside the walls) and the x
    force per step on each wall (bottom, top) over the last 100 steps. `plate`: a plate across the
    channel at x = 8.3; `slip`: free-slip walls (SharpBoundary; the exact profile is then meaningless)."""
    ny, length = h + 6, 16
    bottom = 2.0 - Q_BOTTOM
    top = bottom + h
    solver, body = _channel_grid(h, slip)
    solver.set_body_force((force, 0.0))
    solver.initialize()
    extent = 2.0 * length
    pieces = [sh.halfspace((0.5 * length, bottom), 0.0, extent, part=0),
              sh.halfspace((0.5 * length, top), math.pi, extent, part=1, velocity=(u_top, 0.0))]
    for piece in pieces:  # the walls reach past the grid's rows beyond them, not past its faces
        piece[sh.P_LO + 1], piece[sh.P_HI + 1] = max(piece[sh.P_LO + 1], 1), min(piece[sh.P_HI + 1], ny - 1)
    if plate:  # across the channel, normal along x, from wall to wall
        # local x along +y from just below the bottom wall; s = s0 - x runs from h + 2 down to 0
        pieces.append(sh.plate((8.3, bottom - 1.0), 0.5 * math.pi, 0.0, h + 2.0, 0.0, 0.0, s0=h + 2.0,
                               part=0))
    pieces = np.stack(pieces)
    body.initialize(pieces)
    steps = steps or int(3 * h * h / CHANNEL_NU)
    refs = np.zeros((2, 3))
    for k in range(steps):
        if k == steps - 100:
            body.take_impulse()
        body.apply(pieces, refs)
        solver.step()
    wall_force = body.take_impulse()[:, 0] / 100
    y = np.arange(ny, dtype=float)
    u = solver.velocity()[:, :, 0].mean(axis=0)
    exact = u_top * (y - bottom) / h + force / (2 * CHANNEL_NU) * (y - bottom) * (top - y)
    exact[(y <= bottom) | (y >= top)] = np.nan
    return y, u, exact, wall_force


def profile_error(u: np.ndarray, exact: np.ndarray) -> float:
    fluid = np.isfinite(exact)
    return float(np.sqrt(np.sum((u - exact)[fluid] ** 2) / np.sum(exact[fluid] ** 2)))


@register("sharp_channel")
def sharp_channel(quick: bool, out: Path, u_max: float = 0.02) -> list[dict]:
    """Couette exactness and its wall stress, Poiseuille's order of convergence (quick: H = 8, 16; full:
    8, 16, 32), and the flux through a plate across the channel."""
    rows = []
    h = 8
    _, u, exact, wall = channel(h, u_top=u_max)
    rows.append(row("sharp_channel", f"Couette L2 profile error, H={h}, walls at q = {Q_BOTTOM:g} / "
                    f"{1 - Q_BOTTOM:g}", 0.0, profile_error(u, exact), tol=1e-4,
                    note="a linear profile is exact for linear interpolated bounce-back"))
    stress = CHANNEL_NU * u_max / h * 16  # rho nu du/dy over the wall's 16 cells
    rows.append(row("sharp_channel", f"Couette x force on the wall at rest by momentum exchange, H={h}",
                    stress, float(wall[0]), tol=0.02, note=f"moving wall: {wall[1]:.5g}"))
    sizes = (8, 16) if quick else (8, 16, 32)
    errors = []
    for h in sizes:
        _, u, exact, _ = channel(h, force=8 * CHANNEL_NU * u_max / h**2)
        errors.append(profile_error(u, exact))
    order = math.log(errors[-2] / errors[-1], sizes[-1] / sizes[-2])
    trend = ", ".join(f"H={h}: {e:.3g}" for h, e in zip(sizes, errors, strict=True))
    rows.append(row("sharp_channel", f"Poiseuille order of convergence, H={sizes[-2]}-{sizes[-1]}", 2.0,
                    order, passed=order >= 1.8, note=f"L2 profile errors {trend}; pass: order >= 1.8"))
    h = 8
    force = 8 * CHANNEL_NU * u_max / h**2
    _, u_open, _, _ = channel(h, force=force)
    _, u_plate, _, _ = channel(h, force=force, plate=True)
    ratio = float(np.nansum(u_plate[2:2 + h]) / np.nansum(u_open[2:2 + h]))
    rows.append(row("sharp_channel", f"flux through a plate across the channel / open channel's, H={h}", 0.0,
                    abs(ratio), tol=0.01, note="zero-thickness plate, both sides fluid"))
    return rows


# ------------------------------------------------------------------------------------- cylinder
def cylinder_cd(resolution: int, duration: float, out: Path, u_lattice: float = 0.04,
                ramp: float = 2.0) -> float:
    """Schäfer–Turek 2D-1 C_D with the cylinder a sharp circle (cylinder.py's channel and ramp: its wall
    velocity goes from the inflow's at the centre to rest over `ramp` s); mean of the last 20 %."""
    units, shape, faces, profile = _channel_setup(resolution, 20, u_lattice)
    solver = LBMSolver(shape, lattice="D2Q9", nu=units.nu_lattice, collision="regularized", smagorinsky=None,
                       boundaries=faces)
    solver.set_wall_velocity("x-", profile)
    solver.initialize(1.0, np.broadcast_to(profile, shape + (2,)))
    solver.force_box = None
    centre = (XC / units.dx - 0.5, YC / units.dx - 0.5)
    start = profile[int(round(centre[1])), 0]
    body = SharpBoundary(solver, 1)
    body.initialize(sh.sphere(centre, resolution / 2, velocity=(start, 0.0))[None])
    scale = 0.5 * units.velocity_to_lattice(20 * NU / D) ** 2 * resolution
    steps, ramp_steps, every = units.steps(duration), units.steps(ramp), 20
    refs = np.array([[centre[0], centre[1], 0.0]])
    t, cd = [], []
    for n in range(steps):
        r = np.sin(0.5 * np.pi * min(1.0, n / ramp_steps)) ** 2
        body.apply(sh.sphere(centre, resolution / 2, velocity=((1.0 - r) * start, 0.0))[None], refs)
        solver.step()
        if (n + 1) % every == 0:
            t.append((n + 1) * units.dt)
            cd.append(body.take_impulse()[0, :2] / every / scale)
    coeff = np.array(cd)
    write_history(Path(out) / f"sharp_cylinder_re20_n{resolution}.csv",
                  {"t_s": np.array(t), "C_D": coeff[:, 0], "C_L": coeff[:, 1]})
    return float(tail_mean(coeff, 0.2)[0])


@register("sharp_cylinder")
def sharp_cylinder(quick: bool, out: Path, duration: float | None = None) -> list[dict]:
    """Schäfer–Turek 2D-1 C_D, sharp against immersed boundary, at 10 (quick: only) and 20 cells per D."""
    duration = duration or (3.5 if quick else 8.0)
    ref = REFERENCE[20]["C_D"][0]
    rows = []
    for n in (10,) if quick else (10, 20):
        sharp = cylinder_cd(n, duration, out)
        if quick:  # against the immersed boundary's full-run error at these cells (TOLERANCE)
            rows.append(row("sharp_cylinder", f"C_D Re=20, {n} cells/D, sharp circle ({duration:g} s)", ref,
                            sharp, tol=TOLERANCE[n] + QUICK_RINGING,
                            note=f"pass: within the immersed boundary's full-run error {TOLERANCE[n]:.1%} "
                                 f"plus {QUICK_RINGING:.1%} for the quick run's acoustic ringing"))
            continue
        ib = ib_measure(n, 20, duration, out)["C_D"]
        note = f"immersed boundary at the same cells {ib:.5g} ({(ib - ref) / ref:+.2%}); {duration:g} s"
        rows.append(row("sharp_cylinder", f"C_D Re=20, {n} cells/D, sharp circle ({duration:g} s)", ref,
                        sharp, tol=TOLERANCE[n], note=note))
        rows.append(row("sharp_cylinder", f"|C_D error| sharp / immersed boundary, {n} cells/D", 0.0,
                        abs(sharp - ref) / abs(ib - ref), passed=abs(sharp - ref) < abs(ib - ref), note=note))
    return rows


# ------------------------------------------------------------------------------------- towed
def towed_cd(moving: bool, resolution: int = 10, re: float = 20.0, travel: float = 30.0,
             u_lattice: float = 0.04) -> tuple[float, np.ndarray]:
    """C_D (mean over the last fifth) of a cylinder of `resolution` cells per D at Reynolds number `re`
    after `travel` diameters of relative motion: towed at -u_lattice through fluid at rest (moving), or
    fixed in a stream of u_lattice from far-field faces; returns (C_D, its history)."""
    d = float(resolution)
    nu = u_lattice * d / re
    length = int(8 * math.ceil((travel + 12) * d / 8)) if moving else int(8 * math.ceil(24 * d / 8))
    shape = (length, int(12 * d))
    ambient = (0.0, 0.0) if moving else (u_lattice, 0.0)
    faces = {k: bc.Face("far_field", sponge=int(d)) for k in ("x-", "x+", "y-", "y+")}
    solver = LBMSolver(shape, lattice="D2Q9", nu=nu, collision="regularized", smagorinsky=None,
                       boundaries=bc.Boundaries(faces=faces, ambient_u=ambient))
    vel = np.zeros(shape + (2,))
    vel[..., 0] = ambient[0]
    solver.initialize(1.0, vel)
    solver.force_box = None
    x0 = (length - 4 * d) if moving else 6 * d
    y0 = 0.5 * (shape[1] - 1)
    body = SharpBoundary(solver, 1)
    speed = -u_lattice if moving else 0.0
    body.initialize(sh.sphere((x0, y0), 0.5 * d)[None])
    steps = int(travel * d / u_lattice)
    scale = 0.5 * u_lattice**2 * d
    cd = []
    for n in range(steps):
        x = x0 + speed * (n + 0.5)
        body.apply(sh.sphere((x, y0), 0.5 * d, velocity=(speed, 0.0))[None], np.array([[x, y0, 0.0]]))
        solver.step()
        if (n + 1) % 50 == 0:
            cd.append(body.take_impulse()[0, 0] / 50 / scale)
    cd = np.array(cd)  # the drag along +x: against the towed body's motion, with the fixed one's stream
    return float(tail_mean(cd, 0.2)), cd


@register("sharp_towed")
def sharp_towed(quick: bool, out: Path, resolution: int | None = None,
                travel: float | None = None) -> list[dict]:
    """Towed against fixed cylinder at Re = 20 (quick: 8 cells per D, 20 D of travel; full: 16, 30 D)."""
    n = int(resolution or (8 if quick else 16))
    travel = float(travel or (20.0 if quick else 30.0))
    towed, h_towed = towed_cd(True, n, travel=travel)
    fixed, h_fixed = towed_cd(False, n, travel=travel)
    write_history(Path(out) / f"sharp_towed_n{n}.csv",
                  {"travel_D": np.arange(1, len(h_towed) + 1) * 50 * 0.04 / n, "C_D_towed": h_towed,
                   "C_D_fixed": h_fixed})
    return [row("sharp_towed", f"C_D towed / fixed cylinder, Re=20, {n} cells/D, {travel:g} D", fixed, towed,
                tol=0.02, note=f"fixed {fixed:.4g}, towed {towed:.4g}; far-field box 12 D wide")]


# ------------------------------------------------------------------------------------- added mass
def periodic_box(radius: float) -> tuple[int, np.ndarray]:
    """The side n (cells, whole lanes of 8, at least 8 radii) of the periodic cube a body of `radius` sits
    in, and the body's centre near the middle, off the grid's nodes (y midway between two planes)."""
    n = int(8 * math.ceil(8.0 * radius / 8))
    return n, np.array([0.5 * n + 0.23, 0.5 * n + 0.5, 0.5 * n + 0.37])


def oscillating_force(body: str, radius: float, nu: float, period: int, amplitude: float,
                      periods: int, slip: bool = False) -> tuple[float, float, np.ndarray]:
    """A sphere or disk (`body`) of `radius` cells in its periodic box (`periodic_box`; the disk's plane
    midway between two lattice planes), its position y = A s(t) sin(omega t)
    (A = `amplitude` cells, `period` steps; s = sin^2(pi t / 2T) ramps it up over the first period, then
    1); the fluid's force F_y per step, fitted over the later periods as F = -m a - c v: returns (m, c,
    the F history). `slip`: a free-slip wall (SharpBoundary)."""
    n, centre = periodic_box(radius)
    solver = LBMSolver((n, n, n), lattice="D3Q19", nu=nu, collision="regularized", smagorinsky=0.1)
    solver.force_box = None
    omega = 2.0 * math.pi / period

    def piece(t: float) -> np.ndarray:
        ramp, slope = (math.sin(0.5 * math.pi * t / period) ** 2,
                       0.5 * math.pi / period * math.sin(math.pi * t / period)) if t < period else (1.0, 0.0)
        at = centre + (0.0, amplitude * ramp * math.sin(omega * t), 0.0)
        velocity = (0.0, amplitude * (ramp * omega * math.cos(omega * t) + slope * math.sin(omega * t)), 0.0)
        return (sh.sphere(at, radius, velocity=velocity) if body == "sphere" else
                sh.disk(at, radius, velocity=velocity))[None]

    sharp = SharpBoundary(solver, 1, slip=slip)
    sharp.initialize(piece(0.0))
    steps = periods * period
    force = np.empty(steps)
    for k in range(steps):
        at = piece(k + 0.5)
        sharp.apply(at, at[:, sh.P_O: sh.P_O + 3])
        solver.step()
        force[k] = sharp.take_impulse()[0, 1]
    t = np.arange(steps) + 0.5
    late = t >= period
    velocity, accel = amplitude * omega * np.cos(omega * t), -amplitude * omega**2 * np.sin(omega * t)
    design = np.column_stack([-accel[late], -velocity[late]])
    (mass, damping), *_ = np.linalg.lstsq(design, force[late], rcond=None)
    return float(mass), float(damping), force


@register("sharp_added_mass")
def sharp_added_mass(quick: bool, out: Path, radii: str | None = None, wall: str = "no_slip") -> list[dict]:
    """Sphere and disk added mass (module doc) at two radii (cells; quick: 4, 6; full: 6, 10; `radii`:
    comma-separated) in periodic boxes 8 radii wide: each against its reference, and the first-order
    extrapolation of the two (the excess of an unresolved Stokes layer falls like 1 / radius) against 1.
    Period 2000 steps (the box's sound crosses it in n / c_s <= 139 steps), amplitude 0.3 cells (the disk
    stays between two lattice planes: no node changes sides), two periods fitted after the ramp. `wall`:
    "no_slip" or "slip" (SharpBoundary)."""
    if wall not in ("no_slip", "slip"):
        raise ValueError(f"unknown wall {wall!r}; choose 'no_slip' or 'slip'")
    sizes = [float(r) for r in (radii or ("4,6" if quick else "6,10")).split(",")]
    period, amplitude, periods, nu = 2000, 0.3, 3, 1.0e-5
    omega = 2.0 * math.pi / period
    delta = math.sqrt(2.0 * nu / omega)  # the Stokes layer, 0.08 cells
    label = ", slip wall" if wall == "slip" else ""
    rows = []
    for body in ("sphere", "disk"):
        ratios = []
        for radius in sizes:
            n = periodic_box(radius)[0]
            mass, damping, force = oscillating_force(body, radius, nu, period, amplitude, periods,
                                                     slip=wall == "slip")
            if body == "sphere" and wall == "no_slip":
                ref = 2.0 / 3.0 * math.pi * radius**3 * (1.0 + 4.5 * delta / radius)
                theory = "Stokes oscillating sphere, (2/3) pi R^3 (1 + 9 delta / 2R)"
            elif body == "sphere":  # a free-slip wall has no Stokes layer
                ref = 2.0 / 3.0 * math.pi * radius**3
                theory = "potential flow, (2/3) pi rho R^3 (free slip: no Stokes layer)"
            else:
                ref = 8.0 / 3.0 * radius**3
                theory = "potential flow, (8/3) rho a^3"
            ratios.append(mass / ref)
            write_history(Path(out) / f"sharp_added_mass_{body}_r{radius:g}_{wall}.csv",
                          {"step": np.arange(len(force)), "F_y": force})
            note = (f"{theory}; box {n}^3 periodic, period {period} steps, amplitude {amplitude:g} cells, "
                    f"nu {nu:g} (Stokes layer {delta:.2f} cells); excess x radius "
                    f"{(mass / ref - 1) * radius:.2f} cells; fitted damping {damping:.4g}")
            rows.append(row("sharp_added_mass", f"added mass of an oscillating {body}, radius {radius:g} "
                            f"cells{label}", ref, mass, tol=0.05, note=note))
        (r1, r2), (m1, m2) = sizes[-2:], ratios[-2:]
        limit = (r2 * m2 - r1 * m1) / (r2 - r1)
        rows.append(row("sharp_added_mass", f"{body} added mass / reference extrapolated to an infinite "
                        f"radius (first order, radii {r1:g}, {r2:g}){label}", 1.0, limit, tol=0.05,
                        note=f"ratios {m1:.4f}, {m2:.4f}"))
    return rows


# ------------------------------------------------------------------------------------- Stokes drag
def hasimoto_factor(concentration: float) -> float:
    """Drag of a sphere in a simple cubic array over Stokes' 6 pi mu R U, at solid volume fraction c
    (Hasimoto 1959, JFM 5:317; Zick & Homsy 1982, JFM 115:13 agree to 0.1 % below c = 0.03)."""
    c = concentration
    return 1.0 / (1.0 - 1.7601 * c ** (1.0 / 3.0) + c - 1.5593 * c**2)


def stokes_drag(radius: float, nu: float = 0.1, g: float = 1.0e-6) -> tuple[float, float]:
    """A sphere held in a periodic box 8 radii wide (D3Q19, off the grid's nodes), the fluid driven by a
    body force g (lattice units) until steady (20 of the slowest mode's decay times, n^2 / 4 pi^2 nu):
    returns (F / (6 pi rho nu R U), the concentration), U the fluid's mean velocity over the box."""
    n, centre = periodic_box(radius)
    solver = LBMSolver((n, n, n), lattice="D3Q19", nu=nu, collision="regularized", smagorinsky=None,
                       body_force=(0.0, g, 0.0))
    solver.force_box = None
    piece = sh.sphere(centre, radius)[None]
    body = SharpBoundary(solver, 1)
    body.initialize(piece)
    steps, every = int(20 * n * n / (4 * math.pi**2 * nu)), 100
    for k in range(steps):
        if k == steps - every:
            body.take_impulse()
        body.apply(piece, piece[:, sh.P_O: sh.P_O + 3])
        solver.step()
    force = body.take_impulse()[0, 1] / every
    x = np.indices((n, n, n)).astype(float)
    solid = sum((x[a] - centre[a]) ** 2 for a in range(3)) < radius**2
    mean_u = float(solver.velocity()[..., 1][~solid].sum()) / n**3
    return force / (6.0 * math.pi * nu * radius * mean_u), 4.0 / 3.0 * math.pi * radius**3 / n**3


@register("sharp_stokes")
def sharp_stokes(quick: bool, out: Path, radii: str | None = None) -> list[dict]:
    """Steady Stokes drag of a sharp sphere in a periodic cubic array (module doc of `stokes_drag`) against
    Hasimoto's factor, at radii 4 (quick) or 4, 6 cells: the 3-D no-slip wall in steady viscous flow."""
    rows = []
    for radius in [float(r) for r in (radii or ("4" if quick else "4,6")).split(",")]:
        factor, c = stokes_drag(radius)
        ref = hasimoto_factor(c)
        rows.append(row("sharp_stokes", f"drag / 6 pi mu R U of a sphere in a cubic array, R = {radius:g} "
                        f"cells (c = {c:.4f})", ref, factor, tol=0.02,
                        note="Hasimoto 1959 / Zick & Homsy 1982; D3Q19 regularized, nu 0.1, Re < 0.01"))
    return rows
