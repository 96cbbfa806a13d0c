"""Pooled Taichi fields for the lane-layout populations, so that solvers share compiled kernels.

Taichi compiles a kernel once per set of field arguments. A solver therefore borrows its internal
fields (populations, lane-layout force, wall velocities, moment buffers) from a pool keyed by the static
kernel configuration; when the solver is garbage-collected the fields return to the pool, and the next
solver of the same configuration that fits reuses them - and the kernels already compiled for them.
Fields are allocated with at least MIN_CELLS cells of capacity, so small grids (tests, convergence
studies run from the largest grid down) share one set.
"""

import weakref
from dataclasses import dataclass

import numpy as np
import taichi as ti

MIN_CELLS = 1 << 15
STATE_SLOTS = 3  # grid refinement: the coarse state at two times and a transfer buffer
PAD = 3  # vectors of padding per direction (breaks 4 KiB aliasing of the direction streams)
_POOL: dict[tuple, list["Storage"]] = {}


def ghost_layers(faces: list, dim: int) -> list[int]:
    """Ghost cells on each side of each axis in the population layout (layout.py): one beyond the faces
    of a non-periodic y/z axis, none in x (it wraps in the lanes) or along periodic axes."""
    return [int(a > 0 and faces[2 * a].kind != "periodic") for a in range(dim)]


def population_stride(shape: tuple, lanes: int, ghosts: list[int]) -> int:
    """Vectors per direction of the populations of a grid `shape` with `ghosts` layers: blocks x rows,
    plus PAD."""
    rows = int(np.prod([n + 2 * g for n, g in zip(shape[1:], ghosts[1:], strict=True)]))
    return -(-shape[0] // lanes) * rows + PAD


@dataclass
class Storage:
    """Fields with capacities: f (2, Q, cap) and fl (dim, cap) of L-vectors (fl without ghosts); wall
    (2 dim, M[, M]); rho_buf / vel_buf natural fields of shape `cap_shape`: the solver's rho / vel moment
    fields; state: (STATE_SLOTS, *cap_shape) vectors of a cell's state up to second order (drho, u, Pi:
    grid refinement's interface transfer), allocated on first use (`state_field`)."""

    cap: int
    cap_m: int
    cap_shape: tuple
    f: object
    fl: object
    wall: object
    rho_buf: object
    vel_buf: object
    state: object = None

    def fits(self, stride: int, shape: tuple) -> bool:
        return (self.cap >= stride and self.cap_m >= max(shape)
                and all(c >= n for c, n in zip(self.cap_shape, shape, strict=True)))


def acquire(owner, key: tuple, lanes: int, q: int, shape: tuple, ghosts: list[int]) -> Storage:
    """Fields for `owner` (a solver) of configuration `key`; returned to the pool when owner dies."""
    stride = population_stride(shape, lanes, ghosts)
    free = _POOL.setdefault(key, [])
    fitting = [s for s in free if s.fits(stride, shape)]
    if fitting:
        store = min(fitting, key=lambda s: s.cap)
        free.remove(store)
    else:
        dim = len(shape)
        scale = max(1.0, (MIN_CELLS / float(np.prod(shape))) ** (1.0 / dim))
        cap_shape = tuple(int(np.ceil(n * scale)) for n in shape)
        cap = max(stride, population_stride(cap_shape, lanes, ghosts))
        cap_m = max(cap_shape)
        vec = ti.types.vector
        store = Storage(cap, cap_m, cap_shape,
                        f=ti.Vector.field(lanes, ti.f32, shape=(2, q, cap)),
                        fl=ti.Vector.field(lanes, ti.f32, shape=(dim, cap)),
                        wall=ti.field(vec(dim, ti.f32), shape=(2 * dim,) + (cap_m,) * (dim - 1)),
                        rho_buf=ti.field(ti.f32, shape=cap_shape),
                        vel_buf=ti.Vector.field(dim, ti.f32, shape=cap_shape))
    store.fl.fill(0.0)
    store.wall.fill(0.0)
    weakref.finalize(owner, free.append, store)
    return store


def state_field(store: Storage, n: int):
    """The store's state field of n components per cell (created on first use, then pooled with it)."""
    if store.state is None:
        store.state = ti.Vector.field(n, ti.f32, shape=(STATE_SLOTS,) + tuple(store.cap_shape))
    return store.state
