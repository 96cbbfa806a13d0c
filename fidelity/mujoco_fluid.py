"""Low fidelity: the fish in MuJoCo's built-in fluid model (cheap pretraining physics).

Two models (MuJoCo's documentation, "Fluid forces"):
- "inertia" (default): each body is replaced by the box with its inertia; per-body quadratic drag on
  that box and viscous (Stokes) resistance. No lift, no added mass; thrust only from drag anisotropy.
- "ellipsoid" (`fluidshape="ellipsoid"` on every geom): per-geom ellipsoid with blunt and slender drag,
  angular drag, Kutta lift and Magnus lift (the five `fluidcoef` values), plus the gyroscopic part of
  added mass. MuJoCo does not apply the added-mass *acceleration* terms (they depend on qacc).
Water by default: density 1000 kg/m^3, dynamic viscosity 0.001 Pa*s.

Calibration and domain randomization (docs/calibration.md). `fluid_config=FILE.yaml` (written by
`python -m transfer.calibrate`, format in `fidelity.fluid_config`) sets the model, the water and, per link
group, the five coefficients and an added-inertia factor. `randomize=True` redraws at every reset what is
uncertain between the fidelities, within the ranges of `RandomizeConfig` (the file's `randomize:` section,
or pass a `RandomizeConfig`): fluid coefficients, added inertia, servo gains and one control step of
actuation latency. Parameters are written into the compiled mjModel (`set_params`), never recompiled. A
reset with a seed seeds the draws and resets without one continue them, so a seeded env repeats its
sequence of randomized episodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from fidelity import fluid_config
from fidelity.body import N_JOINTS, N_LINKS, FishBody, ServoConfig, check_targets
from fidelity.fluid_config import (
    DEFAULT_FLUIDCOEF,
    GROUPS,
    FluidConfig,
    RandomizeConfig,
    default_groups,
    lateral_added_mass,
)

RANDOMIZE_STREAM = 0x5EED  # mixed into a reset's seed, so the draws are not the env's own random stream


@dataclass(frozen=True, eq=False)
class ModelParams:
    """What one episode's mjModel uses (SI units).

    fluidcoef:     (n_groups, 5) ellipsoid-model coefficients per link group (order of `GROUPS`).
    added_inertia: (n_groups,) factors on each group's lateral added mass (`fidelity.fluid_config`).
    fluid_scale:   factor on the fluid density and viscosity.
    kp, kd:        servo gains, N*m/rad and N*m*s/rad.
    latency:       whether each action is applied one control step late.
    """

    fluidcoef: np.ndarray
    added_inertia: np.ndarray
    fluid_scale: float
    kp: float
    kd: float
    latency: bool = False


def draw_params(nominal: ModelParams, ranges: RandomizeConfig, ellipsoid: bool,
                rng: np.random.Generator) -> ModelParams:
    """One episode's parameters around `nominal`, drawn from `rng` within `ranges` (RandomizeConfig)."""
    def around(value, half, size=None):
        return value * rng.uniform(1.0 - half, 1.0 + half, size)

    coefs = nominal.fluidcoef
    if ellipsoid:
        coefs = around(coefs, ranges.fluid, coefs.shape)
    scale = nominal.fluid_scale if ellipsoid else float(around(nominal.fluid_scale, ranges.fluid))
    c, a = nominal.added_inertia, ranges.added_inertia
    return ModelParams(fluidcoef=coefs, added_inertia=rng.uniform(np.maximum(c - a, 0.0), c + a),
                       fluid_scale=scale, kp=float(around(nominal.kp, ranges.kp)),
                       kd=float(around(nominal.kd, ranges.kd)),
                       latency=bool(rng.random() < ranges.latency_probability))


def fluid_from_options(fluid_model: str | None, fluid_density: float | None, fluid_viscosity: float | None,
                       fluidcoef: tuple[float, ...] | None, path: str | Path | None) -> FluidConfig:
    """The fluid settings from the keyword options, or from a fluid config file (then none of the others)."""
    given = {"fluid_model": fluid_model, "fluid_density": fluid_density, "fluid_viscosity": fluid_viscosity,
             "fluidcoef": fluidcoef}
    given = sorted(name for name, value in given.items() if value is not None)
    if path is not None:
        if given:
            raise ValueError(f"fluid_config={str(path)!r} sets the fluid model, the water and the "
                             f"coefficients; drop {given} (or edit the file)")
        return fluid_config.load(path)
    return FluidConfig(model=fluid_model or "inertia",
                       density=1000.0 if fluid_density is None else float(fluid_density),
                       viscosity=1e-3 if fluid_viscosity is None else float(fluid_viscosity),
                       groups=default_groups(DEFAULT_FLUIDCOEF if fluidcoef is None else tuple(fluidcoef)))


def randomization(randomize: bool | RandomizeConfig, fluid: FluidConfig) -> RandomizeConfig | None:
    """The ranges to draw from at each reset, None when randomization is off."""
    if isinstance(randomize, RandomizeConfig):
        return randomize
    if isinstance(randomize, bool):
        return fluid.randomize if randomize else None
    raise ValueError(f"randomize must be True, False or a RandomizeConfig, got {randomize!r}")


class MujocoFishPhysics(FishBody):
    """The fish in MuJoCo's fluid model; `fluid_model` is "inertia" (default) or "ellipsoid", or
    `fluid_config` names a calibration file; `randomize` turns on per-episode domain randomization."""

    def __init__(self, fluid_model: str | None = None, fluid_density: float | None = None,
                 fluid_viscosity: float | None = None, fluidcoef: tuple[float, ...] | None = None,
                 fluid_config: str | Path | None = None, randomize: bool | RandomizeConfig = False,
                 servo: ServoConfig = ServoConfig(), control_dt: float = 0.02, physics_dt: float = 0.004):
        self.fluid = fluid_from_options(fluid_model, fluid_density, fluid_viscosity, fluidcoef, fluid_config)
        self.fluid_model = self.fluid.model
        self.randomization = randomization(randomize, self.fluid)
        self._rng = np.random.default_rng()  # until a seeded reset
        super().__init__(servo=servo, control_dt=control_dt, physics_dt=physics_dt)

    def _configure(self, spec: mujoco.MjSpec) -> None:
        spec.option.density = self.fluid.density
        spec.option.viscosity = self.fluid.viscosity
        if self.fluid.model == "ellipsoid":
            for name, params in self.fluid.groups.items():
                for geom in GROUPS[name]:
                    spec.geom(geom).fluid_ellipsoid = 1.0
                    spec.geom(geom).fluid_coefs = list(params.fluidcoef)

    def _build(self) -> None:
        m = self.model
        self._group_geoms = [np.array([m.geom(g).id for g in geoms]) for geoms in GROUPS.values()]
        self._link_group = self._groups_of_links()
        self._lateral_ratio = lateral_added_mass(m, self.fluid.density) / self.link_mass
        self._base_inertia = (m.body_mass[self._links].copy(), m.body_inertia[self._links].copy())
        self._servo_dofs = np.array([m.jnt_dofadr[m.joint(f"j{i + 1}").id] for i in range(N_JOINTS)])
        self.nominal = ModelParams(self.fluid.coef_array(), self.fluid.added_inertia_array(), 1.0,
                                   self.servo.kp, self.servo.kd)
        self.set_params(self.nominal)

    def _groups_of_links(self) -> np.ndarray:
        """(N_LINKS,) index of the group (order of GROUPS) each link's geoms belong to."""
        out = np.full(N_LINKS, -1)
        for k, ids in enumerate(self._group_geoms):
            links = self.model.geom_bodyid[ids] - self._root
            if np.any(out[links] >= 0):
                raise ValueError(f"link(s) {sorted(set(links))} have geoms in two fluid groups: {GROUPS}")
            out[links] = k
        if np.any(out < 0):
            raise ValueError(f"links {np.flatnonzero(out < 0).tolist()} have no geom in the fluid groups "
                             f"{GROUPS}")
        return out

    def set_params(self, params: ModelParams) -> None:
        """Write one episode's parameters into the compiled model; reset afterwards (mj_setConst, which
        recomputes the constants that depend on the masses, poses the data at qpos0)."""
        m = self.model
        if self.fluid.model == "ellipsoid":
            for ids, coefs in zip(self._group_geoms, params.fluidcoef, strict=True):
                m.geom_fluid[ids, 1:6] = coefs
        m.opt.density = self.fluid.density * params.fluid_scale
        m.opt.viscosity = self.fluid.viscosity * params.fluid_scale
        mass, inertia = self._base_inertia
        scale = 1.0 + np.asarray(params.added_inertia)[self._link_group] * self._lateral_ratio
        m.body_mass[self._links] = mass * scale
        m.body_inertia[self._links] = inertia * scale[:, None]
        m.actuator_gainprm[:, 0] = params.kp
        m.actuator_biasprm[:, 1] = -params.kp
        m.actuator_forcerange[:] = (-params.kd * self.servo.max_speed, params.kd * self.servo.max_speed)
        m.dof_damping[self._servo_dofs] = params.kd
        mujoco.mj_setConst(m, self.data)  # subtree masses and the constraint scaling follow the masses
        self.params = params

    def reset(self, seed: int | None = None, heading: float = 0.0):
        """Straight and at rest (FishBody.reset); with randomization, this episode's parameters first."""
        if self.randomization is not None:
            if seed is not None:
                self._rng = np.random.default_rng([RANDOMIZE_STREAM, seed])
            self.set_params(draw_params(self.nominal, self.randomization, self.fluid.model == "ellipsoid",
                                        self._rng))
        self._pending = np.zeros(N_JOINTS)  # rad, the targets a late actuator still holds: straight
        return super().reset(seed, heading)

    def step(self, joint_targets: np.ndarray):
        """One control step; with latency, the targets of the previous step are applied."""
        if not self.params.latency:
            return super().step(joint_targets)
        held, self._pending = self._pending, check_targets(joint_targets)
        return super().step(held)
