"""Local grid refinement: nested LBM levels, each 2x finer in space and in time than its parent.

Lattice units of each level (its own dx = dt = 1). A `RefinedLBM` composes one `LBMSolver` per level: the
root (level 0) covers the whole domain with its boundaries; level l + 1 is a patch [lo, hi] of level l's
cells (nodes lo..hi inclusive), with acoustic scaling (dx and dt halve, so lattice velocities are the same
on every level and the lattice viscosity doubles: tau_l - 1/2 = 2^l (tau_0 - 1/2)). The collision operator
and the Smagorinsky constant are the same on every level; the LES filter width is each level's own cell.

Scheme: vertex-centred, overlapping levels with the interface transfer of Dupuis & Chopard (2003, PRE 67,
066707) in the form of Lagrava, Malaspinas, Latt & Chopard (2012, JCP 231, 4808), written in moment space.
Fine node m of a patch sits at parent coordinate lo + m / 2, so every other fine node coincides with a
parent node. A cell's state up to second order is (rho, u, Pi), Pi the non-equilibrium stress of the
populations it collides; the regularized populations f = f_eq(rho, u) + 4.5 w H:Pi reconstruct it.
- Parent to child (every child step): the child's outermost ring of nodes is not computed by the child
  but imposed: the parent's state, interpolated along the interface by 4-point (cubic) Lagrange weights
  (1/16) (-1, 9, 9, -1) at the fine nodes that do not coincide with a parent node, and in time (linearly:
  the child's intermediate step takes the mean of the parent's state before and after its step).
- Child to parent (every parent step): the parent nodes one parent cell inside the interface take the
  state of the coinciding child nodes. The parent nodes under the patch deeper inside run a parent-scale
  flow that nothing outside them reads; `restrict_all` (used on moves and at the start) refreshes them.
- Rescaling between levels: rho and u are continuous; the strain rate S in the level's lattice units
  halves from parent to child, and Pi = -2 rho tau S / 3 (tau the level's relaxation time, with
  Smagorinsky the local one: tau = tau0 + 3 sqrt(2) C^2 |S|), so Pi_child = Pi_parent tau_child /
  (2 tau_parent), and the inverse upwards (the rescaling of the non-equilibrium populations of Dupuis &
  Chopard, applied to their second moment).
Both transfers reconstruct the populations and collide them as the level's own sweep would
(`LBMSolver.write_state`), so a level's stored populations stay post-collision everywhere.

Order of one step of level l with a child: read the state the parent will collide (time t + 1) on the
interface region; step the parent; step the child (its ring holds time t); impose its ring at t + 1/2;
restrict the child (its pre-collision state at t + 1) onto the parent; step the child again; impose its
ring at t + 1. Forcing (the immersed boundary) belongs on the finest level, away from its ring; a hook
called before every finest-level step applies it. Every level starts with `force_box = None` (its `force`
field unread): a sweep that reads the field costs about 1.5x one that does not (bench/lbm_speed.py's
force_everywhere), so the caller that forces a level names the box (the immersed boundary's, every step).

Patch sizes: y and z get 2 (hi - lo) + 1 fine nodes; the x extent is rounded up to 4 k + 3 parent cells so
that the fine grid's nx = 2 (hi - lo) + 2 is a multiple of 8 (the lane layout); its last x layer lies
beyond the interface and is unused. A patch keeps 2 parent cells from the parent's faces.
"""

import itertools
import time
from dataclasses import dataclass, field

import numpy as np
import taichi as ti

from fidelity.lbm import boundary as bc
from fidelity.lbm import stepper as st
from fidelity.lbm.boxes import (
    B_HI,
    B_LO,
    B_OFF,
    B_STRIDE,
    N_BPARAMS,
    box_lines,
    hollow_box,
    hollow_cell,
    hollow_line,
)
from fidelity.lbm.collision import les_tau, n_moments, stress_norm
from fidelity.lbm.solver import LBMDivergenceError, LBMSolver

TRANSFER = 2  # state slot of the transfer buffer; slots 0 and 1 hold the parent's state at two times
CUBIC = (-1.0 / 16.0, 9.0 / 16.0, 9.0 / 16.0, -1.0 / 16.0)  # midpoint weights of the 4 nodes around it


def round_patch(lo, hi) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The patch [lo, hi] (parent cells, inclusive) with its x extent rounded up to 4 k + 3 cells."""
    lo, hi = tuple(int(v) for v in lo), list(int(v) for v in hi)
    span = hi[0] - lo[0]
    hi[0] = lo[0] + span + (3 - span) % 4
    return lo, tuple(hi)


@dataclass
class Level:
    """One level: its solver, its patch [lo, hi] in parent cells (level 0: none), the parent's state slot
    holding the newest parent state (`new`), and its origin / spacing in level-0 cells."""

    solver: LBMSolver
    lo: tuple[int, ...] | None
    hi: tuple[int, ...] | None
    origin: np.ndarray
    spacing: float
    new: int = 0
    boxes: dict = field(default_factory=dict)  # the hollow boxes of its transfers (RefinedLBM._boxes)

    @property
    def span(self) -> np.ndarray:
        """hi - lo: the patch size in parent cells (the ring is at fine nodes 0 and 2 span)."""
        return np.asarray(self.hi) - np.asarray(self.lo)

    def coordinates(self) -> list[np.ndarray]:
        """Level-0 coordinates (cells) of this level's nodes along each axis."""
        return [self.origin[a] + self.spacing * np.arange(n) for a, n in enumerate(self.solver.shape)]


class RefinedLBM:
    """Nested levels of `LBMSolver` (module doc). shape, lattice, nu, collision, smagorinsky, boundaries,
    check_every, max_velocity: as LBMSolver, for level 0 (nu in level-0 lattice units); patches: one
    (lo, hi) per finer level, in its parent's cells (nodes lo..hi inclusive, x rounded by round_patch).
    Finer levels have far-field faces (ambient state of `boundaries`) that the interface overwrites."""

    def __init__(self, shape, lattice: str = "D3Q19", nu: float = 0.01, collision: str = "regularized",
                 smagorinsky: float | None = 0.1, boundaries: bc.Boundaries | None = None, patches=(),
                 check_every: int = 100, max_velocity: float = 0.5, streaming: str = "auto"):
        boundaries = boundaries or bc.Boundaries()
        common = dict(lattice=lattice, collision=collision, smagorinsky=smagorinsky, check_every=check_every,
                      max_velocity=max_velocity, streaming=streaming)
        root = LBMSolver(shape, nu=nu, boundaries=boundaries, **common)
        root.force_box = None  # no level reads `force` until a caller sets its force_box (module doc)
        self.dim = root.dim
        self.levels = [Level(root, None, None, np.zeros(self.dim), 1.0)]
        faces = bc.Boundaries.all("far_field", dim=self.dim, ambient_rho=boundaries.ambient_rho,
                                  ambient_u=boundaries.ambient_u)
        for k, (lo, hi) in enumerate(patches):
            parent = self.levels[-1]
            lo, hi = round_patch(lo, hi)
            self._check_patch(k + 1, parent.solver.shape, lo, hi)
            span = np.asarray(hi) - np.asarray(lo)
            fine_shape = tuple(int(2 * s + (2 if a == 0 else 1)) for a, s in enumerate(span))
            solver = LBMSolver(fine_shape, nu=nu * 2 ** (k + 1), boundaries=faces, **common)
            solver.force_box = None
            origin = parent.origin + parent.spacing * np.asarray(lo, dtype=np.float64)
            level = Level(solver, lo, hi, origin, parent.spacing / 2)
            level.boxes = self._boxes(level)
            self.levels.append(level)
        self._transfer = _Transfer.get(root.lattice, root.smagorinsky > 0)
        self._les = st.smagorinsky_coefficient(root.smagorinsky)
        self.steps = 0
        self.timing = dict.fromkeys([f"level{k}" for k in range(len(self.levels))] + ["interface"], 0.0)
        self.sync()

    @property
    def root(self) -> LBMSolver:
        return self.levels[0].solver

    @property
    def finest(self) -> LBMSolver:
        return self.levels[-1].solver

    # ----------------------------------------------------------------------------------- stepping
    def step(self, n: int = 1, before_finest=None) -> None:
        """Advance n level-0 steps (2^l steps of level l); `before_finest()` is called before every step
        of the finest level (e.g. to apply an immersed boundary there)."""
        for _ in range(int(n)):
            self._advance(0, before_finest)
            self.steps += 1

    def initialize(self, rho: float = 1.0) -> None:
        """Every level at rest at density rho, consistent (`sync`); `steps` keeps counting."""
        for level in self.levels:
            level.solver.initialize(rho)
        self.sync()

    def shift(self, offset) -> None:
        """Move every level by whole level-0 cells, as LBMSolver.shift (the cell at I takes the populations
        of I + offset; level l moves by offset 2^l of its own cells): the nodes entering a finer level are
        set from its parent (interpolated), then the levels are made consistent again (`sync`)."""
        off = np.asarray(offset, dtype=np.int64).reshape(-1)
        if off.size != self.dim:
            raise ValueError(f"offset needs {self.dim} whole-cell components, got {offset}")
        if not off.any():
            return
        t0 = time.perf_counter()
        self.root.shift(off)
        for k in range(1, len(self.levels)):
            child = self.levels[k]
            move = off * 2**k
            child.solver.shift(move)
            self.levels[k - 1].solver.read_state(child.boxes["parent_patch"], child.new)
            for a in np.flatnonzero(move):
                lo, hi = np.zeros(self.dim, np.int64), 2 * child.span + 1  # up to the ring
                if move[a] > 0:  # content moved towards -a: nodes enter on the + side (and its ring)
                    lo[a] = max(2 * int(child.span[a]) - int(move[a]) - 1, 0)
                else:
                    hi[a] = min(int(-move[a]) + 2, hi[a])
                self._prolong(k, child.new, child.new, 0.0, hollow_box(lo, hi))
        self.sync()
        self.timing["interface"] += time.perf_counter() - t0

    def sync(self) -> None:
        """Make the levels consistent after the populations were set by hand (or at the start): each
        parent's state on the interface region into both time slots, each child's ring imposed from it,
        and every parent node under a child restricted from it."""
        for k in range(1, len(self.levels)):
            parent, child = self.levels[k - 1].solver, self.levels[k]
            for slot in (0, 1):
                parent.read_state(child.boxes["parent_ring"], slot)
            self._impose_ring(k, child.new, child.new, 0.0)
            self.restrict_all(k)

    def prolong_all(self, k: int) -> None:
        """Set every node of level k from its parent's state (interpolated; e.g. to start a level from a
        coarse flow). The parent's state there is that its next step collides."""
        child = self.levels[k]
        self.levels[k - 1].solver.read_state(child.boxes["parent_patch"], child.new)
        self._prolong(k, child.new, child.new, 0.0, hollow_box((0,) * self.dim, 2 * child.span + 1))

    def restrict_all(self, k: int) -> None:
        """Restrict every parent node strictly inside level k's interface from level k."""
        self._restrict(k, "covered")

    def _advance(self, k: int, hook) -> None:
        level = self.levels[k]
        has_child = k + 1 < len(self.levels)
        if has_child:
            t0 = time.perf_counter()
            child = self.levels[k + 1]
            old, child.new = child.new, 1 - child.new
            level.solver.read_state(child.boxes["parent_ring"], child.new)
            self.timing["interface"] += time.perf_counter() - t0
        elif hook is not None:
            hook()
        t0 = time.perf_counter()
        try:
            level.solver.step()
        except LBMDivergenceError as err:
            if len(self.levels) == 1:
                raise
            raise LBMDivergenceError(f"refinement level {k} (cells 1/{2**k} of level 0's): {err}") from err
        self.timing[f"level{k}"] += time.perf_counter() - t0
        if has_child:
            self._advance(k + 1, hook)
            t0 = time.perf_counter()
            self._impose_ring(k + 1, old, child.new, 0.5)
            self._restrict(k + 1, "shell")
            self.timing["interface"] += time.perf_counter() - t0
            self._advance(k + 1, hook)
            t0 = time.perf_counter()
            self._impose_ring(k + 1, old, child.new, 1.0)
            self.timing["interface"] += time.perf_counter() - t0

    # ----------------------------------------------------------------------------------- transfers
    def _boxes(self, child: Level) -> dict:
        """The patch corner `lo` (int32) and the hollow boxes of a child's transfers: `ring` (its interface
        nodes 0 and 2 span along each axis, its own coordinates), `ring_x` (those of them on the x planes
        only, off the y and z faces), `parent_ring` (the parent cells the
        ring's interpolation reads: two layers on each side of the interface), `parent_patch` (all parent
        cells the patch's interpolation may read), `shell` (the parent nodes one cell inside the interface,
        restricted every step) and `covered` (every parent node strictly inside it); `shell_child` and
        `covered_child` walk the coinciding child nodes."""
        lo, hi, outer = np.asarray(child.lo), np.asarray(child.hi), 2 * child.span + 1
        inner = np.ones(self.dim, np.int64)
        boxes = {"ring": hollow_box((0,) * self.dim, outer, inner, outer - 1),
                 "ring_x": hollow_box((0, *inner[1:]), (outer[0], *(outer[1:] - 1)), inner, outer - 1),
                 "parent_ring": hollow_box(lo - 1, hi + 2, lo + 1, hi),
                 "parent_patch": hollow_box(lo - 1, hi + 2),
                 "shell": hollow_box(lo + 1, hi, lo + 2, hi - 1),
                 "covered": hollow_box(lo + 1, hi), "lo": lo.astype(np.int32)}
        for name in ("shell", "covered"):  # the same parent nodes, as the coinciding child nodes 2 (X - lo)
            fine = boxes[name].copy()
            fine[B_OFF: B_OFF + self.dim], fine[B_STRIDE] = -2 * lo, 2
            boxes[name + "_child"] = fine
        return boxes

    def _prolong(self, k: int, s0: int, s1: int, alpha: float, box: np.ndarray) -> None:
        """Impose on the nodes `box` of level k the parent's state, (1 - alpha) slot s0 + alpha slot s1,
        interpolated and rescaled."""
        self._interpolate(k, s0, s1, alpha, box)
        self.levels[k].solver.write_state(box, TRANSFER)

    def _impose_ring(self, k: int, s0: int, s1: int, alpha: float) -> None:
        """`_prolong` on level k's ring: its y and z faces written row by row in lane mode, its two x
        planes node by node."""
        child = self.levels[k]
        self._interpolate(k, s0, s1, alpha, child.boxes["ring"])
        child.solver.write_state_faces(2 * int(child.span[0]) + 1, TRANSFER)
        child.solver.write_state(child.boxes["ring_x"], TRANSFER)

    def _interpolate(self, k: int, s0: int, s1: int, alpha: float, box: np.ndarray) -> None:
        """Level k's state[TRANSFER] on the nodes `box`: the parent's, interpolated and rescaled."""
        parent, child = self.levels[k - 1].solver, self.levels[k]
        self._transfer.prolong(parent.state, child.solver.state, box, child.boxes["lo"],
                               s0, s1, alpha, parent.tau, child.solver.tau, self._les)

    def _restrict(self, k: int, region: str) -> None:
        """Impose on the parent nodes of level k's box `region` ("shell", "covered") the state of the
        coinciding nodes of level k (the state its next step collides), rescaled."""
        parent, child = self.levels[k - 1].solver, self.levels[k]
        child.solver.read_state(child.boxes[region + "_child"], TRANSFER)
        self._transfer.restrict(child.solver.state, parent.state, child.boxes[region],
                                child.boxes["lo"], child.solver.tau, parent.tau, self._les)
        parent.write_state(child.boxes[region], TRANSFER)

    # ----------------------------------------------------------------------------------- readouts
    def weights(self, k: int) -> np.ndarray:
        """Volume (level-0 cells) each node of level k owns, shape of its grid: a parent node owns none of
        the region under a child and half (per axis) on the child's interface; a child's ring nodes own
        half their cell (per axis) towards the inside, its unused last x layer nothing."""
        level = self.levels[k]
        w = np.ones(level.solver.shape)
        if k > 0:
            ring = []
            for a, n in enumerate(level.solver.shape):
                end = 2 * int(level.span[a])
                ring.append(np.where(np.arange(n) <= end, 1.0, 0.0))
                ring[-1][[0, end]] = 0.5
            w = _axis_product(ring)
        if k + 1 < len(self.levels):
            child = self.levels[k + 1]
            cover = [np.zeros(n) for n in level.solver.shape]
            for a in range(self.dim):
                cover[a][child.lo[a]: child.hi[a] + 1] = 1.0
                cover[a][[child.lo[a], child.hi[a]]] = 0.5
            w = w * (1.0 - _axis_product(cover))
        return w * level.spacing ** self.dim

    def total_mass(self) -> float:
        """Sum of every level's populations weighted by the volume its nodes own (`weights`), level-0
        units (a uniform level-0 grid at rest: its number of cells)."""
        return sum(float((lv.solver.density() * self.weights(k)).sum()) for k, lv in enumerate(self.levels))

    def total_momentum(self) -> np.ndarray:
        """Sum of c_i f_i weighted by the volume each node owns (level-0 lattice units, float64 (dim,)):
        a level's lattice velocity is the same as level 0's, so its momentum density adds as it is."""
        c = self.root.lattice.c.T.astype(np.float64)
        return sum(c @ np.tensordot(lv.solver.populations(), self.weights(k), axes=self.dim)
                   for k, lv in enumerate(self.levels))

    def _check_patch(self, k: int, parent_shape: tuple, lo: tuple, hi: tuple) -> None:
        if len(lo) != self.dim or len(hi) != self.dim:
            raise ValueError(f"patch {k}: corners need {self.dim} components, got {lo} and {hi}")
        for a, (low, high, n) in enumerate(zip(lo, hi, parent_shape, strict=True)):
            if not (2 <= low and high <= n - 3 and high - low >= 3):
                raise ValueError(f"patch {k} spans parent cells {low}..{high} along {bc.AXES[a]} (parent "
                                 f"has {n}, x rounded up to 4 k + 3 cells): it must keep 2 cells from the "
                                 "parent's faces and span at least 3 cells; shrink or move it")


def _axis_product(factors: list[np.ndarray]) -> np.ndarray:
    """Outer product of per-axis weights: an array of shape (len(f0), len(f1), ...)."""
    out = factors[0]
    for f in factors[1:]:
        out = np.multiply.outer(out, f)
    return out


@ti.data_oriented
class _Transfer:
    """Interpolation, restriction and rescaling kernels between two levels' state fields (natural layout,
    (slot, *cells) vectors of collision.n_moments values: drho, u, Pi)."""

    _cache: dict = {}

    def __init__(self, lattice, les: bool):
        self.lattice, self.dim, self.les = lattice, lattice.dim, les
        self.n = n_moments(lattice.dim)
        # prolong's interpolation taps (one index 0..3 per axis), by the first axis's index
        self.taps = [[(t0, *rest) for rest in itertools.product(range(4), repeat=self.dim - 1)]
                     for t0 in range(4)]

    @classmethod
    def get(cls, lattice, les: bool) -> "_Transfer":
        key = (lattice.name, les)
        if key not in cls._cache:
            cls._cache[key] = cls(lattice, les)
        return cls._cache[key]

    @ti.func
    def _rescale(self, m, tau0_from, tau0_to, les_coef, factor):
        """State m of a level with molecular relaxation time tau0_from as seen by a level whose time step
        is `factor` times as long (module doc): Pi scaled by factor tau_to / tau_from."""
        tau_from, tau_to = tau0_from, tau0_to
        if ti.static(self.les):
            pi = [m[1 + self.dim + k] for k in ti.static(range(self.n - 1 - self.dim))]
            tau_from = les_tau(self.lattice, pi, m[0], tau0_from, les_coef)
            # |S| in the level's lattice units, from |Pi| = 2 rho tau |S| / 3
            strain = 1.5 * stress_norm(self.lattice, pi) / ((1.0 + m[0]) * tau_from)
            tau_to = tau0_to + (les_coef / 6.0) * factor * strain
        scale = factor * tau_to / tau_from
        out = m
        for k in ti.static(range(1 + self.dim, self.n)):
            out[k] = m[k] * scale
        return out

    @ti.kernel
    def prolong(self, coarse: ti.template(), fine: ti.template(), box: ti.types.ndarray(),
                lo: ti.types.ndarray(), s0: ti.i32, s1: ti.i32, alpha: ti.f32, tau0_c: ti.f32, tau0_f: ti.f32,
                les_coef: ti.f32):
        """fine[TRANSFER, m] for the nodes m of the hollow box: the coarse state (1 - alpha) slot s0 +
        alpha slot s1 at coarse coordinates lo + m / 2 (cubic weights on odd m), rescaled to the fine
        level."""
        for t in range(box_lines(box, B_LO, B_HI)):
            bv = ti.Vector([box[j] for j in ti.static(range(N_BPARAMS))], dt=ti.i32)
            x, y, z0, z1, z2, n = hollow_line(bv, self.dim, t)
            for s in range(n):
                m = hollow_cell(bv, self.dim, x, y, z0, z1, z2, s)
                # per axis: a coinciding node (m even) reads its parent node (tap 1), a midpoint the 4
                # around it (taps 0..3 at offsets -1..2); the taps are unrolled, no run-time division
                odd = [m[a] % 2 == 1 for a in ti.static(range(self.dim))]
                base = [lo[a] + m[a] // 2 - 1 for a in ti.static(range(self.dim))]
                acc = ti.Vector.zero(ti.f32, self.n)
                for t0 in ti.static(range(4)):  # nested: each unrolled loop stays short
                    for taps in ti.static(self.taps[t0]):
                        used, w = True, 1.0
                        for a in ti.static(range(self.dim)):
                            if ti.static(taps[a] == 1):
                                w *= ti.select(odd[a], CUBIC[1], 1.0)
                            else:
                                used = used and odd[a]
                                w *= CUBIC[taps[a]]
                        if used:
                            node = [base[a] + taps[a] for a in ti.static(range(self.dim))]
                            now, then = coarse[ti.Vector([s0] + node)], coarse[ti.Vector([s1] + node)]
                            acc += w * ((1.0 - alpha) * now + alpha * then)
                fine[ti.Vector([TRANSFER] + m)] = self._rescale(acc, tau0_c, tau0_f, les_coef, 0.5)

    @ti.kernel
    def restrict(self, fine: ti.template(), coarse: ti.template(), box: ti.types.ndarray(),
                 lo: ti.types.ndarray(), tau0_f: ti.f32, tau0_c: ti.f32, les_coef: ti.f32):
        """coarse[TRANSFER, X] for the coarse nodes X of the hollow box: the fine state at the coinciding
        node 2 (X - lo), rescaled to the coarse level."""
        for t in range(box_lines(box, B_LO, B_HI)):
            bv = ti.Vector([box[j] for j in ti.static(range(N_BPARAMS))], dt=ti.i32)
            x, y, z0, z1, z2, n = hollow_line(bv, self.dim, t)
            for s in range(n):
                X = hollow_cell(bv, self.dim, x, y, z0, z1, z2, s)
                m = [2 * (X[a] - lo[a]) for a in ti.static(range(self.dim))]
                state = fine[ti.Vector([TRANSFER] + m)]
                coarse[ti.Vector([TRANSFER] + X)] = self._rescale(state, tau0_f, tau0_c, les_coef, 2.0)

