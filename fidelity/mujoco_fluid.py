"""Low fidelity: the fish in MuJoCo's built-in fluid model (cheap pretraining physics).

Two models (MuJoCo's documentation, "Fluid forces"):
- "inertia" (default): each body is replaced by the box with its inertia; per-body quadratic drag on
  that box and viscous (Stokes) resistance. No lift, no added mass; thrust only from drag anisotropy.
- "ellipsoid" (`fluidshape="ellipsoid"` on every geom): per-geom ellipsoid with blunt and slender drag,
  angular drag, Kutta lift and Magnus lift (the five `fluidcoef` values), plus the gyroscopic part of
  added mass. MuJoCo does not apply the added-mass *acceleration* terms (they depend on qacc).
Water by default: density 1000 kg/m^3, dynamic viscosity 0.001 Pa*s.
"""

from __future__ import annotations

import mujoco

from fidelity.body import FishBody, ServoConfig

FLUID_MODELS = ("inertia", "ellipsoid")
# MuJoCo's defaults: blunt drag, slender drag, angular drag, Kutta lift, Magnus lift
DEFAULT_FLUIDCOEF = (0.5, 0.25, 1.5, 1.0, 1.0)


class MujocoFishPhysics(FishBody):
    """The fish in MuJoCo's fluid model; `fluid_model` is "inertia" or "ellipsoid"."""

    def __init__(self, fluid_model: str = "inertia", fluid_density: float = 1000.0,
                 fluid_viscosity: float = 1e-3, fluidcoef: tuple[float, ...] = DEFAULT_FLUIDCOEF,
                 servo: ServoConfig = ServoConfig(), control_dt: float = 0.02, physics_dt: float = 0.004):
        if fluid_model not in FLUID_MODELS:
            raise ValueError(f"unknown fluid_model {fluid_model!r}; choose one of {FLUID_MODELS}")
        if len(fluidcoef) != 5:
            raise ValueError(f"fluidcoef needs 5 values (blunt, slender, angular, kutta, magnus), "
                             f"got {fluidcoef}")
        if fluid_density < 0 or fluid_viscosity < 0:
            raise ValueError("fluid density and viscosity must be non-negative")
        self.fluid_model = fluid_model
        self._fluid = (float(fluid_density), float(fluid_viscosity), tuple(float(c) for c in fluidcoef))
        super().__init__(servo=servo, control_dt=control_dt, physics_dt=physics_dt)

    def _configure(self, spec: mujoco.MjSpec) -> None:
        density, viscosity, coefs = self._fluid
        spec.option.density = density
        spec.option.viscosity = viscosity
        if self.fluid_model == "ellipsoid":
            for geom in spec.geoms:
                if geom.name != "tank_floor":
                    geom.fluid_ellipsoid = 1.0
                    geom.fluid_coefs = list(coefs)
