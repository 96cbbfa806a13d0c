"""Physical (SI) <-> lattice unit conversion for the LBM solver.

Lattice units: dx = dt = 1 and reference density 1. Given the cell size dx [m], the step dt [s], the
kinematic viscosity nu [m^2/s] and the fluid density rho [kg/m^3], the lattice viscosity is
nu_lb = nu dt / dx^2 and the BGK relaxation time tau = 3 nu_lb + 1/2, which must exceed 1/2.
The lattice Mach number of a speed U is Ma = (U dt / dx) / c_s with c_s = 1/sqrt(3).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

CS = 1.0 / math.sqrt(3.0)
MACH_WARN = 0.15


@dataclass(frozen=True)
class Units:
    """dx [m], dt [s], nu [m^2/s], rho [kg/m^3] (default: water at 20 degC)."""

    dx: float
    dt: float
    nu: float = 1.0e-6
    rho: float = 1000.0

    def __post_init__(self):
        if not (self.dx > 0 and self.dt > 0 and self.rho > 0):
            raise ValueError(f"dx, dt and rho must be > 0, got dx={self.dx}, dt={self.dt}, rho={self.rho}")
        if not self.tau > 0.5:
            raise ValueError(f"relaxation time tau = {self.tau:.6g} <= 0.5 (lattice viscosity nu dt/dx^2 = "
                             f"{self.nu_lattice:.3g}, nu = {self.nu} m^2/s): tau must be > 0.5, i.e. the "
                             "viscosity nu must be > 0; give a positive nu")

    @classmethod
    def from_speed(cls, dx: float, speed: float, lattice_speed: float = 0.1, nu: float = 1.0e-6,
                   rho: float = 1000.0) -> Units:
        """Choose dt so that the physical `speed` [m/s] maps to `lattice_speed` (cells per step)."""
        if speed <= 0:
            raise ValueError(f"speed must be > 0 m/s, got {speed}")
        return cls(dx=dx, dt=lattice_speed * dx / speed, nu=nu, rho=rho)

    @property
    def nu_lattice(self) -> float:
        return self.nu * self.dt / self.dx**2

    @property
    def tau(self) -> float:
        return 3.0 * self.nu_lattice + 0.5

    def velocity_to_lattice(self, u: float) -> float:
        """m/s -> cells per step."""
        return u * self.dt / self.dx

    def velocity_to_physical(self, u_lb: float) -> float:
        """cells per step -> m/s."""
        return u_lb * self.dx / self.dt

    def force_density_to_lattice(self, f: float) -> float:
        """Body-force density N/m^3 -> lattice units (per unit lattice density)."""
        return f * self.dt**2 / (self.rho * self.dx)

    def force_to_physical(self, f_lb: float, dim: int = 3) -> float:
        """A lattice force (force density summed over cells) -> N in 3-D, N per metre of depth in 2-D."""
        return f_lb * self.rho * self.dx ** (dim + 1) / self.dt**2

    def pressure_to_physical(self, drho_lb: float) -> float:
        """Density deviation rho_lb - 1 -> pressure deviation in Pa (p = c_s^2 rho)."""
        return drho_lb * CS**2 * self.rho * self.dx**2 / self.dt**2

    def steps(self, duration: float) -> int:
        """Number of whole steps covering `duration` seconds."""
        return int(math.ceil(duration / self.dt - 1e-9))

    def mach(self, speed: float) -> float:
        """Lattice Mach number of a physical speed [m/s]."""
        return abs(self.velocity_to_lattice(speed)) / CS

    def check_mach(self, speed: float, limit: float = MACH_WARN) -> float:
        """Return the Mach number of `speed`; warn (RuntimeWarning) when it exceeds `limit`."""
        ma = self.mach(speed)
        if ma > limit:
            warnings.warn(f"lattice Mach number {ma:.3f} of speed {speed} m/s exceeds {limit} (lattice speed "
                          f"{self.velocity_to_lattice(speed):.3f}): compressibility errors grow as Ma^2; "
                          "take a smaller dt (more steps per second)", RuntimeWarning, stacklevel=2)
        return ma
