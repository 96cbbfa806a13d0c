"""Boundary specification of the LBM box (lattice units): the face kinds, which face decides where faces
meet, the static tables the streaming uses, and the sponge profile. The rule of each kind is applied in
streaming.py (`Streaming._rule`, the free-slip reflection in `_stream_slip`), the sponge in the collision.

Each of the 2*dim faces ("x-", "x+", "y-", "y+", "z-", "z+") has a `Face`:

- periodic        : wraps around (both faces of an axis must be periodic).
- bounce_back     : no-slip wall half a cell outside the last fluid cell (halfway bounce-back);
                    with `velocity` a moving wall (Ladd's term with the reference density 1).
- free_slip       : specular reflection; zero normal velocity and zero shear stress at the wall.
- far_field       : populations entering through the face are the ambient equilibrium
                    (Boundaries.ambient_rho, ambient_u).
- velocity_inlet  : bounce-back with the wall moving at the inlet velocity (`velocity`, uniform, or a profile
                    given later with LBMSolver.set_wall_velocity); imposes the mass flux 1 * u.
- outflow         : pressure outlet (anti-bounce-back) at density `rho`, the outlet velocity extrapolated
                    from the boundary cell.

A face may carry an absorbing sponge layer `sponge` cells wide: after collision the populations there are
relaxed towards the ambient equilibrium with a strength growing quadratically from 0 at the inner edge to
`Boundaries.sponge_strength` at the face. Where a population leaves through two faces at once (edges,
corners) the face of higher priority decides: walls, then outflow, then far field, then free slip
(free-slip reflections on several axes compose).
"""

import itertools
from dataclasses import dataclass, field

import numpy as np
import taichi as ti

KINDS = ("periodic", "bounce_back", "free_slip", "far_field", "velocity_inlet", "outflow")
_PRIORITY = {"bounce_back": 0, "velocity_inlet": 0, "outflow": 1, "far_field": 2, "free_slip": 3}
AXES = "xyz"


def face_names(dim: int) -> list[str]:
    """Face names in face-index order: x-, x+, y-, y+[, z-, z+]."""
    return [f"{AXES[a]}{s}" for a in range(dim) for s in "-+"]


@dataclass(frozen=True)
class Face:
    """One face: `kind` (see module doc), wall/inlet `velocity` (lattice units), outlet density `rho`,
    sponge width in cells."""

    kind: str = "periodic"
    velocity: tuple[float, ...] | None = None
    rho: float = 1.0
    sponge: int = 0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown boundary kind {self.kind!r}; choose one of {KINDS}")
        if self.sponge < 0:
            raise ValueError(f"sponge width must be >= 0 cells, got {self.sponge}")
        if self.velocity is not None and self.kind not in ("bounce_back", "velocity_inlet"):
            raise ValueError(f"a velocity is only meaningful for bounce_back/velocity_inlet, not "
                             f"{self.kind!r}")
        if self.kind == "periodic" and self.sponge:
            raise ValueError("a periodic face cannot carry a sponge layer; use far_field with sponge=...")

    @property
    def moving(self) -> bool:
        """True when the face imposes a velocity (moving wall or inlet)."""
        return self.kind == "velocity_inlet" or self.velocity is not None


@dataclass(frozen=True)
class Boundaries:
    """Faces of the box (missing ones are periodic), ambient state and sponge strength (lattice units).

    faces: {"x-": Face(...) or kind string, ...}; ambient_rho/ambient_u: the far-field state and the target
    of the sponge; sponge_strength: relaxation rate (per step, 0..1) at the face itself.
    """

    faces: dict = field(default_factory=dict)
    ambient_rho: float = 1.0
    ambient_u: tuple[float, ...] = (0.0, 0.0, 0.0)
    sponge_strength: float = 0.1

    @classmethod
    def all(cls, kind: str, sponge: int = 0, dim: int = 3, **kwargs) -> "Boundaries":
        """Every face of a dim-D box of the same kind (e.g. far_field with a sponge)."""
        return cls(faces={n: Face(kind, sponge=sponge) for n in face_names(dim)}, **kwargs)

    def resolve(self, dim: int) -> list[Face]:
        """The 2*dim faces in face-index order, validated for a dim-D box."""
        names = face_names(dim)
        unknown = set(self.faces) - set(names)
        if unknown:
            raise ValueError(f"unknown face name(s) {sorted(unknown)} for a {dim}-D box; use {names}")
        faces = [self.faces.get(n, Face()) for n in names]
        faces = [Face(f) if isinstance(f, str) else f for f in faces]
        for a in range(dim):
            lo, hi = faces[2 * a], faces[2 * a + 1]
            if (lo.kind == "periodic") != (hi.kind == "periodic"):
                raise ValueError(f"axis {AXES[a]}: one face is periodic and the other {lo.kind}/{hi.kind}; "
                                 "make both periodic or neither")
        for n, f in zip(names, faces, strict=True):
            if f.velocity is not None and len(f.velocity) != dim:
                raise ValueError(f"face {n}: velocity needs {dim} components, got {f.velocity}")
        if not 0.0 <= self.sponge_strength <= 1.0:
            raise ValueError(f"sponge_strength must be in [0, 1], got {self.sponge_strength}")
        return faces


@dataclass(frozen=True)
class Candidate:
    """A non-periodic face that population i may come through: axis, face index, kind, Face."""

    axis: int
    face: int
    kind: str
    spec: Face


def candidates(lat, faces: list[Face], i: int, axes) -> list[Candidate]:
    """Faces through which population i could enter a cell (its source x - c_i lies beyond them), among
    `axes`, sorted by priority (highest first)."""
    out = []
    for a in axes:
        c = int(lat.c[i][a])
        if c == 0:
            continue
        face = 2 * a + (0 if c > 0 else 1)
        spec = faces[face]
        if spec.kind != "periodic":
            out.append(Candidate(a, face, spec.kind, spec))
    return sorted(out, key=lambda cd: _PRIORITY[cd.kind])


def mirrored(lat, i: int, axes) -> int:
    """Index of direction i with the components along `axes` negated."""
    c = lat.c[i].copy()
    for a in axes:
        c[a] = -c[a]
    return int(np.flatnonzero((lat.c == c).all(axis=1))[0])


def subsets(items: list) -> list[tuple]:
    """All non-empty subsets of `items`, as tuples."""
    return [s for k in range(1, len(items) + 1) for s in itertools.combinations(items, k)]


@ti.func
def sponge_sigma(faces: ti.template(), shape: ti.template(), strength: ti.template(), pos):
    """Sponge relaxation rate at natural position `pos` (list; entries scalars or lane vectors)."""
    sigma = pos[0] * 0.0
    for f in ti.static(range(len(faces))):
        if ti.static(faces[f].sponge > 0):
            a = ti.static(f // 2)
            width = ti.static(float(faces[f].sponge))
            d = ti.cast(pos[a], ti.f32)
            if ti.static(f % 2 == 1):
                d = ti.cast(shape[a] - 1 - pos[a], ti.f32)
            ramp = ti.max((width - d) / width, 0.0)
            sigma = ti.max(sigma, strength * ramp * ramp)
    return sigma
