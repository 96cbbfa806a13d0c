"""Physics checks of the two-way coupled LBM fish (issue 4), SI units, world frame.

- `fish_towed`: the straight rigid fish towed at U along +x through still water (root velocity
  re-imposed before every physics step, joint targets 0); drag = -x component of the summed fluid
  wrench, averaged over the last third of the tow. Compared, as C_D on the wetted area, with a flat
  plate's friction line at Re = U L / nu: the larger of the turbulent C_f = 0.074 Re^-0.2 and the
  laminar 1.328 / sqrt(Re) (turbulent in water, Re = 9.6e4; laminar below Re = 1.5e4); pass: drag > 0
  and C_D within a factor 3 of C_f. Trend rows: the drag must fall with refinement (the diffuse
  interface thickens the body by about a cell, which inflates drag) and, with three resolutions, the
  change between the two finest must be smaller than between the coarsest.
- `fish_towed_viscous`: the same at the reference simulator's viscosity, 1e-4 m^2/s (Re = 960), where
  the boundary layer is resolved: separates the resolution error from the coupling.
- `fish_free_decay`: straight fish towed at U through still water for `tow_time` (0.5 s), so that the
  flow around it is established, then released (joint targets 0): the speed must not rise from one
  control step to the next, the joint angles must not grow (second-half maximum <= first-half maximum,
  and below 0.1 deg), nor the lateral velocity and yaw rate unless they stay below 1 % of U and U / L
  (a discretization asymmetry makes the yaw rate drift linearly at ~1e-4 rad/s per s, which is no
  oscillation). An impulsive start from still water instead (tow_time = 0) radiates pressure waves in
  the weakly compressible lattice fluid, which ring between the free-slip floor and top (measured:
  rises of 0.4 mm/s at dx = 0.02, 15 mm/s at 0.01). Reference for the final speed: coasting against the
  friction line, m dv/dt = -1/2 rho v^2 A_wet C_f(v) (closed form; the axial added mass, a few % of m,
  is neglected).
- `fish_gait`: travelling wave, joint i target A_i sin(2 pi f t - i phi); forward speed (BL/s) over the
  last second: CoM displacement along the mean heading of that second. Pass: speed > 0 in each run;
  two resolutions of a lattice agree within 30 %. Reference: the MuJoCo fidelity, same gait.
- `fish_momentum`: bang-bang C-start in a closed 3-D box (periodic x/y faces, free-slip floor/top, no
  window motion): |dp_body + dp_fluid| <= 2 % of max |p_body| at the end and at every control step,
  with p_body = physical mass x state().com_vel and p_fluid = fluid_momentum() - interior_momentum();
  the same with the added-mass momentum in transit (`added_mass_in_transit`, the one-step lag of the
  compensation) counted; it must turn (>= 5 deg) and move its CoM (>= 5 mm); the fluid's mass (every
  node's, less those inside a sharp skin) within 1e-3 of its start over the episode (issue 26). D2Q9 does
  not conserve momentum by design.

Wetted area: the 3-D marker weights of `FishSurface` at 1 mm spacing (skin area, the caudal fin sheet
once) plus the fin's second face; frontal area: the largest elliptical section pi w h. Histories go to
`out/fish_<case>_<lattice>_dx<dx>.csv`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from fidelity.body import BODY_LENGTH, FISH_XML, N_JOINTS
from fidelity.lbm import runtime
from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.ib_flow import write_history
from fidelity.lbm.fish_surface import FishSurface
from fidelity.lbm.physics import BODY_BEFORE_SHARP, LBMConfig, LBMFishPhysics
from fidelity.mujoco_fluid import MujocoFishPhysics

NU, RHO = LBMConfig.nu, LBMConfig.rho  # water: the coupled fish's defaults (m^2/s, kg/m^3)
VISCOUS_NU = 1.0e-4  # m^2/s: the reference simulator's viscosity (DESIGN.md section 3)
FRICTION_FACTOR = 3.0  # towed C_D(wetted) within this factor of the friction line
JOINT_TINY_DEG = 0.1  # free decay: joints must stay below this (deg)
DRIFT_TOL = 0.01  # free decay: lateral velocity / U and yaw rate L / U that may grow slowly
MOMENTUM_TOL = 0.02  # of the peak body momentum
MASS_TOL = 1e-3  # relative drift of the fluid's mass over a C-start in the closed box
MIN_TURN_DEG, MIN_SHIFT = 5.0, 0.005  # C-start: heading change (deg) and CoM displacement (m) at least
GAIT_AGREEMENT = 0.30  # two resolutions' gait speeds within 30 %
CSTART_ANGLE, CSTART_STAGE = math.radians(60.0), 0.2  # rad, s: each side of the bang-bang
PHYSICS_DT, CONTROL_DT = 0.004, 0.02  # s: the fidelities' physics step and the env's control step
_SHARED: dict = {}  # coupled fish instances by configuration (see `_physics`)


def _resolutions(value, default: tuple[float, ...]) -> tuple[float, ...]:
    """dx values (m) from a float, a sequence, or a comma-separated string ("0.02,0.01"); an empty string:
    none (`--set dx_3d=` leaves that lattice out)."""
    if value is None:
        return default
    if isinstance(value, str) and not value.strip():
        return ()
    items = value.split(",") if isinstance(value, str) else np.atleast_1d(value)
    out = tuple(float(v) for v in items)
    if not out or min(out) <= 0:
        raise ValueError(f"cell sizes must be positive numbers in m, got {value!r}")
    return out


def _physics(lattice: str, dx: float, **options):
    """The coupled fish of this configuration, built with control_dt = physics_dt (every step() is one
    physics step; `drive` holds targets for CONTROL_DT) on the Taichi backend in use (validate's --arch).
    One instance per configuration is kept for the process and reset by the caller: Taichi compiles the
    solver's kernels per instance, seconds each. The body is the immersed boundary coupled once per physics
    step unless `options` name another (the rows of these cases in docs/validation.json are that body's)."""
    options = {**BODY_BEFORE_SHARP, **options}
    key = (lattice, float(dx), tuple(sorted(options.items())))
    if key not in _SHARED:
        _SHARED[key] = LBMFishPhysics("cpu", lattice=lattice, dx=dx, control_dt=PHYSICS_DT,
                                      physics_dt=PHYSICS_DT, arch=runtime.requested_arch(),
                                      **options)
    return _SHARED[key]


def drive(fish, targets: Callable[[float], np.ndarray], duration: float, sample=None) -> list:
    """From fish's current state, hold targets(t) (rad) for CONTROL_DT at a time for `duration` s (fish
    built with control_dt = PHYSICS_DT); returns sample(fish, state) (default: the FishState) at the start
    and after every control step."""
    sample = sample or (lambda _, state: state)
    hold = int(round(CONTROL_DT / fish.control_dt))
    state = fish.state()
    out = [sample(fish, state)]
    for k in range(int(round(duration / CONTROL_DT))):
        goal = targets(k * CONTROL_DT)
        for _ in range(hold):
            state = fish.step(goal)
        out.append(sample(fish, state))
    return out


def _mujoco_fish() -> MujocoFishPhysics:
    """The MuJoCo fidelity stepped like `_physics` (one physics step per step())."""
    return MujocoFishPhysics(control_dt=PHYSICS_DT, physics_dt=PHYSICS_DT)


def _tag(lattice: str, dx: float) -> str:
    return f"{lattice} dx={dx:g}"


def _history(out: Path, case: str, lattice: str, dx: float, columns: dict[str, np.ndarray]) -> None:
    write_history(Path(out) / f"fish_{case}_{lattice}_dx{dx:g}.csv", columns)


def body_areas() -> tuple[float, float]:
    """Wetted area (m^2: skin plus both faces of the caudal fin) and frontal area (m^2) of the fish."""
    model = mujoco.MjModel.from_xml_path(str(FISH_XML))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    surface = FishSurface(model, spacing=0.001, dim=3)
    root, tip, span_root, span_tip = surface.profile.fin
    fin_face = (tip - root) * (span_root + span_tip)  # trapezoid with half-spans span_root, span_tip
    frontal = math.pi * float(np.max(surface.profile.half_width * surface.profile.half_height))
    return float(surface.pose(data).weights.sum()) + fin_face, frontal


def friction_line(re: float) -> tuple[float, float]:
    """Flat-plate skin-friction coefficients (turbulent 0.074 Re^-0.2, laminar 1.328 / sqrt(Re))."""
    return 0.074 * re**-0.2, 1.328 / math.sqrt(re)


# ----------------------------------------------------------------------------------------- towed
def tow(lattice: str, dx: float, speed: float, duration: float, nu: float) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and drag (N) of the straight fish towed at `speed` (m/s) along +x, every physics step."""
    fish = _physics(lattice, dx, nu=nu)
    fish.reset()
    drag = towing(fish, speed, duration)
    return (np.arange(len(drag)) + 1) * fish.physics_dt, drag


def towing(fish, speed: float, duration: float) -> np.ndarray:
    """Tow `fish` straight at `speed` (m/s) along +x for `duration` s from its current state (joint
    targets 0); returns the drag (N) of every physics step."""
    zero = np.zeros(N_JOINTS)
    drag = np.empty(int(round(duration / fish.physics_dt)))
    for k in range(len(drag)):
        fish.data.qvel[:3] = (speed, 0.0, 0.0)  # re-imposed: mj_step integrates the fluid force into it
        fish.step(zero)
        drag[k] = -fish.fluid_wrench[:, 0].sum()
    return drag


@register("fish_towed")
def towed(quick: bool, out: Path, speed: float = 0.3, duration: float | None = None, nu: float = NU,
          dx_3d=None, dx_2d=None) -> list[dict]:
    """quick: D3Q19 at dx = 0.02, D2Q9 at 0.02 and 0.01, 1 s tow; full: D3Q19 and D2Q9 at 0.02, 0.01,
    0.005, 3 s. Drag averaged over the last third (full: t in [2, 3] s, after ~2 L/U; at dx = 0.02 the
    mean over [0.67, 1] s is 20-25 % above the one over [2, 3] s: the wake still grows)."""
    sweeps = {"D3Q19": _resolutions(dx_3d, (0.02,) if quick else (0.02, 0.01, 0.005)),
              "D2Q9": _resolutions(dx_2d, (0.02, 0.01) if quick else (0.02, 0.01, 0.005))}
    return tow_rows("fish_towed", out, sweeps, speed, float(duration or (1.0 if quick else 3.0)), nu)


@register("fish_towed_viscous")
def towed_viscous(quick: bool, out: Path, speed: float = 0.3, duration: float | None = None,
                  nu: float = VISCOUS_NU, dx_3d=None, dx_2d=None) -> list[dict]:
    """The tow of `fish_towed` at the reference simulator's viscosity, 1e-4 m^2/s (Re = 960: the laminar
    boundary layer, ~5 L / sqrt(Re) = 5 cm thick, is resolved at these dx, unlike water's). quick: D2Q9
    at dx = 0.02, 1 s; full: D3Q19 at 0.02, 0.01 and D2Q9 at 0.02, 0.01, 0.005, 3 s."""
    sweeps = {"D3Q19": _resolutions(dx_3d, () if quick else (0.02, 0.01)),
              "D2Q9": _resolutions(dx_2d, (0.02,) if quick else (0.02, 0.01, 0.005))}
    return tow_rows("fish_towed_viscous", out, sweeps, speed, float(duration or (1.0 if quick else 3.0)), nu)


def tow_rows(case: str, out: Path, sweeps: dict, speed: float, duration: float, nu: float) -> list[dict]:
    """Tow at `speed` for `duration` s at each (lattice, dx) of `sweeps`; rows against the friction line:
    the larger of the laminar and turbulent flat-plate lines at Re = U L / nu (they cross at Re = 1.5e4),
    pass: drag > 0 and C_D(wetted) within FRICTION_FACTOR of it."""
    wetted, frontal = body_areas()
    re = speed * BODY_LENGTH / nu
    cf_turb, cf_lam = friction_line(re)
    cf = max(cf_turb, cf_lam)
    dyn = 0.5 * RHO * speed**2
    reference = dyn * wetted * cf  # N
    window = (duration * 2 / 3, duration)
    rows = []
    for lattice, resolutions in sweeps.items():
        drags = []
        for dx in resolutions:
            t, drag = tow(lattice, dx, speed, duration, nu)
            _history(out, case.removeprefix("fish_"), lattice, dx, {"t_s": t, "drag_N": drag})
            mean = float(drag[t > window[0]].mean())
            drags.append(mean)
            ok = bool(mean > 0 and reference / FRICTION_FACTOR <= mean <= reference * FRICTION_FACTOR)
            note = (f"Re = {re:.3g}, nu = {nu:g} m^2/s; mean over t in [{window[0]:g}, {window[1]:g}] s; "
                    f"wetted area {wetted:.4f} m^2, frontal {frontal:.5f} m^2; C_f turbulent {cf_turb:.5f}, "
                    f"laminar {cf_lam:.5f} (drags {dyn * wetted * cf_turb:.4f}, {dyn * wetted * cf_lam:.4f} "
                    f"N); pass: drag > 0 and within x{FRICTION_FACTOR:g} of the larger")
            tag = _tag(lattice, dx)
            for quantity, area, ref in ((f"drag (N) towed {speed:g} m/s", None, reference),
                                        ("C_D(wetted)", wetted, cf),
                                        ("C_D(frontal)", frontal, reference / (dyn * frontal))):
                scale = 1.0 if area is None else dyn * area
                rows.append(row(case, f"{quantity} {tag}", ref, mean / scale, passed=ok, note=note))
        rows += _trend_rows(case, lattice, resolutions, drags)
    return rows


def _trend_rows(case: str, lattice: str, resolutions: tuple[float, ...], drags: list[float]) -> list[dict]:
    """Drag change between the two finest resolutions, relative to the coarser (passes when the drag falls
    with refinement and, given three, the change shrinks)."""
    if len(resolutions) < 2:
        return []
    change = [abs(b - a) / abs(a) for a, b in zip(drags, drags[1:], strict=False)]
    ok = drags[-1] < drags[-2] and (len(change) < 2 or change[-1] < change[-2])
    trend = ", ".join(f"dx={dx:g}: {d:.4g} N" for dx, d in zip(resolutions, drags, strict=True))
    return [row(case, f"drag dx={resolutions[-2]:g} -> {resolutions[-1]:g} ({lattice})", drags[-2],
                drags[-1], passed=bool(ok),
                note=f"{trend}; relative changes {', '.join(f'{c:.1%}' for c in change)}")]


# ------------------------------------------------------------------------------------- free decay
def coast_ratio(speed: float, duration: float, mass: float, wetted: float, nu: float) -> float:
    """v(duration) / v(0) coasting against the turbulent friction line: dv/dt = -k v^1.8 (closed form)."""
    k = 0.5 * RHO * wetted * 0.074 * (BODY_LENGTH / nu) ** -0.2 / mass
    return float((speed**-0.8 + 0.8 * k * duration) ** -1.25 / speed)


def decay(lattice: str, dx: float, speed: float, duration: float, nu: float,
          tow_time: float) -> tuple[dict[str, np.ndarray], float]:
    """Per control step from the release (after `tow_time` s of towing at `speed`; 0: released from rest
    fluid): t (s, from the release), speed, lateral velocity (m/s, head frame), yaw rate (rad/s),
    max |joint| (deg); and the fish's physical mass (kg)."""
    fish = _physics(lattice, dx, nu=nu)
    fish.reset()
    if tow_time > 0:
        towing(fish, speed, tow_time)
    fish.data.qvel[:3] = (speed, 0.0, 0.0)  # heading 0: along +x
    mujoco.mj_forward(fish.model, fish.data)
    states = drive(fish, lambda t: np.zeros(N_JOINTS), duration)
    vel = np.array([s.body_frame(s.com_vel) for s in states])
    history = {"t_s": np.array([s.time for s in states]) - states[0].time, "speed": np.hypot(*vel.T),
               "v_lateral": vel[:, 1],
               "yaw_rate": np.array([s.yaw_rate for s in states]),
               "max_joint_deg": np.degrees(np.abs([s.joint_pos for s in states]).max(axis=1))}
    return history, float(fish.link_mass.sum())


@register("fish_free_decay")
def free_decay(quick: bool, out: Path, speed: float = 0.3, duration: float | None = None, nu: float = NU,
               dx_3d=None, dx_2d=None, tow_time: float = 0.5) -> list[dict]:
    """quick: D3Q19 at dx = 0.02 for 1 s; full: D3Q19 at 0.02 and 0.01, D2Q9 at 0.02, 2 s each; every run
    after a tow of `tow_time` s (its drag settles in ~0.5 s: module doc)."""
    duration = float(duration or (1.0 if quick else 2.0))
    sweeps = {"D3Q19": _resolutions(dx_3d, (0.02,) if quick else (0.02, 0.01)),
              "D2Q9": _resolutions(dx_2d, () if quick else (0.02,))}
    wetted, _ = body_areas()
    rows = []
    for lattice, resolutions in sweeps.items():
        for dx in resolutions:
            h, mass = decay(lattice, dx, speed, duration, nu, tow_time)
            _history(out, "free_decay", lattice, dx, h)
            tag = _tag(lattice, dx)
            v = h["speed"]
            rises = np.diff(v)
            worst = int(np.argmax(rises))
            rise = max(0.0, float(rises[worst]))
            ratio = float(v[-1] / v[0])
            rows.append(row("fish_free_decay", f"speed({duration:g} s)/speed(0) {tag}",
                            coast_ratio(speed, duration, mass, wetted, nu), ratio, passed=bool(0 < ratio < 1),
                            note="reference: coasting against the turbulent friction line; pass: it slowed"))
            rows.append(row("fish_free_decay", f"largest speed rise (m/s) {tag}", 0.0, rise,
                            passed=rise == 0.0,
                            note=f"released after a {tow_time:g} s tow; control steps of {h['t_s'][1]:g} s; "
                                 f"worst rise at {h['t_s'][worst + 1]:.2f} s after the release; "
                                 f"{int((rises > 0).sum())} of {len(rises)} steps rose"))
            half = len(v) // 2
            growth = {name: (float(np.abs(h[name][1:half]).max()), float(np.abs(h[name][half:]).max()))
                      for name in ("v_lateral", "yaw_rate", "max_joint_deg")}
            maxima = "first/second-half maxima: " + ", ".join(f"{name} {a:.3g}/{b:.3g}"
                                                              for name, (a, b) in growth.items())
            joint_early, joint_late = growth["max_joint_deg"]
            joints_ok = joint_late <= joint_early and joint_late < JOINT_TINY_DEG
            rows.append(row("fish_free_decay", f"max |joint| second half (deg) {tag}", joint_early,
                            joint_late, passed=bool(joints_ok),
                            note=f"reference: first half; {maxima}; pass: no growth and joints < "
                                 f"{JOINT_TINY_DEG:g} deg"))
            # sideways motion relative to the forward scales U and U / L: growing, or beyond DRIFT_TOL
            drift = {"v_lateral": 1.0 / speed, "yaw_rate": BODY_LENGTH / speed}
            side = max(growth[name][1] * scale for name, scale in drift.items())
            grew = [name for name in drift if growth[name][1] > growth[name][0]]
            rows.append(row("fish_free_decay", f"max |v_lateral| / U, |yaw rate| L / U second half {tag}",
                            0.0, side, passed=bool(not grew or side < DRIFT_TOL),
                            note=f"{maxima}; grew: {', '.join(grew) or 'none'}; pass: no growth, or below "
                                 f"{DRIFT_TOL:.0%} of the forward scales (a slow drift, not an oscillation)"))
    return rows


# ------------------------------------------------------------------------------------------- gait
def wave_targets(amplitude: float, frequency: float, phase_lag: float) -> Callable[[float], np.ndarray]:
    """Joint targets (rad) at time t: A_i sin(2 pi f t - i phi), A_i rising linearly to `amplitude` (rad)
    at the tail joint (A_i = amplitude (i + 1) / N_JOINTS)."""
    a = amplitude * np.arange(1, N_JOINTS + 1) / N_JOINTS
    lag = phase_lag * np.arange(N_JOINTS)
    return lambda t: a * np.sin(2 * math.pi * frequency * t - lag)


def swim(fish, targets: Callable[[float], np.ndarray], duration: float) -> dict[str, np.ndarray]:
    """`drive` `fish` from reset; per control step t (s), CoM x, y (m), heading (rad)."""
    fish.reset()
    states = drive(fish, targets, duration)
    pos = np.array([s.com_pos for s in states])
    return {"t_s": np.array([s.time for s in states]), "com_x": pos[:, 0], "com_y": pos[:, 1],
            "heading": np.array([s.heading for s in states])}


def forward_speed(h: dict[str, np.ndarray], span: float = 1.0) -> float:
    """Mean forward speed (BL/s) over the last `span` s: CoM displacement along the mean heading."""
    last = h["t_s"] >= h["t_s"][-1] - span - 1e-9
    i0 = int(np.argmax(last))
    head = math.atan2(np.sin(h["heading"][last]).mean(), np.cos(h["heading"][last]).mean())
    shift = np.array([h["com_x"][-1] - h["com_x"][i0], h["com_y"][-1] - h["com_y"][i0]])
    return float(shift @ [math.cos(head), math.sin(head)] / (h["t_s"][-1] - h["t_s"][i0]) / BODY_LENGTH)


@register("fish_gait")
def gait(quick: bool, out: Path, frequency: float = 2.0, amplitude_deg: float = 20.0,
         phase_lag: float = math.pi / 4, duration: float | None = None, span: float | None = None,
         nu: float = NU, dx_3d=None, dx_2d=None) -> list[dict]:
    """Travelling wave f = 2 Hz, tail joint 20 deg (peak commanded rate 2 pi f A = 251 deg/s, under the
    servo's 300 deg/s; joints ramp 4, 8, ..., 20 deg head to tail), phi = pi/4 per joint (wavelength
    8 joints ~ 1.3 BL). quick: 1.5 s, speed over the last 0.5 s (one period), D2Q9 at dx = 0.02, 0.01
    and D3Q19 at 0.02; full: 3 s, speed over the last second, both lattices at 0.02 and 0.01."""
    duration = float(duration or (1.5 if quick else 3.0))
    span = float(span or (0.5 if quick else 1.0))
    targets = wave_targets(math.radians(amplitude_deg), frequency, phase_lag)
    sweeps = {"D2Q9": _resolutions(dx_2d, (0.02, 0.01)),
              "D3Q19": _resolutions(dx_3d, (0.02,) if quick else (0.02, 0.01))}
    mj = swim(_mujoco_fish(), targets, duration)
    write_history(Path(out) / "fish_gait_mujoco.csv", mj)
    reference = forward_speed(mj, span)
    gait_note = (f"A_tail = {amplitude_deg:g} deg, f = {frequency:g} Hz, phi = {phase_lag:.4g} rad, "
                 f"{duration:g} s, speed over the last {span:g} s; reference: MuJoCo fidelity (inertia) "
                 f"{reference:.4f} BL/s")
    rows = []
    for lattice, resolutions in sweeps.items():
        speeds = []
        for dx in resolutions:
            h = swim(_physics(lattice, dx, nu=nu), targets, duration)
            _history(out, "gait", lattice, dx, h)
            speeds.append(forward_speed(h, span))
            rows.append(row("fish_gait", f"forward speed (BL/s) {_tag(lattice, dx)}", reference, speeds[-1],
                            passed=speeds[-1] > 0, note=gait_note + "; pass: swims forward"))
        if len(resolutions) >= 2:
            rows.append(row("fish_gait", f"speed dx={resolutions[-1]:g} vs {resolutions[-2]:g} ({lattice})",
                            speeds[-2], speeds[-1], tol=GAIT_AGREEMENT,
                            note=f"{GAIT_AGREEMENT:.0%} agreement between resolutions; " + gait_note))
    return rows


# --------------------------------------------------------------------------------------- momentum
def c_start(t: float) -> np.ndarray:
    """Bang-bang C-start: every joint at +60 deg for 0.2 s, then -60 deg for 0.2 s, then 0 (rad)."""
    side = 1.0 if t < CSTART_STAGE - 1e-9 else -1.0 if t < 2 * CSTART_STAGE - 1e-9 else 0.0
    return np.full(N_JOINTS, side * CSTART_ANGLE)


def momentum_run(dx: float, duration: float, window: tuple[float, float], nu: float,
                 body: str = "ib", coupling_intervals: int = 1) -> dict[str, np.ndarray]:
    """C-start in the closed box; per control step t (s), body and external-fluid momentum changes
    (kg m/s, x and y), heading (rad), CoM (m); `body`, `coupling_intervals`: LBMConfig's."""
    fish = _physics("D3Q19", dx, nu=nu, boundary="periodic", follow=False, window=window, body=body,
                    coupling_intervals=coupling_intervals)
    fish.reset()
    mass = fish.link_mass.sum()

    def sample(_, s):
        fluid = fish.fluid_momentum() - fish.interior_momentum()
        lag = fish.added_mass_in_transit()
        return np.concatenate([[s.time], mass * s.com_vel, fluid[:2], [s.heading], s.com_pos, lag[:2],
                               [fluid_mass(fish)]])

    rec = np.array(drive(fish, c_start, duration, sample))
    rec[:, 1:5] -= rec[0, 1:5]
    rec[:, -1] = rec[:, -1] / rec[0, -1] - 1.0
    names = ("t_s", "body_px", "body_py", "fluid_px", "fluid_py", "heading", "com_x", "com_y", "lag_px",
             "lag_py", "mass_drift")
    return dict(zip(names, rec.T, strict=True))


def fluid_mass(fish) -> float:
    """The fluid's mass in the window in lattice units: every level's nodes (each weighted by its cell
    volume), less the nodes inside a sharp skin, which are not fluid."""
    total = fish.fluid.total_mass()
    if fish.sharp is not None:
        total -= fish.sharp.solid_mass_momentum()[0] * fish.fluid.levels[-1].spacing ** fish.dim
    return float(total)


@register("fish_momentum")
def momentum(quick: bool, out: Path, dx=None, duration: float | None = None, window: float = 1.28,
             nu: float = NU, body: str = "ib", coupling_intervals: int = 1) -> list[dict]:
    """quick: dx = 0.02; full: dx = 0.02 and 0.01; both 1 s (one episode); `body`, `coupling_intervals`:
    LBMConfig's. Box
    `window` x `window` m x the tank depth. Heading and CoM are compared at the end with the MuJoCo
    fidelity under the same command."""
    duration = float(duration or 1.0)  # the env's episode, quick or full
    boundary = body  # (`body` below: the body's momentum)
    mj = swim(_mujoco_fish(), c_start, duration)
    mj_turn = math.degrees(math.remainder(mj["heading"][-1] - mj["heading"][0], 2 * math.pi))
    mj_shift = float(math.hypot(mj["com_x"][-1] - mj["com_x"][0], mj["com_y"][-1] - mj["com_y"][0]))
    rows = []
    for size in _resolutions(dx, (0.02,) if quick else (0.02, 0.01)):
        h = momentum_run(size, duration, (window, window), nu, boundary, coupling_intervals)
        label = "D3Q19" + ("" if boundary == "ib" else f"_{boundary}")
        label += "" if coupling_intervals == 1 else f"_i{coupling_intervals}"
        _history(out, "momentum", label, size, h)
        body = np.stack([h["body_px"], h["body_py"]], axis=1)
        fluid = np.stack([h["fluid_px"], h["fluid_py"]], axis=1)
        lag = np.stack([h["lag_px"], h["lag_py"]], axis=1)
        peak = float(np.linalg.norm(body, axis=1).max())
        error = np.linalg.norm(body + fluid, axis=1)
        closed = np.linalg.norm(body + fluid + lag, axis=1)
        worst = int(np.argmax(error))
        turn = math.degrees(math.remainder(h["heading"][-1] - h["heading"][0], 2 * math.pi))
        shift = float(math.hypot(h["com_x"][-1] - h["com_x"][0], h["com_y"][-1] - h["com_y"][0]))
        drift = np.abs(h["mass_drift"])
        tag = f"D3Q19 dx={size:g}, {duration:g} s" + ("" if boundary == "ib" else f", {boundary} body")
        tag += "" if coupling_intervals == 1 else f", {coupling_intervals} coupling intervals"
        rows += [
            row("fish_momentum", f"|dp_body + dp_fluid| over the episode / peak |p_body| ({tag})", 0.0,
                float(error[-1] / peak), tol=MOMENTUM_TOL,
                note="momentum changes from the start to the end of the episode"),
            row("fish_momentum", f"max |dp_body + dp_fluid| / peak |p_body| ({tag})", 0.0,
                float(error.max() / peak), tol=MOMENTUM_TOL,
                note=f"peak body momentum {peak:.4f} kg m/s; worst imbalance {error[worst]:.4f} kg m/s at "
                     f"t = {h['t_s'][worst]:.2f} s, at the end {error[-1]:.4f}; periodic box {window:g} m"),
            row("fish_momentum", f"|dp_body + dp_fluid + M_a lag| over the episode / peak |p_body| ({tag})",
                0.0, float(closed[-1] / peak), tol=MOMENTUM_TOL,
                note="with the added-mass momentum in transit, M_a (v_n+1 - v_n) of the last coupling "
                     f"interval, counted (at the end {np.linalg.norm(lag[-1]):.2e} kg m/s): the coupling's "
                     "one-interval lag"),
            row("fish_momentum", f"max |dp_body + dp_fluid + M_a lag| / peak |p_body| ({tag})", 0.0,
                float(closed.max() / peak), tol=MOMENTUM_TOL,
                note=f"largest added-mass momentum in transit {np.linalg.norm(lag, axis=1).max():.4f} "
                     "kg m/s"),
            row("fish_momentum", f"C-start heading change (deg) ({tag})", mj_turn, turn,
                passed=abs(turn) >= MIN_TURN_DEG,
                note=f"reference: MuJoCo fidelity, same command; pass: |turn| >= {MIN_TURN_DEG:g} deg"),
            row("fish_momentum", f"C-start CoM displacement (m) ({tag})", mj_shift, shift,
                passed=shift >= MIN_SHIFT,
                note=f"reference: MuJoCo fidelity, same command; pass: >= {MIN_SHIFT:g} m"),
            row("fish_momentum", f"max |fluid mass / start - 1| over the episode ({tag})", 0.0,
                float(drift.max()), passed=bool(drift.max() <= MASS_TOL),
                note=f"pass: <= {MASS_TOL:g} (issue 26); at the end {h['mass_drift'][-1]:+.2e}; moving-wall "
                     "bounce-back makes and destroys mass where the wall velocity varies along the skin"),
        ]
    return rows
