"""Velocity-set identities, equilibrium moments (numpy and the Taichi function) and the units object."""

import math
import warnings

import numpy as np
import pytest
import taichi as ti

from fidelity.lbm import runtime
from fidelity.lbm.lattice import CS2, D2Q9, D3Q19, equilibrium, get_lattice
from fidelity.lbm.units import Units

runtime.init("cpu")
LATTICES = [D2Q9, D3Q19]


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_velocity_set_isotropy(lat):
    c = lat.c.astype(float)
    assert lat.q == {2: 9, 3: 19}[lat.dim]
    assert np.isclose(lat.w.sum(), 1.0)
    assert np.allclose(lat.w @ c, 0.0)
    assert np.allclose(np.einsum("q,qa,qb->ab", lat.w, c, c), CS2 * np.eye(lat.dim))
    assert np.allclose(np.einsum("q,qa,qb,qc->abc", lat.w, c, c, c), 0.0)
    assert np.array_equal(lat.c[lat.opposite], -lat.c)
    for a in range(lat.dim):
        m = lat.mirror(a)
        flipped = lat.c.copy()
        flipped[:, a] *= -1
        assert np.array_equal(lat.c[m], flipped)


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_equilibrium_moments_numpy(lat):
    rng = np.random.default_rng(1)
    rho = 1 + 0.1 * rng.standard_normal(50)
    u = 0.1 * rng.standard_normal((50, lat.dim))
    feq = lat.equilibrium(rho, u)
    assert np.allclose(feq.sum(axis=0), rho, rtol=0, atol=1e-12)
    assert np.allclose(np.einsum("qd,qn->nd", lat.c, feq), rho[:, None] * u, rtol=0, atol=1e-12)
    stress = np.einsum("qa,qb,qn->nab", lat.c, lat.c, feq)
    expect = rho[:, None, None] * (CS2 * np.eye(lat.dim) + np.einsum("na,nb->nab", u, u))
    assert np.allclose(stress, expect, atol=1e-12)


@pytest.mark.parametrize("lat", LATTICES, ids=lambda lat: lat.name)
def test_equilibrium_moments_taichi(lat):
    """The shifted Taichi equilibrium (f_eq - w) has sum drho and first moment rho u, in fp32."""
    n = 64
    rng = np.random.default_rng(2)
    drho = (0.1 * rng.standard_normal(n)).astype(np.float32)
    u = (0.1 * rng.standard_normal((n, lat.dim))).astype(np.float32)
    d_in = ti.field(ti.f32, n)
    u_in = ti.Vector.field(lat.dim, ti.f32, n)
    g_out = ti.Vector.field(lat.q, ti.f32, n)
    d_in.from_numpy(drho)
    u_in.from_numpy(u)

    @ti.kernel
    def run():
        for k in range(n):
            geq = equilibrium(lat, d_in[k], [u_in[k][a] for a in ti.static(range(lat.dim))])
            for i in ti.static(range(lat.q)):
                g_out[k][i] = geq[i]

    run()
    g = g_out.to_numpy().astype(np.float64).T
    rho = 1 + drho.astype(np.float64)
    assert np.allclose(g.sum(axis=0), drho, atol=1e-6)
    assert np.allclose(np.einsum("qd,qn->nd", lat.c, g), rho[:, None] * u, atol=1e-6)
    assert np.allclose(g + lat.w[:, None], lat.equilibrium(rho, u.astype(np.float64)), atol=1e-6)


def test_get_lattice_rejects_unknown():
    assert get_lattice("d3q19") is D3Q19
    with pytest.raises(ValueError, match="D2Q9"):
        get_lattice("D3Q27")


def test_units_conversions_and_tau():
    un = Units(dx=0.01, dt=1e-3, nu=1e-6)
    assert math.isclose(un.nu_lattice, 1e-5)
    assert math.isclose(un.tau, 0.5 + 3e-5)
    assert math.isclose(un.velocity_to_physical(un.velocity_to_lattice(0.3)), 0.3)
    assert un.steps(0.0105) == 11
    fast = Units.from_speed(dx=0.02, speed=0.5, lattice_speed=0.1)
    assert math.isclose(fast.dt, 0.004) and math.isclose(fast.velocity_to_lattice(0.5), 0.1)


@pytest.mark.parametrize("nu", [0.0, -1e-6])
def test_units_refuse_tau_at_or_below_half(nu):
    with pytest.raises(ValueError, match=r"tau = .*<= 0.5.*positive nu"):
        Units(dx=0.01, dt=1e-3, nu=nu)


def test_units_warn_on_mach():
    un = Units(dx=0.01, dt=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert un.check_mach(0.5) < 0.15  # 0.05 cells/step: Ma = 0.087, silent
    with pytest.warns(RuntimeWarning, match="Mach number 0.173"):
        un.check_mach(1.0)  # 0.1 cells/step
