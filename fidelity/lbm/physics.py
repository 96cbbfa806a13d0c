"""High fidelity: the MuJoCo fish two-way coupled to a Taichi lattice-Boltzmann fluid.

MuJoCo's fluid model is off; every physics step (0.004 s):
1. MuJoCo poses the links (`mj_forward`); the fluid window follows the fish's
   centre of mass by whole cells (window.py; entering cells get still water);
2. `FishSurface` places Lagrangian markers on the skin by linear blend skinning, with their velocities;
3. `substeps` LBM steps (as many as the lattice Mach limit needs at `max_surface_speed`): each moves the
   markers along their velocities, applies multi-direct-forcing immersed boundary and streams/collides;
4. the marker forces, averaged over the substeps, become a force and torque per link (skinning weights),
   plus the inertial feedback below, into `xfrc_applied`; MuJoCo integrates the links with the PD servo
   (RK4, `mujoco_substeps` steps, the wrench held). With `coupling_intervals` n > 1 the physics step is
   cut into n intervals, each of 1/n of its finest LBM steps: after each the body moves on that
   interval's wrench (`mujoco_substeps` RK4 steps) and is posed again (n = 0: every finest step).

Stability of the explicit coupling (neutrally buoyant links, DESIGN.md §3). The immersed boundary force
contains the reaction of the fluid the body accelerates: that inside the skin (mass = the link's own,
for a neutrally buoyant fish) and the added mass outside (lateral strip theory: rho pi h^2 per length,
h the local half-height; ~2x the link mass for the body, ~60x for the caudal fin), made larger by the
diffuse interface, which drags the fluid about one cell beyond the skin along. Fed back explicitly,
this reaction lags one step, and a link whose fluid inertia exceeds its mass then oscillates with
growing amplitude. The scheme: each link carries in MuJoCo an extra, invisible mass M_a =
`added_mass` x rho pi (h + dx)^2 per length, and the fed-back wrench adds (M_int + M_a) a_c and
(I_int + I_a) alpha, with a_c, alpha the link's accelerations over the last step (the interior fluid
starts at rest): M_int a_c is the internal-fluid correction of Suzuki & Inamuro (2011, rigid
approximation) and M_a a_c cancels the extra mass again, so the net dynamics are unchanged up to the
one-step lag. A lagged fluid inertia m_f against a body of mass m + M_a is stable when
|M_a - m_f| < m + M_a, i.e. for any M_a above (m_f - m) / 2: over-estimating is safe (it only slows
the response to forces by about M_a / (m + m_f) physics steps). State readouts (centre of mass, its
velocity) use the physical masses only.

Body boundary (`body`): "sharp" (the default): the link-wise skin of sharp.py on the fish's pieces
(fish_shape.py), free-slip by default (`wall`), posed at the middle of each finest step by each link's
rigid motion; its momentum exchange replaces steps 2-4's markers and forces, the fluid inside the skin is
not fluid (no internal-fluid term), and the carried added mass drops the diffuse interface's extra cell.
Or "ib": the immersed boundary of steps 2-4 (the default before 2026-12-24, `BODY_BEFORE_SHARP`). The
default couples every finest LBM step (`coupling_intervals=0`); why, and what converges how far, in
docs/validation.md ("Sharp body") and docs/lbm.md.

Lattice: D3Q19 in the 3-D window, or D2Q9 for the fish's horizontal section (`lattice="D2Q9"`), where
forces per unit depth are multiplied by each link's mean body height (the fin's mean span on the fin;
fish_surface.py explains why not the height at each marker). Lattice units inside the
solver; SI units and the world frame here.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, fields, replace

import mujoco
import numpy as np

from fidelity.body import N_LINKS, FishBody, ServoConfig
from fidelity.lbm import boundary as bc
from fidelity.lbm import runtime
from fidelity.lbm.composite import composite_frame
from fidelity.lbm.fish_shape import FIN, N_PARTS, FishShape
from fidelity.lbm.fish_surface import FishSurface, link_heights, profile_from_model
from fidelity.lbm.geometry import MarkerSet
from fidelity.lbm.immersed import ImmersedBoundary
from fidelity.lbm.refine import RefinedLBM, round_patch
from fidelity.lbm.render import FIELD_KINDS, UNITS, field_frame, outline_from_sides
from fidelity.lbm.sharp import SharpBoundary
from fidelity.lbm.solver import LBMDivergenceError
from fidelity.lbm.units import Units
from fidelity.lbm.window import Window

LATTICES = ("D3Q19", "D2Q9")
BODIES = ("ib", "sharp")
WALLS = ("no_slip", "slip")
# The body options as they were before the sharp body became the default (2026-12-24): the rows of the fish
# validation cases that name no body, and LBM runs whose config.yaml names none of these keys, used them.
BODY_BEFORE_SHARP = {"body": "ib", "wall": "no_slip", "coupling_intervals": 1}
DEFAULT_VMAX = {"vorticity": 30.0, "speed": 0.5}  # colour scales of rendered fields: 1/s, m/s


@dataclass(frozen=True)
class LBMConfig:
    """Fluid, domain and coupling settings (SI units)."""

    dx: float = 0.02  # m, cell size of the fluid window (the coarsest level)
    levels: int = 1  # grid levels: each further one halves the cell size in a box around the fish (refine.py)
    patch_margin: int = 6  # cells of each level between the fish's reach and the interface of its box
    lattice: str = "D3Q19"  # or "D2Q9": the horizontal section, 2-D
    window: tuple[float, float] = (1.28, 1.04)  # m, x-y size of the moving fluid window (whole tank depth)
    tank: tuple[float, float, float] = (3.6, 3.6, 0.5)  # m, the world: x, y, depth (free-slip floor/top)
    nu: float = 1.0e-6  # m^2/s, kinematic viscosity (water)
    rho: float = 1000.0  # kg/m^3, fluid density
    collision: str = "regularized"
    smagorinsky: float = 0.1  # LES constant (0: off)
    sponge: float = 0.1  # m, absorbing layer inside the far-field x/y faces
    boundary: str = "far_field"  # x/y faces: "far_field" (with sponge) or "periodic" (closed system)
    follow: bool = True  # move the window with the fish
    follow_threshold: int = 1  # cells of drift before the window moves
    max_surface_speed: float = 2.0  # m/s, fastest skin speed expected (bang-bang C-start in MuJoCo: 1.9)
    max_lattice_speed: float | None = None  # cells/step allowed at max_surface_speed; None: `lattice_speed`
    body: str = "sharp"  # the body boundary: "sharp" (link-wise, sharp.py) or "ib" (the immersed boundary)
    wall: str | None = None  # the sharp body's wall: "slip" (free slip along the skin, sharp.py; None: the
    # default) or "no_slip"; the immersed boundary is no-slip (`body_wall`)
    ib_iterations: int = 3  # multi-direct forcing passes
    kernel: str = "roma3"  # IB delta kernel
    retraction: float = 0.0  # near-body cells: the fish's markers lie this far inside its skin (fish_surface)
    added_mass: float = 2.0  # factor on the added mass rho pi (h + dx)^2 per length carried by each link
    mujoco_substeps: int = 4  # MuJoCo RK4 steps per coupling interval, the fluid wrench held
    coupling_intervals: int = 0  # coupling intervals per physics step: the body moves after each (0: every
    # finest LBM step, docs/validation.md "Sharp body, session 19"; 1: the coupling of the first versions)
    check_every: int = 25  # LBM steps between divergence checks
    arch: str = "cpu"  # Taichi backend: "cpu", "auto", "cuda", ...

    def __post_init__(self):
        if self.body not in BODIES:
            raise ValueError(f"unknown body boundary {self.body!r}; choose one of {BODIES}")
        if self.wall is not None and self.wall not in WALLS:
            raise ValueError(f"unknown wall {self.wall!r}; choose one of {WALLS} (None: the body's own)")
        if self.wall == "slip" and self.body != "sharp":
            raise ValueError("wall='slip' needs the sharp body boundary: set body='sharp'")
        if self.lattice not in LATTICES:
            raise ValueError(f"unknown lattice {self.lattice!r}; choose one of {LATTICES}")
        if self.boundary not in ("far_field", "periodic"):
            raise ValueError(f"boundary must be 'far_field' or 'periodic', got {self.boundary!r}")
        if not (self.dx > 0 and self.max_surface_speed > 0 and 0 < self.lattice_speed <= 0.4):
            raise ValueError("dx and max_surface_speed must be > 0 and max_lattice_speed in (0, 0.4]")
        if self.mujoco_substeps < 1:
            raise ValueError(f"mujoco_substeps must be >= 1, got {self.mujoco_substeps}")
        if self.coupling_intervals < 0:
            raise ValueError(f"coupling_intervals must be >= 0 (0: every finest LBM step), got "
                             f"{self.coupling_intervals}")
        if self.added_mass < 0:
            raise ValueError(f"added_mass factor must be >= 0, got {self.added_mass}")
        if self.levels < 1 or self.patch_margin < 4:
            raise ValueError(f"levels must be >= 1 and patch_margin >= 4 cells (the immersed boundary's "
                             f"support and the interface), got {self.levels} and {self.patch_margin}")

    @property
    def body_wall(self) -> str:
        """The body's wall: `wall`, by default "slip" for the sharp body (water's Stokes layer is far thinner
        than a cell, and a no-slip sharp wall drags along a layer of fluid about a cell thick: docs/
        validation.md "Sharp body, session 17"); the immersed boundary is no-slip."""
        return self.wall or ("slip" if self.body == "sharp" else "no_slip")

    @property
    def near_body_dx(self) -> float:
        """m, the cell size around the fish: that of the finest level."""
        return self.dx / 2 ** (self.levels - 1)

    @property
    def lattice_speed(self) -> float:
        """Cells per LBM step of the fastest skin point (at `max_surface_speed`): `max_lattice_speed`, or by
        default 0.2 (lattice Mach 0.35) in 3-D; in 2-D 0.2 down to a near-body spacing of 0.01 m and
        0.2 sqrt(spacing / 0.01 m) below it. The 2-D fin is a line whose ends are sharp edges: the flow
        round an edge grows like (chord / distance)^(1/2), so its peak in the finest cells grows as they
        shrink, and D2Q9 at 0.005 m diverged at 0.2 (t = 0.72 s, |u| = 0.54 cells/step at the fin); the
        square root keeps that peak where 0.01 m ran (docs/validation.md)."""
        if self.max_lattice_speed is not None:
            return self.max_lattice_speed
        if self.lattice == "D3Q19":
            return 0.2
        return 0.2 * min(1.0, math.sqrt(self.near_body_dx / 0.01))


RESOLUTIONS = {
    "cpu": {"dx": 0.02},  # the reference simulator's own setting (N = 50 cells per metre)
    "fine": {"dx": 0.01},
    "gpu": {"dx": 0.005, "arch": "auto"},  # for a CUDA machine
    "refined": {"dx": 0.02, "levels": 2},  # near-body 0.01 m in a box around the fish
    "refined2": {"dx": 0.02, "levels": 3},  # near-body 0.005 m
    "refined3": {"dx": 0.02, "levels": 4},  # near-body 0.0025 m: for convergence checks (minutes per s)
}


def make_config(resolution: str = "cpu", **overrides) -> LBMConfig:
    """The preset `resolution` (a key of RESOLUTIONS) with field overrides (e.g. lattice="D2Q9")."""
    if resolution not in RESOLUTIONS:
        raise ValueError(f"unknown resolution {resolution!r}; choose one of {sorted(RESOLUTIONS)}")
    names = {f.name for f in fields(LBMConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"unknown LBM option(s) {unknown}; valid: {sorted(names)}")
    overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}  # YAML lists
    return replace(LBMConfig(), **{**RESOLUTIONS[resolution], **overrides})


@dataclass(frozen=True)
class StripInertia:
    """Per link (N_LINKS,): mass (kg), centroid (N_LINKS, 3) in the link frame (m) and yaw inertia about
    it (kg m^2) of a mass distribution along the body."""

    mass: np.ndarray
    centroid: np.ndarray
    inertia: np.ndarray


def strip_inertia(profile, per_length, n: int = 4000) -> StripInertia:
    """Integrate a mass per length `per_length(s, half_width, half_height)` (kg/m) over each link."""
    root, tip, span_root, span_tip = profile.fin
    s = (np.arange(n) + 0.5) * tip / n
    w, h = profile.at(s)
    fin = (s > profile.s[-1]) & (s <= tip)
    w, h = np.where(fin, 0.0, w), np.where(fin, np.interp(s, [root, tip], [span_root, span_tip]), h)
    mu = per_length(s, w, h) * (tip / n)
    link = profile.link_of(s)
    mass = np.bincount(link, mu, N_LINKS)
    c = np.bincount(link, mu * s, N_LINKS) / np.maximum(mass, 1e-300)  # arc length from the nose (m)
    inertia = np.bincount(link, mu * (s - c[link]) ** 2, N_LINKS)
    local = np.zeros((N_LINKS, 3))
    local[:, 0] = profile.link_starts - c  # each link's frame points nose-wards along +x
    return StripInertia(mass, local, inertia)


class LBMFishPhysics(FishBody):
    """The fish in the LBM fluid (see module doc). `resolution` picks a preset of `RESOLUTIONS`; any
    `LBMConfig` field can be overridden by keyword (e.g. `lattice="D2Q9"`, `nu=1e-4`, `window=(1.0, 1.0)`)."""

    def __init__(self, resolution: str = "cpu", servo: ServoConfig = ServoConfig(), control_dt: float = 0.02,
                 physics_dt: float = 0.004, **options):
        self.config = cfg = make_config(resolution, **options)
        self.dim = 3 if cfg.lattice == "D3Q19" else 2
        runtime.init(cfg.arch)
        cells_per_step = cfg.max_surface_speed * physics_dt / cfg.dx  # at the fastest skin point
        self.substeps = max(1, math.ceil(cells_per_step / cfg.lattice_speed))
        self.units = Units(dx=cfg.dx, dt=physics_dt / self.substeps, nu=cfg.nu, rho=cfg.rho)
        fine = 2 ** (cfg.levels - 1)  # the finest level's steps per window step
        self.near_units = Units(dx=cfg.near_body_dx, dt=self.units.dt / fine, nu=cfg.nu, rho=cfg.rho)
        finest_steps = self.substeps * fine  # finest-level LBM steps per physics step
        self.coupling_intervals = cfg.coupling_intervals or finest_steps
        if finest_steps % self.coupling_intervals:
            choices = [n for n in range(1, finest_steps + 1) if finest_steps % n == 0]
            raise ValueError(f"coupling_intervals={cfg.coupling_intervals} does not divide the "
                             f"{finest_steps} finest LBM steps of a physics step; choose one of {choices} "
                             "(or 0: every finest step)")
        self._interval_steps = finest_steps // self.coupling_intervals
        self._interval_dt = float(physics_dt) / self.coupling_intervals
        super().__init__(servo=servo, control_dt=control_dt, physics_dt=physics_dt)

    # ------------------------------------------------------------------------------- model and fluid
    def _configure(self, spec: mujoco.MjSpec) -> None:
        """No MuJoCo fluid; each link gets an invisible added-mass geom (module doc). MuJoCo integrates
        with RK4 in `mujoco_substeps` steps per coupling interval: the semi-implicit Euler step of the MuJoCo
        fidelity loses linear momentum in O(dt) when the heavy added-mass geoms spin (measured in a
        bang-bang C-start without fluid: 0.098 kg m/s at dt = 1 ms; RK4: 1e-5)."""
        super()._configure(spec)
        spec.option.timestep = self._interval_dt / self.config.mujoco_substeps
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
        plain = spec.copy().compile()
        links = [plain.body(f"link{i}").id for i in range(N_LINKS)]
        self._physical = (plain.body_mass[links].copy(), plain.body_ipos[links].copy())
        profile = profile_from_model(plain)
        rho, factor = self.config.rho, self.config.added_mass
        sharp = self.config.body == "sharp"
        # the diffuse interface drags fluid about one cell beyond the skin; a sharp skin does not
        dx = 0.0 if sharp else self.config.near_body_dx
        added = strip_inertia(profile, lambda s, w, h: factor * rho * math.pi * (h + dx) ** 2)
        if sharp:  # no fluid inside a sharp skin
            inside = strip_inertia(profile, lambda s, w, h: 0.0 * w)
        elif self.dim == 3:  # fluid inside the skin: elliptical sections
            inside = strip_inertia(profile, lambda s, w, h: rho * math.pi * w * h)
        else:  # the 2-D section's area, per unit depth, times the link's height (FishSurface's depth)
            depth = link_heights(profile)
            inside = strip_inertia(profile, lambda s, w, h: rho * 2.0 * w * depth[profile.link_of(s)])
        self._inside, self._added = inside, added
        for i in range(N_LINKS):
            if added.mass[i] <= 0:
                continue
            geom = spec.body(f"link{i}").add_geom()
            geom.name = f"added_mass{i}"
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            half = math.sqrt(3.0 * added.inertia[i] / added.mass[i])  # box of yaw inertia M (2a)^2 / 12
            geom.size = [max(half, 1e-4), 1e-4, 1e-4]
            geom.pos = added.centroid[i]
            geom.mass = added.mass[i]
            geom.contype = geom.conaffinity = 0
            geom.group = 5
            geom.rgba = [0.0, 0.0, 0.0, 0.0]

    def _build(self) -> None:
        cfg, dx, near = self.config, self.config.dx, self.near_units
        # the fish's own masses, not the added ones: the centre of mass that centres the window and sizes
        # the refined boxes (before 2026-12-24 they were set after the boxes, which then held the reach from
        # the centre of the added masses too)
        self.link_mass, self.link_com = self._physical
        cells = [int(round(v / dx)) for v in cfg.window]
        cells[0] = 8 * math.ceil(cells[0] / 8)  # whole lanes of 8 cells along x: the fast kernel layout
        if self.dim == 3:
            cells.append(int(round(cfg.tank[2] / dx)))
        self.window = Window(tuple(cells), dx, cfg.tank)
        self.surface = FishSurface(self.model, spacing=near.dx, dim=self.dim,
                                   retraction=cfg.retraction * near.dx)
        sponge = int(round(cfg.sponge / dx)) if cfg.boundary == "far_field" else 0
        side = bc.Face(cfg.boundary, sponge=sponge)
        faces = {"x-": side, "x+": side, "y-": side, "y+": side}
        if self.dim == 3:
            faces.update({"z-": "free_slip", "z+": "free_slip"})
        self.window.centre_on(self.centre_of_mass()[0])
        pose = self.surface.pose(self.data)
        self.fluid = RefinedLBM(tuple(cells), lattice=cfg.lattice, nu=self.units.nu_lattice,
                                collision=cfg.collision, smagorinsky=cfg.smagorinsky,
                                boundaries=bc.Boundaries(faces=faces, ambient_u=(0.0,) * self.dim),
                                patches=self._patches(pose.positions, sponge), check_every=cfg.check_every,
                                max_velocity=0.5)
        self.solver = self.fluid.root  # the window's grid
        self._margin = sponge + 2.0  # cells a marker must keep from the x/y faces (+ kernel support)
        self._weight_scale = 1.0 / near.dx ** (self.dim - 1)  # m^(dim-1) -> cells^(dim-1), x 1 cell thick
        self._force_scale = near.rho * near.dx ** (self.dim + 1) / near.dt**2  # lattice -> N (2-D: N per m)
        self.timing = dict.fromkeys(("lbm", "ib", "mujoco", "python"), 0.0)
        if cfg.body == "sharp":
            self.ib = None
            self.fish_shape = FishShape(profile_from_model(self.model), near.dx, self.dim)
            self.sharp = SharpBoundary(self.fluid.finest, N_PARTS, profile=self.fish_shape.profile,
                                       capacity=self.fish_shape.capacity(), slip=cfg.body_wall == "slip")
            self.fluid.finest.force_box = None
        else:
            markers = MarkerSet(self._near_cells(self.window.to_lattice(pose.positions)),
                                pose.weights * self._weight_scale,
                                np.zeros(len(pose.weights), dtype=np.int64))
            self.ib = ImmersedBoundary(self.fluid.finest, markers, kernel=cfg.kernel,
                                       iterations=cfg.ib_iterations)
            self.sharp = None
        self._outline = FishSurface(self.model, spacing=0.5 * dx, dim=2)

    def _patches(self, skin: np.ndarray, sponge: int) -> list:
        """Boxes of the finer levels, each in its parent's cells, centred on the window: the finest holds the
        fish's reach (the farthest skin point from the centre of mass, in x-y and in z, plus the window's
        one-cell follow slack) and `patch_margin` of its cells; each coarser one holds the next with
        `patch_margin` of its own cells."""
        cfg, shape = self.config, self.window.shape
        com = self.centre_of_mass()[0]
        reach = [float(np.hypot(*(skin[:, :2] - com[:2]).T).max()) + cfg.dx]
        if self.dim == 3:
            reach.append(float(np.abs(skin[:, 2]).max()))  # the fish swims in the plane z = 0
        half = []  # per level, finest last: half sizes (m) per axis
        inner = np.array([reach[0]] * 2 + reach[1:])
        for k in range(cfg.levels - 1, 0, -1):
            inner = inner + cfg.patch_margin * cfg.dx / 2**k
            half.insert(0, inner)
        centre = (np.asarray(shape) - 1) / 2  # root cells
        patches, origin, spacing = [], np.zeros(self.dim), 1.0
        for k, h in enumerate(half, start=1):
            c = (centre - origin) / spacing  # the window's centre in parent cells
            lo = np.floor(c - h / (cfg.dx * spacing)).astype(int)
            hi = np.ceil(c + h / (cfg.dx * spacing)).astype(int)
            lo, hi = (np.asarray(v) for v in round_patch(lo, hi))
            inside = np.all(lo[:2] >= sponge + 2) and np.all(hi[:2] <= np.asarray(shape[:2]) - sponge - 3)
            if k == 1 and not inside:
                raise ValueError(f"the refined box around the fish ({2 * h[0]:.2f} m) overlaps the window's "
                                 f"sponge; enlarge `window` (now {cfg.window} m) or lower `patch_margin`")
            patches.append((tuple(lo), tuple(hi)))
            origin, spacing = origin + spacing * lo, spacing / 2
        return patches

    def _near_cells(self, window_cells: np.ndarray) -> np.ndarray:
        """Window (level-0) lattice coordinates (n, dim) -> the finest level's lattice coordinates."""
        finest = self.fluid.levels[-1]
        return (window_cells - finest.origin) / finest.spacing

    # ------------------------------------------------------------------------------- FishPhysics
    def reset(self, seed: int | None = None, heading: float = 0.0):
        state = super().reset(seed, heading)
        self.window.centre_on(state.com_pos)
        self.fluid.initialize(1.0)
        if self.sharp is not None:
            mujoco.mj_forward(self.model, self.data)
            self.sharp.initialize(self.fish_shape.rows(*self._link_frames()))
            self.sharp.take_impulse()
        else:
            self.ib.clear()
            self.ib.take_force_sum()
            self.fluid.finest.force.fill(0.0)
        self._prev_motion = None  # body motion at the start of the last coupling interval (None: no step yet)
        self._interior_motion = None  # rigid motion of the fluid inside the skin (None: at rest)
        self.fluid_wrench = np.zeros((N_LINKS, 6))
        self._mach_warned = False
        self.steps = 0
        return state

    def _advance(self, n: int) -> None:
        for _ in range(n):
            self._physics_step()

    def _physics_step(self) -> None:
        m, d, clock = self.model, self.data, time.perf_counter
        t0, spent = clock(), dict(self.timing)
        self._timed("mujoco", mujoco.mj_forward, m, d)
        if self.config.follow:
            move = self.window.follow(self.centre_of_mass()[0], self.config.follow_threshold)
            self.fluid.shift(move)
            if self.sharp is not None:
                self.sharp.shift(move * 2 ** (len(self.fluid.levels) - 1))
        pose = self.surface.pose(d)
        cells = self.window.to_lattice(pose.positions)
        if self.window.margin(cells) < self._margin:
            raise RuntimeError(
                f"t = {d.time:.3f} s: the fish came within {self.window.margin(cells):.1f} cells of the "
                f"fluid window's edge (needs {self._margin:g}: sponge + kernel support); the window reached "
                f"the tank wall or is too small: enlarge `window` (now {self.config.window} m) or enable "
                "`follow`")
        self._check_patch(self._near_cells(cells))
        near = self.near_units
        self._check_mach(pose.velocities[:, : self.dim] * (near.dt / near.dx))
        interval = self._interval_steps
        apply, applied, in_hooks, impulse = self._timed("ib", self._body_boundary, pose), 0, 0.0, 0.0

        def before_finest() -> None:  # the body on the finest level for its coming step
            nonlocal pose, apply, applied, in_hooks, impulse
            ta = clock()
            if applied == interval:  # the coupling interval is over: move the body, then pose it anew
                impulse = impulse + self._couple(pose, applied)
                self._timed("mujoco", mujoco.mj_forward, m, d)
                pose = self._timed("ib", self.surface.pose, d) if self.ib is not None else None
                apply, applied = self._timed("ib", self._body_boundary, pose), 0
            self._timed("ib", apply, applied)
            applied += 1
            in_hooks += clock() - ta

        tb = clock()
        for k in range(self.substeps):
            try:
                self.fluid.step(1, before_finest=before_finest)
            except LBMDivergenceError as err:
                raise LBMDivergenceError(f"t = {d.time:.3f} s (physics step {self.steps}, LBM substep {k}): "
                                         f"{err}") from err
        self.timing["lbm"] += clock() - tb - in_hooks
        impulse = impulse + self._couple(pose, applied)
        self.fluid_wrench = impulse / self.coupling_intervals  # N, N m: mean over the physics step
        self.steps += 1
        accounted = sum(self.timing[k] - spent[k] for k in ("mujoco", "lbm", "ib"))
        self.timing["python"] += clock() - t0 - accounted

    def _timed(self, part: str, fn, *args):
        """fn(*args), its wall time added to `timing[part]`."""
        t0 = time.perf_counter()
        out = fn(*args)
        self.timing[part] += time.perf_counter() - t0
        return out

    def _body_boundary(self, pose):
        """For the coupling interval starting at the state in `data` (with `pose`, the skin's markers for the
        immersed boundary): a function of the interval's finest step t that places the body on the finest
        level for that step: the sharp skin at its middle (each link's rigid motion), the markers at its
        start."""
        if self.sharp is not None:
            coms = self.data.xipos[self._links]  # moments about each link's CoM (the fin's: the last's)
            refs = self._near_cells(self.window.to_lattice(np.concatenate([coms, coms[-1:]])))
            frames = self._link_frames()
            return lambda t: self.sharp.apply(self.fish_shape.rows(*frames, t + 0.5), refs)
        near = self.near_units
        cells = self._near_cells(self.window.to_lattice(pose.positions))
        speed = pose.velocities[:, : self.dim] * (near.dt / near.dx)
        weights = pose.weights * self._weight_scale

        def place(t: int) -> None:
            self.ib.set_markers(cells + t * speed, speed, weights if t == 0 else None)
            self.ib.apply()
            self.fluid.finest.force_box = self.ib.box()
        return place

    def _couple(self, pose, applied: int) -> np.ndarray:
        """End a coupling interval of `applied` finest steps: the fluid's wrench on the links over it (plus
        the internal-fluid term) and the added-mass compensation into `xfrc_applied`, and MuJoCo through
        the interval with them held. Returns the fluid's wrench (N_LINKS, 6) N, N m times the interval's
        share of the physics step."""
        if self.sharp is not None:
            hydro = self._timed("ib", self._sharp_wrench, applied)
        else:
            hydro = self._timed("ib", self._ib_wrench, pose, applied)
        internal, compensation = self._inertial_feedback()
        self.data.xfrc_applied[self._links] = hydro + internal + compensation
        self._timed("mujoco", mujoco.mj_step, self.model, self.data, self.config.mujoco_substeps)
        return hydro + internal

    def _ib_wrench(self, pose, applied: int) -> np.ndarray:
        """The immersed boundary's marker forces over the last `applied` finest steps as the fluid's
        wrench on each link (N_LINKS, 6) N, N m about its CoM (2-D: per unit depth times each marker's)."""
        forces = self.ib.take_force_sum() * (-self._force_scale / applied)
        if self.dim == 2:
            forces = np.concatenate([forces * pose.depth[:, None], np.zeros((len(forces), 1))], axis=1)
        return self.surface.link_wrenches(self.data, pose, forces)

    def _sharp_wrench(self, applied: int) -> np.ndarray:
        """The momentum the sharp skin took from the fluid over the last `applied` finest steps as the
        fluid's wrench on each link (N_LINKS, 6) N, N m about its CoM; the fin's onto the last link (2-D:
        per unit depth times each part's depth, FishShape.depth)."""
        impulse = self.sharp.take_impulse() * (self._force_scale / applied)
        impulse[:, 3:] *= self.near_units.dx
        if self.dim == 2:
            impulse *= self.fish_shape.depth[:, None]
        wrench = impulse[:N_LINKS].copy()
        wrench[-1] += impulse[FIN]
        return wrench

    def _link_frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The link frames of the state in `data` as FishShape.rows takes them: origins (N_LINKS, 3) in the
        finest level's cells, yaw (N_LINKS,) rad, origin velocities in its cells per step, yaw rates in rad
        per its step (computed once per coupling interval; the pieces of each finest step follow)."""
        near, d = self.near_units, self.data
        origin, velocity = self.link_points(np.zeros((N_LINKS, 3)))
        rot = d.xmat[self._links]
        yaw = np.arctan2(rot[:, 3], rot[:, 0])
        speed, spin = velocity[:, : self.dim] * (near.dt / near.dx), d.cvel[self._links, 2] * near.dt
        return self._near_cells(self.window.to_lattice(origin)), yaw, speed, spin

    def _inertial_feedback(self) -> tuple[np.ndarray, np.ndarray]:
        """Two (N_LINKS, 6) wrenches about each link's centre of mass over the last coupling interval: the
        internal-fluid term (M_int a_int, I_int alpha_int), a_int the acceleration of the fluid inside the
        skin, which starts at rest and then moves with the link; the added-mass compensation (M_a a,
        I_a alpha) with the link's own acceleration (zero at the first step)."""
        at_rest = (0.0, 0.0)
        inside, self._interior_motion = self._strip_wrench(self._inside, self._interior_motion or at_rest)
        added, self._prev_motion = self._strip_wrench(self._added, self._prev_motion)
        return inside, added

    def _strip_wrench(self, strip: StripInertia, prev):
        """Wrench (N_LINKS, 6) of `strip` accelerated from the motion `prev` (centroid velocity (N_LINKS, 3)
        m/s, yaw rate (N_LINKS,) rad/s; None: no wrench) to the links' motion now, and the motion now."""
        centroid, vel = self.link_points(strip.centroid)
        spin = self.data.cvel[self._links, 2]
        wrench = np.zeros((N_LINKS, 6))
        if prev is not None:
            prev_vel, prev_spin = prev
            force = strip.mass[:, None] * (vel - prev_vel) / self._interval_dt
            wrench[:, :3] = force
            wrench[:, 3:] = np.cross(centroid - self.data.xipos[self._links], force)
            wrench[:, 5] += strip.inertia * (spin - prev_spin) / self._interval_dt
        return wrench, (vel, spin)

    def added_mass_in_transit(self) -> np.ndarray:
        """Momentum (3,) kg m/s held by the added masses M_a that their compensation has not returned yet:
        M_a (v_now - v at the start of the last coupling interval), v the added strips' centroid velocities
        (zero before the first step). The compensation lags one step (module doc), so the body's physical
        momentum change equals the fluid's wrench impulse minus this."""
        if self._prev_motion is None:
            return np.zeros(3)
        _, vel = self.link_points(self._added.centroid)
        return self._added.mass @ (vel - self._prev_motion[0])

    def fluid_momentum(self) -> np.ndarray:
        """Momentum (3,) kg m/s of all the fluid in the window (3-D; for 2-D, per m of depth, (2,))."""
        u = self.units
        total = self.fluid.total_momentum()
        if self.sharp is not None:  # the nodes inside a sharp skin are not fluid
            total = total - self.sharp.solid_mass_momentum()[1] * self.fluid.levels[-1].spacing ** self.dim
        return total * u.rho * u.dx ** (self.dim + 1) / u.dt

    def interior_momentum(self) -> np.ndarray:
        """Momentum (3,) kg m/s of the fluid inside the skin as the coupling books it: moving rigidly with
        the links at the start of the last coupling interval (zero before the first step); the internal-fluid
        forces fed back so far add up to exactly this. Part of fluid_momentum()."""
        if self._interior_motion is None:
            return np.zeros(3)
        return self._inside.mass @ self._interior_motion[0]

    # ------------------------------------------------------------------------------- fields and images
    def field(self, kind: str) -> np.ndarray:
        """The flow in the window's horizontal mid-plane, SI: "vorticity" (z component, 1/s) or "speed"
        (m/s), on the finest level's cells over the whole window ((nx, ny) window cells times 2^(levels - 1)
        each way; each level drawn where it exists, nearest node). The array spans `window.extent()`."""
        if kind not in FIELD_KINDS:
            raise ValueError(f"unknown field {kind!r}; choose one of {FIELD_KINDS}")
        n = 2 ** (len(self.fluid.levels) - 1)  # finest cells per window cell
        out = None
        for level in self.fluid.levels:
            values = self._level_field(level, kind)
            if out is None:
                out = np.repeat(np.repeat(values, n, axis=0), n, axis=1)
                continue
            size = int(round(level.spacing * n))  # finest cells per node of this level
            end = 2 * level.span + 1  # the ring's last node (beyond: unused)
            block = np.repeat(np.repeat(values[: end[0], : end[1]], size, axis=0), size, axis=1)
            start = np.floor((level.origin[:2] - level.spacing / 2 + 0.5) * n).astype(int)
            out[start[0]: start[0] + block.shape[0], start[1]: start[1] + block.shape[1]] = block
        return out

    def _level_field(self, level, kind: str) -> np.ndarray:
        """`field` on one level's nodes, (nx, ny) of its grid, at the window's mid-plane."""
        solver, dt = level.solver, self.units.dt * level.spacing
        z = None
        if self.dim == 3:
            z = int(round(((self.solver.shape[2] - 1) / 2 - level.origin[2]) / level.spacing))
        if kind == "vorticity":
            omega = solver.vorticity()
            return (omega[:, :, z, 2] if self.dim == 3 else omega) / dt
        vel = solver.velocity()
        vel = vel[:, :, z] if self.dim == 3 else vel
        return np.sqrt((vel**2).sum(axis=-1)) * self.units.dx / self.units.dt

    def _check_patch(self, cells: np.ndarray) -> None:
        """Refuse markers (finest-level cells) within 4 cells of the finest level's interface."""
        if len(self.fluid.levels) == 1:
            return
        end = 2 * self.fluid.levels[-1].span
        gap = float(min(cells.min(), (end - cells).min()))
        if gap < 4:
            raise RuntimeError(f"t = {self.data.time:.3f} s: the fish came within {gap:.1f} cells of the "
                               "finest refined box's interface (needs 4: kernel support and the interface "
                               f"layers); raise `patch_margin` (now {self.config.patch_margin})")

    def outline(self) -> np.ndarray:
        """The fish's horizontal outline now, (K, 2) world m (nose, left side, fin, right side)."""
        pos = self._outline.pose(self.data).positions[:, :2]
        n = self._outline.n_along
        return outline_from_sides(pos[:n], pos[n:2 * n], pos[2 * n:])

    def render(self, width: int = 640, height: int = 480, camera: str = "top", overlay=None,
               vmax: float | None = None) -> np.ndarray:
        """RGB frame: a MuJoCo camera ("top", "angled"), a flow field ("vorticity", "speed") of the
        window's mid-plane with the fish outline, or a camera's shaded fish over the field behind it
        ("top:vorticity", "angled:speed", ...: composite.py); `vmax` fixes the field's colour scale (1/s or
        m/s)."""
        view, _, kind = camera.rpartition(":")
        if kind not in FIELD_KINDS:
            return super().render(width, height, camera=camera, overlay=overlay)
        vmax = DEFAULT_VMAX[kind] if vmax is None else vmax
        if view:
            return composite_frame(self, kind, width, height, camera=view, vmax=vmax, overlay=overlay,
                                   label=(overlay.label if overlay is not None and overlay.label else
                                          f"t = {self.data.time:.2f} s  {kind}"))
        return field_frame(self.field(camera), self.window.extent(), camera, outline=self.outline(),
                           vmax=vmax, width=width, height=height,
                           label=f"t = {self.data.time:.2f} s  {camera} (scale {vmax:g} {UNITS[camera]})")

    def _check_mach(self, lattice_velocity: np.ndarray) -> None:
        fastest = float(np.sqrt((lattice_velocity**2).sum(axis=1).max()))
        if fastest > self.config.lattice_speed * 1.25 and not self._mach_warned:
            self._mach_warned = True
            warnings.warn(f"t = {self.data.time:.3f} s: a skin point moves at {fastest:.3f} cells per LBM "
                          f"step (lattice Mach {fastest * math.sqrt(3):.2f}), above the lattice speed "
                          f"{self.config.lattice_speed:.3g}; raise max_surface_speed to take more substeps",
                          RuntimeWarning, stacklevel=4)
