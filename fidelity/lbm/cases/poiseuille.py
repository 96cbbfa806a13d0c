"""Poiseuille channel: body-force driven flow between halfway bounce-back walls (lattice units).

The steady profile between walls at y = 0 and y = H (halfway between the first/last fluid cell and the
wall nodes; cell centres at y = j + 1/2) is u(y) = F y (H - y) / (2 nu). With BGK the wall location of
halfway bounce-back depends on tau; at Lambda = (tau - 1/2)^2 = 3/16 (tau = 1/2 + sqrt(3)/4, the
"magic" value where BGK coincides with TRT Lambda = 3/16) it is exactly halfway, so BGK at that tau is the
reference configuration. The production operator (regularized, no LES) is run at nu = 0.05 for
comparison; its wall slip is O(dx^2). The L2 error over the cross-section must stay below 1 % at 32 cells.
"""

import math

import numpy as np

from fidelity.lbm.boundary import Boundaries, Face
from fidelity.lbm.cases import register, row
from fidelity.lbm.solver import LBMSolver

MAGIC_NU = math.sqrt(3.0) / 12.0  # tau - 1/2 = sqrt(3/16)


def poiseuille_error(h: int, nu: float, collision: str, u_max: float = 0.02) -> float:
    """Relative L2 error of the steady profile with H = h cells, driven to centre-line speed u_max."""
    force = 8 * nu * u_max / h**2
    walls = Boundaries(faces={"y-": Face("bounce_back"), "y+": Face("bounce_back")})
    solver = LBMSolver((8, h), lattice="D2Q9", nu=nu, collision=collision, smagorinsky=None,
                       boundaries=walls, body_force=(force, 0.0))
    solver.force_box = None
    solver.step(int(1.5 * h * h / nu))  # residual of the start-up transient ~ exp(-1.5 pi^2) ~ 4e-7
    u = solver.velocity()[:, :, 0].mean(axis=0)
    y = np.arange(h) + 0.5
    exact = force * y * (h - y) / (2 * nu)
    return float(np.sqrt(np.sum((u - exact) ** 2) / np.sum(exact**2)))


@register("poiseuille")
def poiseuille(quick: bool = False, out=None, h: int | None = None):
    """L2 profile error at H = 32 (quick: 16) for BGK at the magic tau and for the regularized operator."""
    h = h or (16 if quick else 32)
    tol_reg = 0.01 * (32 / h) ** 2  # second-order wall slip: the 1 % at 32 cells, scaled to h
    rows = [row("poiseuille", f"L2 profile error, H={h}, BGK tau=1/2+sqrt(3)/4", 0.0,
                poiseuille_error(h, MAGIC_NU, "bgk"), tol=0.01),
            row("poiseuille", f"L2 profile error, H={h}, regularized nu=0.05", 0.0,
                poiseuille_error(h, 0.05, "regularized"), tol=tol_reg)]
    return rows
