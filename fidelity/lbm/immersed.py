"""Immersed boundary (multi-direct forcing) for rigid bodies on the lattice-Boltzmann grid.

Units and frames: lattice units throughout (dx = dt = 1, reference density 1), world (grid) frame.
Marker positions are in cells with cell index i at coordinate i; marker velocities in cells/step;
marker weights are volumes in cells^dim (see `geometry`); forces are lattice forces (momentum per step,
per unit depth in 2-D) and torques lattice force × cells. Convert to SI with the units object.

One `apply()` before each `solver.step()` (Guo forcing, u = u* + F/(2ρ)):
  1. the solver writes ρ and u* = Σ c f / ρ into `rho`/`vel` on the box around the markers;
  2. the force this IB wrote at the previous step is cleared (the box of its kernel support then);
  3. `iterations` times: interpolate u and ρ at the markers, ΔF_k = 2 ρ_k (U_k − u_k) ΔV_k,
     accumulate ΔF_k in the marker force and spread ΔF_k/(2ρ) into `vel` (multi-direct forcing);
     the last pass also spreads the accumulated marker forces into `force`, which the next step applies.
The IB assumes it is the only writer of `force` inside its box. For speed, let the solver read the force
only there: `solver.force_box = ib.box()` after each apply().

Per body: `body_wrench(points)` gives the force and torque of the fluid on each body from its markers;
`InternalFluidRate` adds the internal-fluid term d/dt ∫ρu dV of Suzuki & Inamuro (2011), from a
rigid-body estimate (`rigid_internal_momentum`) or any other (e.g. lattice-integrated) momentum.

On CPU the marker loops run serially, so the spreading is bit-reproducible (and faster than contended
atomics or parallel dispatch); on GPU they run in parallel with atomic adds.
Marker positions/velocities may change every step through `set_markers` (fields are reused: no
allocation, no recompilation).
"""


import numpy as np
import taichi as ti

from fidelity.lbm import runtime
from fidelity.lbm.boxes import box_line, box_lines
from fidelity.lbm.geometry import MarkerSet

KERNEL_WIDTH = {"roma3": 3, "peskin4": 4}  # support in cells per direction


@ti.func
def _phi_roma3(r):
    """Roma, Peskin & Berger (1999) 3-point kernel, support |r| < 1.5."""
    a = ti.abs(r)
    out = 0.0
    if a <= 0.5:
        out = (1.0 + ti.sqrt(1.0 - 3.0 * a * a)) / 3.0
    elif a < 1.5:
        out = (5.0 - 3.0 * a - ti.sqrt(ti.max(0.0, 1.0 - 3.0 * (1.0 - a) * (1.0 - a)))) / 6.0
    return out


@ti.func
def _phi_peskin4(r):
    """Peskin (2002) 4-point kernel, support |r| < 2."""
    a = ti.abs(r)
    out = 0.0
    if a <= 1.0:
        out = (3.0 - 2.0 * a + ti.sqrt(1.0 + 4.0 * a - 4.0 * a * a)) / 8.0
    elif a < 2.0:
        out = (5.0 - 2.0 * a - ti.sqrt(ti.max(0.0, -7.0 + 12.0 * a - 4.0 * a * a))) / 8.0
    return out


def _phi_func(kernel: str):
    if kernel not in KERNEL_WIDTH:
        raise ValueError(f"unknown delta kernel {kernel!r}; choose one of {sorted(KERNEL_WIDTH)}")
    return _phi_roma3 if kernel == "roma3" else _phi_peskin4


def delta_values(kernel: str, r: np.ndarray) -> np.ndarray:
    """1-D kernel φ(r) of `kernel` at distances r (cells), evaluated by the Taichi function the IB uses."""
    phi = _phi_func(kernel)
    r = np.ascontiguousarray(r, dtype=np.float32).reshape(-1)
    src = ti.field(ti.f32, len(r))
    dst = ti.field(ti.f32, len(r))
    src.from_numpy(r)

    @ti.kernel
    def run():
        for i in src:
            dst[i] = phi(src[i])

    run()
    return dst.to_numpy()


_F32_2D = ti.types.ndarray(dtype=ti.f32, ndim=2)


@ti.data_oriented
class ImmersedBoundary:
    """Rigid-body markers coupled to an `LBMSolver`-like object by multi-direct forcing.

    solver: needs `dim`, `shape`, `rho`, `vel`, `force` fields and `compute_unforced_moments(lo, hi)`.
    markers: `geometry.MarkerSet` in lattice units. velocities: (n, dim) cells/step (default 0).
    kernel: "roma3" (default, cheaper) or "peskin4". iterations: multi-direct forcing passes (≥ 1).
    """

    def __init__(self, solver, markers: MarkerSet, velocities=None, kernel: str = "roma3",
                 iterations: int = 3):
        if markers.dim != solver.dim:
            raise ValueError(f"markers are {markers.dim}-D but the solver is {solver.dim}-D")
        if int(iterations) < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        self.solver, self.dim, self.n = solver, solver.dim, len(markers)
        self.shape = tuple(int(s) for s in solver.shape)
        self.n_bodies, self._iterations, self.kernel = markers.n_bodies, int(iterations), kernel
        self.width = KERNEL_WIDTH.get(kernel, 0)
        self._phi = _phi_func(kernel)
        # CPU: serial marker loops (bit-reproducible spreading; measured faster than parallel loops, whose
        # dispatch costs more than the work: 5,000-marker sphere apply 1.75 ms serial, 2.29 ms with the
        # non-spreading loops parallel; 284-marker fish 0.16 / 0.35 ms); GPU: parallel, atomic adds
        self._serial = runtime.is_cpu()
        dim, n, w = self.dim, self.n, self.width
        self._wdims = [w] * dim  # support node offsets: ti.ndrange(*self._wdims)
        self.base = ti.Vector.field(dim, ti.i32, n)          # lowest support node of each marker
        self.phi = ti.Matrix.field(dim, w, ti.f32, n)        # 1-D kernel weights of the support nodes
        self.u_m = ti.Vector.field(dim, ti.f32, n)           # interpolated fluid velocity
        self.rho_m = ti.field(ti.f32, n)                     # interpolated density
        self.f_m = ti.Vector.field(dim, ti.f32, n)           # force each marker puts into the fluid
        self._w32 = np.ascontiguousarray(markers.weights, dtype=np.float32)  # read by the kernels
        self.body_ids = markers.body_ids.copy()
        self._f_host = np.zeros((n, dim), np.float32)        # written by apply(): this apply's forces
        self._f_sum = np.zeros((n, dim))                     # summed over applies since take_force_sum()
        self._box = None          # box of the last apply(), [lo, hi): this IB's forces are there
        self.set_markers(markers.positions, velocities)

    @property
    def iterations(self) -> int:
        """Multi-direct forcing passes per apply() (fixed at construction: compiled into the kernel)."""
        return self._iterations

    # ---------------------------------------------------------------- host side
    def set_markers(self, positions, velocities=None, weights=None) -> None:
        """New marker positions (n, dim) in cells, velocities (n, dim) in cells/step (default 0) and,
        for a deforming body, new weights (n,) in cells^dim (default: unchanged)."""
        pos = np.asarray(positions, dtype=np.float64)
        if pos.shape != (self.n, self.dim):
            raise ValueError(f"positions must have shape {(self.n, self.dim)}, got {pos.shape}")
        vel = np.zeros_like(pos) if velocities is None else np.asarray(velocities, dtype=np.float64)
        if vel.shape != pos.shape:
            raise ValueError(f"velocities must have shape {pos.shape}, got {vel.shape}")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            raise ValueError("marker positions and velocities must be finite")
        lo = np.floor(pos.min(axis=0) - self.width / 2 + 1).astype(int)
        hi = np.floor(pos.max(axis=0) - self.width / 2 + 1).astype(int) + self.width
        if np.any(lo < 0) or np.any(hi > np.array(self.shape)):
            raise ValueError(f"marker kernel support spans cells {lo.tolist()}..{(hi - 1).tolist()}, outside "
                             f"the grid {self.shape}; keep markers at least {self.width / 2 + 1:g} cells "
                             "from the domain faces (the IB does not wrap across periodic faces)")
        if weights is not None:
            w = np.array(weights, dtype=np.float32).reshape(-1)  # a copy: the caller may reuse its array
            if w.shape != (self.n,) or not np.all(w > 0):
                raise ValueError(f"weights must be {self.n} positive marker volumes, got shape {w.shape}")
            self._w32 = w
        self.positions, self.velocities = pos, vel
        self._pos32 = np.ascontiguousarray(pos, dtype=np.float32)   # read by the kernels (zero-copy on CPU)
        self._vel32 = np.ascontiguousarray(vel, dtype=np.float32)
        self._support = (lo, hi)

    def box(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Box [lo, hi) of cells the next apply() touches: support now ∪ support at the last apply."""
        lo, hi = self._support
        if self._box is not None:
            lo, hi = np.minimum(lo, self._box[0]), np.maximum(hi, self._box[1])
        return tuple(int(v) for v in lo), tuple(int(v) for v in hi)

    def apply(self) -> None:
        """Compute this step's IB force into `solver.force` (call once before each solver.step())."""
        lo, hi = self.box()
        self.solver.compute_unforced_moments(lo, hi)
        self._apply_kernel(self._pos32, self._vel32, self._w32, self._f_host, self._last_box())
        self._f_sum += self._f_host
        self._box = self._support

    def clear(self) -> None:
        """Zero the force this IB spread at its last apply() and forget that apply (e.g. on a reset)."""
        if self._box is not None:
            self._clear_kernel(self._last_box())
        self._box = None

    def _last_box(self) -> np.ndarray:
        """The box of the last apply() as (lo, hi) concatenated, int32; empty before the first."""
        if self._box is None:
            return np.zeros(2 * self.dim, np.int32)
        return np.concatenate(self._box).astype(np.int32)

    def interpolate(self) -> tuple[np.ndarray, np.ndarray]:
        """Fluid velocity (n, dim) and density (n,) interpolated at the markers from `vel` and `rho` now."""
        self._interpolate_kernel(self._pos32)
        return self.u_m.to_numpy().astype(np.float64), self.rho_m.to_numpy().astype(np.float64)

    def slip(self) -> float:
        """Largest |U − u| at the markers (cells/step) for the current `vel` field."""
        u, _ = self.interpolate()
        return float(np.max(np.linalg.norm(self.velocities - u, axis=1)))

    def marker_forces(self) -> np.ndarray:
        """(n, dim) force each marker put into the fluid at the last apply() (lattice force units)."""
        return self._f_host.astype(np.float64)

    def take_force_sum(self) -> np.ndarray:
        """(n, dim) marker forces summed over the applies since the last call (lattice force units, float64
        sum of the fp32 forces), then reset to zero: one readout for several LBM substeps."""
        out, self._f_sum = self._f_sum, np.zeros_like(self._f_sum)
        return out

    def body_wrench(self, points=None) -> tuple[np.ndarray, np.ndarray]:
        """Force (n_bodies, dim) and torque (n_bodies, 1 or 3) of the fluid ON each body from its markers.

        F_b = −Σ_k f_k, T_b = −Σ_k (X_k − p_b) × f_k over the markers of body b at their current
        positions, about `points` (n_bodies, dim) cells (default: the origin). Lattice units, float64.
        Add the internal-fluid correction (`InternalFluidRate`) to get the full hydrodynamic load.
        """
        p = np.zeros((self.n_bodies, self.dim)) if points is None else np.asarray(points, dtype=np.float64)
        f = -self.marker_forces()
        t = _cross(self.positions - p.reshape(self.n_bodies, self.dim)[self.body_ids], f)
        per_body = [np.bincount(self.body_ids, weights=col, minlength=self.n_bodies)
                    for col in np.concatenate([f, t], axis=1).T]
        wrench = np.stack(per_body, axis=1)
        return wrench[:, : self.dim], wrench[:, self.dim:]

    # ---------------------------------------------------------------- kernels
    @ti.func
    def _delta(self, p, J):
        """Tensor-product kernel weight of support node J from the 1-D weights p (dim × width)."""
        d = p[0, J[0]]
        for a in ti.static(range(1, self.dim)):
            d *= p[a, J[a]]
        return d

    @ti.func
    def _locate(self, pos: ti.template()):
        ti.loop_config(serialize=self._serial)
        for k in range(self.n):
            x = ti.Vector([pos[k, a] for a in ti.static(range(self.dim))])
            b = ti.floor(x - self.width / 2.0 + 1.0, ti.i32)
            p = ti.Matrix.zero(ti.f32, self.dim, self.width)
            for a in ti.static(range(self.dim)):
                for j in ti.static(range(self.width)):
                    p[a, j] = self._phi(x[a] - ti.cast(b[a] + j, ti.f32))
            self.base[k] = b
            self.phi[k] = p

    @ti.func
    def _interpolate(self, with_rho: ti.template()):
        ti.loop_config(serialize=self._serial)
        for k in range(self.n):
            b, p = self.base[k], self.phi[k]
            u = ti.Vector.zero(ti.f32, self.dim)
            r = 0.0
            for J in ti.static(ti.grouped(ti.ndrange(*self._wdims))):
                d = self._delta(p, J)
                u += d * self.solver.vel[b + J]
                if ti.static(with_rho):
                    r += d * self.solver.rho[b + J]
            self.u_m[k] = u
            if ti.static(with_rho):
                self.rho_m[k] = r

    @ti.kernel
    def _interpolate_kernel(self, pos: _F32_2D):
        self._locate(pos)
        self._interpolate(True)

    @ti.func
    def _clear_box(self, box: ti.template()):
        """Zero the force field in the box [box[:dim], box[dim:]) (cells; walked as in boxes.box_lines)."""
        for t in range(box_lines(box, 0, self.dim)):
            x, y, z0, z1 = box_line(box, 0, self.dim, self.dim, t)
            for z in range(z0, z1):
                cell = ti.Vector([x, y] if ti.static(self.dim == 2) else [x, y, z])
                self.solver.force[cell] = ti.Vector.zero(ti.f32, self.dim)

    @ti.kernel
    def _clear_kernel(self, box: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        self._clear_box(box)

    @ti.kernel
    def _apply_kernel(self, pos: _F32_2D, vel: _F32_2D, weight: ti.types.ndarray(dtype=ti.f32, ndim=1),
                      out: _F32_2D, last: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        """All of apply() after the moments, in one launch (launches cost ~0.1-0.2 ms each on CPU); the
        marker forces are written to `out` (host memory, zero-copy on CPU)."""
        # 1. zero the force this IB spread at the previous apply(): its box `last` (empty at the first)
        self._clear_box(last)
        # 2. kernel weights at the new positions
        self._locate(pos)
        # 3. multi-direct forcing: interpolate; ΔF = 2ρ(U − u)ΔV; vel += spread ΔF/(2ρ) (Guo: u = u* + F/2ρ);
        #    the last pass also spreads the accumulated marker forces into the force field
        for it in ti.static(range(self.iterations)):
            self._interpolate(it == 0)  # rho does not change during apply(): interpolate it once
            ti.loop_config(serialize=self._serial)
            for k in range(self.n):
                target = ti.Vector([vel[k, a] for a in ti.static(range(self.dim))])
                df = 2.0 * self.rho_m[k] * (target - self.u_m[k]) * weight[k]
                f = df
                if ti.static(it > 0):
                    f += self.f_m[k]
                self.f_m[k] = f
                b, p = self.base[k], self.phi[k]
                for J in ti.static(ti.grouped(ti.ndrange(*self._wdims))):
                    d = self._delta(p, J)
                    self.solver.vel[b + J] += (d / (2.0 * self.solver.rho[b + J])) * df
                    if ti.static(it == self.iterations - 1):
                        self.solver.force[b + J] += d * f
                if ti.static(it == self.iterations - 1):
                    for a in ti.static(range(self.dim)):
                        out[k, a] = f[a]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b per row; in 2-D the z component, shape (n, 1)."""
    if a.shape[-1] == 2:
        return (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])[..., None]
    return np.cross(a, b)


def rigid_internal_momentum(volume, centroid, velocity, omega, inertia, point, rho: float = 1.0):
    """Momentum of fluid filling rigid bodies that move rigidly (Suzuki & Inamuro 2011, rigid approximation).

    Per body b (arrays with a leading n_bodies axis): volume V (cells^dim), centroid x_c and torque point p
    (cells), velocity u_c of the centroid (cells/step), angular velocity ω (2-D: (1,), 3-D: (3,), rad/step),
    inertia I_c = ∫ (|r|² 1 − r rᵀ) dV about the centroid ((1,1) in 2-D, (3,3) in 3-D, cells^(dim+2)).
    Returns P = ρ V u_c and L = ρ [V (x_c − p) × u_c + I_c ω] about p.
    """
    volume = np.asarray(volume, dtype=np.float64).reshape(-1, 1)
    velocity = np.atleast_2d(np.asarray(velocity, dtype=np.float64))
    r = np.atleast_2d(np.asarray(centroid, dtype=np.float64) - np.asarray(point, dtype=np.float64))
    spin = np.einsum("bij,bj->bi", np.asarray(inertia, dtype=np.float64).reshape(len(volume), *(2 * [
        1 if velocity.shape[1] == 2 else 3])), np.asarray(omega, dtype=np.float64).reshape(len(volume), -1))
    return rho * volume * velocity, rho * (volume * _cross(r, velocity) + spin)


class InternalFluidRate:
    """Force and torque the fluid inside the bodies needs: F_int = dP/dt, T_int = dL_p/dt + v_p × P.

    `update(P, L, point_velocity)` takes this step's internal-fluid momenta (from `rigid_internal_momentum`,
    or integrated over the lattice cells inside the body) and returns (F_int, T_int) by a backward
    difference over `dt` steps; zero at the first call. Add them to `ImmersedBoundary.body_wrench`.
    """

    def __init__(self, dt: float = 1.0):
        self.dt, self._prev = float(dt), None

    def update(self, momentum: np.ndarray, angular: np.ndarray, point_velocity=None):
        momentum, angular = np.asarray(momentum, dtype=np.float64), np.asarray(angular, dtype=np.float64)
        prev, self._prev = self._prev, (momentum, angular)
        if prev is None:
            return np.zeros_like(momentum), np.zeros_like(angular)
        force = (momentum - prev[0]) / self.dt
        torque = (angular - prev[1]) / self.dt
        if point_velocity is not None:
            torque = torque + _cross(np.atleast_2d(np.asarray(point_velocity, dtype=np.float64)), momentum)
        return force, torque
