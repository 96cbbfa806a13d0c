"""Fidelities of the fish-in-water simulation behind one interface (`fidelity.base.FishPhysics`).

`make_physics(sim, **options)` builds one by name: "mujoco" (MuJoCo's fluid model) or "lbm"
(Taichi lattice Boltzmann, two-way coupled; imported only when asked for).
"""

from __future__ import annotations

import os

if not os.environ.get("DISPLAY"):
    # headless: MuJoCo's offscreen renderer needs EGL (software Mesa works); set before mujoco loads
    os.environ.setdefault("MUJOCO_GL", "egl")

from fidelity.base import FishPhysics, FishState

SIMS = ("mujoco", "lbm")


def make_physics(sim: str, **options) -> FishPhysics:
    """The physics backend named `sim`, built with its fidelity `options`."""
    if sim == "mujoco":
        from fidelity.mujoco_fluid import MujocoFishPhysics

        return MujocoFishPhysics(**options)
    if sim == "lbm":
        from fidelity.lbm.physics import LBMFishPhysics

        return LBMFishPhysics(**options)
    raise ValueError(f"unknown sim {sim!r}; choose one of {SIMS}")


__all__ = ["SIMS", "FishPhysics", "FishState", "make_physics"]
