"""Immersed-boundary identities: delta kernels, interpolation, spreading, forcing, markers, internal fluid.

The grid-only identities run on a stand-in solver (fields only); the Newton's-third-law check and the
moving-marker check use the real `LBMSolver`.
"""

import math

import numpy as np
import pytest
import taichi as ti

from fidelity.lbm import geometry, runtime
from fidelity.lbm.immersed import (
    KERNEL_WIDTH,
    ImmersedBoundary,
    InternalFluidRate,
    delta_values,
    rigid_internal_momentum,
)

runtime.init("cpu")


class FieldsOnly:
    """The fields the IB touches; `compute_unforced_moments` restores a stored u* (no fluid dynamics)."""

    def __init__(self, shape, u_star=None, rho=1.0):
        self.shape, self.dim = tuple(shape), len(shape)
        self.rho = ti.field(ti.f32, shape)
        self.vel = ti.Vector.field(self.dim, ti.f32, shape)
        self.force = ti.Vector.field(self.dim, ti.f32, shape)
        self.rho.from_numpy(np.broadcast_to(np.float32(rho), shape).copy())
        self.u_star = np.zeros((*shape, self.dim), np.float32) if u_star is None else np.float32(u_star)
        self.vel.from_numpy(self.u_star)

    def compute_unforced_moments(self, lo, hi):
        box = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
        v = self.vel.to_numpy()
        v[box] = self.u_star[box]
        self.vel.from_numpy(v)


def grid_coords(shape):
    return np.stack(np.meshgrid(*[np.arange(n, dtype=np.float64) for n in shape], indexing="ij"), axis=-1)


@pytest.mark.parametrize("kernel", sorted(KERNEL_WIDTH))
def test_delta_partition_of_unity_and_first_moment(kernel):
    x = np.linspace(0.0, 1.0, 41)[:-1]
    offsets = np.arange(-3, 4)
    r = x[:, None] - offsets[None, :]
    phi = delta_values(kernel, r).reshape(r.shape).astype(np.float64)
    assert np.all(phi >= 0)
    assert np.all(phi[np.abs(r) >= KERNEL_WIDTH[kernel] / 2] == 0)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=2e-6)
    np.testing.assert_allclose((r * phi).sum(axis=1), 0.0, atol=2e-6)


@pytest.mark.parametrize("shape", [(24, 20), (14, 12, 10)])
def test_interpolation_of_linear_fields_is_exact(shape):
    rng = np.random.default_rng(0)
    dim = len(shape)
    grad = rng.normal(size=(dim, dim)) * 0.01
    x = grid_coords(shape)
    u = 0.05 + x @ grad.T
    fluid = FieldsOnly(shape, u_star=u, rho=1.0)
    fluid.rho.from_numpy((1.0 + 0.001 * x.sum(axis=-1)).astype(np.float32))
    pts = rng.uniform(3.0, np.array(shape) - 4.0, size=(50, dim))
    ib = ImmersedBoundary(fluid, geometry.from_points(pts, np.ones(50)))
    u_m, rho_m = ib.interpolate()
    np.testing.assert_allclose(u_m, 0.05 + pts @ grad.T, atol=2e-6)
    np.testing.assert_allclose(rho_m, 1.0 + 0.001 * pts.sum(axis=1), atol=2e-6)


def _cross(r, f):
    return r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0] if r.shape[1] == 2 else np.cross(r, f)


@pytest.mark.parametrize("kernel, dim", [("roma3", 2), ("peskin4", 2), ("roma3", 3)])
def test_spreading_conserves_force_and_torque(kernel, dim):
    shape = (20, 18) if dim == 2 else (16, 14, 12)
    rng = np.random.default_rng(1)
    fluid = FieldsOnly(shape, u_star=rng.normal(size=(*shape, dim)) * 0.02)
    pts = rng.uniform(4.0, np.array(shape) - 5.0, size=(30, dim))
    ib = ImmersedBoundary(fluid, geometry.from_points(pts, rng.uniform(0.5, 1.5, 30)),
                          velocities=rng.normal(size=(30, dim)) * 0.02, kernel=kernel, iterations=1)
    ib.apply()
    f_k = ib.marker_forces()
    grid_f = fluid.force.to_numpy().astype(np.float64)
    x = grid_coords(shape)
    np.testing.assert_allclose(grid_f.reshape(-1, dim).sum(axis=0), f_k.sum(axis=0), rtol=1e-5, atol=1e-7)
    grid_t = _cross(x.reshape(-1, dim), grid_f.reshape(-1, dim)).sum(axis=0)
    np.testing.assert_allclose(grid_t, _cross(pts, f_k).sum(axis=0), rtol=1e-5, atol=1e-6)
    force, torque = ib.body_wrench()
    np.testing.assert_allclose(force[0], -f_k.sum(axis=0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(torque[0], -np.atleast_1d(_cross(pts, f_k).sum(axis=0)), rtol=1e-5, atol=1e-8)


def test_force_written_last_step_is_cleared_when_markers_move():
    shape = (30, 24)
    fluid = FieldsOnly(shape, u_star=np.full((*shape, 2), 0.03))
    circle = geometry.circle((10.0, 12.0), 3.0, 1.0)
    ib = ImmersedBoundary(fluid, circle)
    ib.apply()
    ib.set_markers(circle.positions + [8.0, 0.0])
    ib.apply()
    f = np.linalg.norm(fluid.force.to_numpy(), axis=-1)
    assert f[:12].max() == 0.0  # old footprint (x <= 14.5) cleared, except where the new one overlaps
    np.testing.assert_allclose(f.sum(), np.linalg.norm(ib.marker_forces(), axis=1).sum(), rtol=0.5)


def test_multi_direct_forcing_reduces_slip():
    shape = (40, 40)
    u_star = np.zeros((*shape, 2))
    u_star[..., 0] = 0.05
    fluid = FieldsOnly(shape, u_star=u_star)
    slips = []
    for iterations in (1, 2, 4):  # each apply() starts again from u* (restored by the stand-in)
        ib = ImmersedBoundary(fluid, geometry.circle((20.0, 20.0), 6.0, 1.0), iterations=iterations)
        ib.apply()
        slips.append(ib.slip())
    assert all(b < a for a, b in zip(slips, slips[1:], strict=False)), slips
    assert slips[-1] < 0.2 * slips[0], slips


@pytest.mark.parametrize("make", ["circle", "sphere"])
def test_marker_spacing_is_about_dx(make):
    dx, radius = 0.5, 6.0
    if make == "circle":
        m = geometry.circle((0.0, 0.0), radius, dx, retraction=0.3)
        r = radius - 0.3 * dx
        np.testing.assert_allclose(m.weights.sum(), 2 * math.pi * r * dx, rtol=1e-12)
    else:
        m = geometry.sphere((0.0, 0.0, 0.0), radius, dx, retraction=0.3)
        r = radius - 0.3 * dx
        np.testing.assert_allclose(m.weights.sum(), 4 * math.pi * r * r * dx, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(m.positions, axis=1), r, rtol=1e-12)
    d = np.linalg.norm(m.positions[:, None] - m.positions[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    nearest = d.min(axis=1)
    assert 0.8 * dx < np.median(nearest) < 1.2 * dx
    assert nearest.min() > 0.5 * dx and nearest.max() < 1.5 * dx


def test_marker_set_validation_and_concat():
    a = geometry.circle((5.0, 5.0), 2.0, 1.0)
    b = geometry.circle((15.0, 5.0), 2.0, 1.0)
    both = geometry.MarkerSet.concat([a, b])
    assert both.n_bodies == 2 and set(both.body_ids[len(a):]) == {1}
    with pytest.raises(ValueError, match="weights"):
        geometry.from_points(np.zeros((3, 2)), np.ones(2))
    with pytest.raises(ValueError, match="> 0"):
        geometry.from_points(np.zeros((3, 2)), np.array([1.0, 0.0, 1.0]))
    fluid = FieldsOnly((12, 12))
    with pytest.raises(ValueError, match="outside the grid"):
        ImmersedBoundary(fluid, geometry.circle((2.0, 6.0), 2.0, 1.0))
    with pytest.raises(ValueError, match="3-D but the solver is 2-D"):
        ImmersedBoundary(fluid, geometry.sphere((6.0, 6.0, 6.0), 2.0, 1.0))
    with pytest.raises(ValueError, match="delta kernel"):
        ImmersedBoundary(fluid, geometry.circle((6.0, 6.0), 2.0, 1.0), kernel="hat")


def test_per_body_wrench_about_given_points():
    fluid = FieldsOnly((40, 20), u_star=np.full((40, 20, 2), 0.02))
    bodies = geometry.MarkerSet.concat([geometry.circle((10.0, 10.0), 3.0, 1.0),
                                        geometry.circle((28.0, 10.0), 3.0, 1.0)])
    ib = ImmersedBoundary(fluid, bodies)
    ib.apply()
    f_k = ib.marker_forces()
    points = np.array([[10.0, 10.0], [0.0, 0.0]])
    force, torque = ib.body_wrench(points)
    for b in range(2):
        sel = bodies.body_ids == b
        np.testing.assert_allclose(force[b], -f_k[sel].sum(axis=0), rtol=1e-6)
        r = bodies.positions[sel] - points[b]
        np.testing.assert_allclose(torque[b, 0], -_cross(r, f_k[sel]).sum(), rtol=1e-5, atol=1e-7)
    assert force[0, 0] > 0  # a body at rest in a +x stream is pushed along +x


def test_internal_fluid_rate_of_a_rigid_body():
    """Uniformly accelerating, spinning-up disc: F_int = ρ V a, T_int about the centroid = ρ I_c α."""
    rate = InternalFluidRate(dt=1.0)
    volume, inertia = math.pi * 25.0, math.pi * 5.0**4 / 2  # disc of radius 5 cells, polar moment
    a, alpha = np.array([1e-4, -2e-4]), 3e-6
    for step in range(3):
        p, ang = rigid_internal_momentum([volume], [[10.0, 10.0]], [a * step], [alpha * step],
                                         [[[inertia]]], [[10.0, 10.0]], rho=1.0)
        force, torque = rate.update(p, ang)
    np.testing.assert_allclose(force[0], volume * a, rtol=1e-12)
    np.testing.assert_allclose(torque[0, 0], inertia * alpha, rtol=1e-12)
    # about a point off the centroid the translation adds (x_c - p) x dP/dt
    rate2 = InternalFluidRate()
    for step in range(2):
        p, ang = rigid_internal_momentum([volume], [[10.0, 10.0]], [a * step], [0.0], [[[inertia]]],
                                         [[0.0, 0.0]])
        force, torque = rate2.update(p, ang, point_velocity=[[0.0, 0.0]])
    np.testing.assert_allclose(torque[0, 0], volume * (10.0 * a[1] - 10.0 * a[0]), rtol=1e-12)


def _compiled_kernel_count() -> int:
    names = ("_apply_kernel", "_interpolate_kernel")
    return sum(len(getattr(ImmersedBoundary, n)._primal.compiled_kernels) for n in names)


@pytest.mark.parametrize("lattice, collision", [("D2Q9", "bgk"), ("D2Q9", "regularized"),
                                                ("D3Q19", "regularized")])
def test_newtons_third_law_force_on_body_equals_fluid_momentum_change(lattice, collision):
    """Periodic box: one IB step changes the fluid momentum by exactly minus the force on the body."""
    from fidelity.lbm.solver import LBMSolver

    if lattice == "D2Q9":
        shape, markers = (32, 24), geometry.circle((15.3, 12.2), 4.0, 1.0)
    else:
        shape, markers = (24, 16, 16), geometry.sphere((11.6, 8.1, 7.9), 3.5, 1.0)
    solver = LBMSolver(shape, lattice=lattice, nu=0.05, collision=collision, smagorinsky=None)
    velocities = np.zeros((len(markers), len(shape)))
    velocities[:, :2] = [0.02, -0.01]
    ib = ImmersedBoundary(solver, markers, velocities=velocities)
    for _ in range(3):
        before = solver.total_momentum()
        ib.apply()
        solver.step()
        gained = solver.total_momentum() - before
        force, _ = ib.body_wrench()
        assert np.abs(force[0]).max() > 1e-3
        np.testing.assert_allclose(gained, -force[0], rtol=1e-5, atol=1e-5 * np.abs(force[0]).max())


def test_moving_markers_do_not_recompile():
    from fidelity.lbm.solver import LBMSolver

    solver = LBMSolver((48, 32), lattice="D2Q9", nu=0.05, collision="bgk", smagorinsky=None)
    circle = geometry.circle((12.0, 16.0), 4.0, 1.0)
    ib = ImmersedBoundary(solver, circle, velocities=np.tile([0.05, 0.0], (len(circle), 1)))
    ib.apply()
    solver.step()
    ib.body_wrench()
    compiled = _compiled_kernel_count()
    for n in range(1, 21):
        ib.set_markers(circle.positions + [0.05 * n, 0.0], np.tile([0.05, 0.0], (len(circle), 1)))
        ib.apply()
        solver.step()
        ib.body_wrench()
    assert _compiled_kernel_count() == compiled
