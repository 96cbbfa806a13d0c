"""LBMSolver: streaming/collision against a numpy reference, conservation, boundaries, the IB contract,
the divergence check and determinism (small grids; lattice units)."""

import numpy as np
import pytest

from fidelity.lbm import runtime
from fidelity.lbm.boundary import Boundaries, Face
from fidelity.lbm.lattice import D2Q9, D3Q19
from fidelity.lbm.solver import LBMDivergenceError, LBMSolver

runtime.init("cpu")


def reference_step(lat, f, tau, force):
    """One periodic pull-stream + BGK + Guo step in float64 numpy (unshifted populations)."""
    axes = tuple(range(lat.dim))
    f = np.stack([np.roll(f[i], shift=tuple(lat.c[i]), axis=axes) for i in range(lat.q)])
    c = lat.c.astype(float)
    rho = f.sum(0)
    u = (np.einsum("qd,q...->...d", c, f) + 0.5 * force) / rho[..., None]
    cu = np.einsum("qd,...d->q...", c, u)
    cf = np.einsum("qd,...d->q...", c, force)
    w = lat.w.reshape((-1,) + (1,) * lat.dim)
    source = w * (3 * (cf - (u * force).sum(-1)) + 9 * cu * cf)
    return f - (f - lat.equilibrium(rho, u)) / tau + (1 - 0.5 / tau) * source


def random_state(solver, seed=0, du=0.02, drho=0.01):
    rng = np.random.default_rng(seed)
    vel = du * rng.standard_normal(solver.shape + (solver.dim,))
    solver.initialize(1 + drho * rng.standard_normal(solver.shape), vel)


@pytest.mark.parametrize("lattice,shape", [("D2Q9", (16, 6)), ("D3Q19", (16, 6, 5))])
def test_periodic_bgk_with_force_matches_numpy_reference(lattice, shape):
    lat = {"D2Q9": D2Q9, "D3Q19": D3Q19}[lattice]
    solver = LBMSolver(shape, lattice=lattice, nu=0.05, collision="bgk", smagorinsky=None)
    random_state(solver)
    force = (1e-3 * np.random.default_rng(3).standard_normal(shape + (lat.dim,))).astype(np.float32)
    solver.force.from_numpy(force)
    f = solver.populations()
    solver.step(3)
    for _ in range(3):
        f = reference_step(lat, f, solver.tau, force.astype(np.float64))
    assert np.abs(solver.populations() - f).max() < 2e-7
    assert solver.steps == 3


def test_regularized_equals_bgk_at_tau_one():
    """At omega = 1 both operators return f_eq (+ S/2): identical up to fp32 round-off."""
    out = []
    for collision in ("bgk", "regularized"):
        solver = LBMSolver((16, 8), lattice="D2Q9", nu=1 / 6, collision=collision, smagorinsky=None)
        random_state(solver, seed=4)
        solver.step(5)
        out.append(solver.populations())
    assert np.abs(out[0] - out[1]).max() < 1e-6


@pytest.fixture(scope="module")
def production3d():
    """The production operator (regularized + Smagorinsky) on a small periodic D3Q19 box."""
    return LBMSolver((16, 8, 8), lattice="D3Q19", nu=1e-3, collision="regularized", smagorinsky=0.1)


def test_mass_and_momentum_conserved_periodic(production3d):
    solver = production3d
    random_state(solver, seed=5, du=0.03)
    m0, p0 = solver.total_mass(), solver.total_momentum()
    solver.step(1000)
    assert abs(solver.total_mass() - m0) / m0 < 1e-6
    assert np.abs(solver.total_momentum() - p0).max() < 1e-6 * m0


def test_deterministic_bit_identical(production3d):
    runs = []
    for _ in range(2):
        random_state(production3d, seed=6)
        production3d.step(20)
        runs.append(production3d.populations())
    assert np.array_equal(runs[0], runs[1])


def test_force_adds_exactly_its_momentum(production3d):
    """Guo forcing: the stored populations gain sum(F) of momentum per step (what the IB relies on)."""
    solver = production3d
    random_state(solver, seed=7)
    force = np.zeros(solver.shape + (3,), np.float32)
    force[4:7, 2:5, 3:6] = (1e-4, -2e-4, 5e-5)
    solver.force.from_numpy(force)
    p0 = solver.total_momentum()
    solver.step(2)
    solver.force.fill(0)
    assert np.allclose(solver.total_momentum() - p0, 2 * force.sum(axis=(0, 1, 2)), atol=2e-6)


def test_moment_readouts_and_unforced_moments():
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=0.05)
    random_state(solver, seed=8)
    solver.step(2)
    pre = solver.populations()  # post-collision, streamed by the next step
    streamed = np.stack([np.roll(pre[i], shift=tuple(D2Q9.c[i]), axis=(0, 1)) for i in range(9)])
    rho = streamed.sum(0)
    u = np.einsum("qd,q...->...d", D2Q9.c, streamed) / rho[..., None]
    force = np.zeros((16, 8, 2), np.float32)
    force[..., 0] = 1e-3
    solver.force.from_numpy(force)
    assert np.allclose(solver.density(), rho, atol=1e-6)
    assert np.allclose(solver.velocity(), u + 0.5 * force / rho[..., None], atol=1e-6)
    solver.rho.fill(-1.0)
    solver.compute_unforced_moments((3, 2), (11, 6))
    got = solver.rho.to_numpy()
    assert np.allclose(got[3:11, 2:6], rho[3:11, 2:6], atol=1e-6)
    assert np.all(got[:3] == -1) and np.all(got[11:] == -1) and np.all(got[:, 6:] == -1)
    assert np.allclose(solver.vel.to_numpy()[3:11, 2:6], u[3:11, 2:6], atol=1e-6)
    w = solver.vorticity()
    assert w.shape == (16, 8) and np.isfinite(w).all()


def _single_population(solver, cell, direction, amount=1e-3):
    """Rest state plus `amount` in one population of one cell."""
    lat = solver.lattice
    f = np.broadcast_to(lat.w.reshape((-1,) + (1,) * solver.dim), (lat.q,) + solver.shape).copy()
    f[(direction,) + cell] += amount
    solver.set_populations(f)


@pytest.mark.parametrize("lanes", [8, 1])
@pytest.mark.parametrize("face,kind", [("y-", "bounce_back"), ("x+", "bounce_back"),
                                       ("y-", "free_slip"), ("x+", "free_slip")])
def test_wall_rules_send_population_back(face, kind, lanes):
    """A population leaving through a wall comes back in the same step: bounce-back reverses it in the
    same cell, free slip mirrors its normal component (it lands one cell along the wall)."""
    faces = {n: Face(kind) for n in (face[0] + "-", face[0] + "+")}
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=1e3, collision="bgk", smagorinsky=None,
                       boundaries=Boundaries(faces=faces), lanes=lanes)
    lat = solver.lattice
    axis = "xy".index(face[0])
    sign = -1 if face[1] == "-" else 1
    c = np.zeros(2, int)
    c[axis], c[1 - axis] = sign, 1  # diagonal towards the wall, +1 along it
    i = int(np.flatnonzero((lat.c == c).all(axis=1))[0])
    cell = [5, 4]
    cell[axis] = 0 if sign < 0 else solver.shape[axis] - 1
    _single_population(solver, tuple(cell), i)
    solver.step(1)
    f = solver.populations() - lat.w.reshape(-1, 1, 1)
    if kind == "bounce_back":
        j, dest = int(lat.opposite[i]), tuple(cell)
    else:
        j = int(lat.mirror(axis)[i])
        dest = list(cell)
        dest[1 - axis] += 1
        dest = tuple(dest)
    # the arriving population relaxes with omega = 1/tau ~ 3e-4; 99 % of it is where the rule says
    assert f[(j,) + dest] == pytest.approx(1e-3, rel=0.01)
    assert abs(f.sum() - 1e-3) < 1e-8  # the wall conserves mass


def test_lanes_do_not_change_results_with_all_boundary_kinds():
    """Lane layout (8 cells per vector, x-face rules on the edge lanes) = one cell per vector."""
    bnd = Boundaries(faces={"x-": Face("velocity_inlet", velocity=(0.03, 0.0)), "x+": Face("outflow"),
                            "y-": Face("bounce_back"), "y+": Face("free_slip", sponge=3)})
    out = []
    for lanes in (8, 1):
        solver = LBMSolver((32, 12), lattice="D2Q9", nu=0.02, boundaries=bnd, lanes=lanes)
        random_state(solver, seed=9)
        solver.step(30)
        out.append(solver.populations())
    assert np.abs(out[0] - out[1]).max() < 1e-6


def test_uniform_flow_stays_uniform_along_free_slip_walls():
    bnd = Boundaries(faces={"y-": Face("free_slip"), "y+": Face("free_slip"),
                            "z-": Face("free_slip"), "z+": Face("free_slip")})
    solver = LBMSolver((16, 6, 6), lattice="D3Q19", nu=0.01, boundaries=bnd)
    vel = np.zeros((16, 6, 6, 3))
    vel[..., 0] = 0.05
    solver.initialize(1.0, vel)
    solver.step(200)
    assert np.abs(solver.velocity() - vel).max() < 1e-6
    assert np.abs(solver.density() - 1).max() < 1e-6


def test_sponge_absorbs_a_pulse():
    """A density pulse leaves a far-field box with sponge layers; in a periodic box it keeps ringing."""
    x, y = np.meshgrid(np.arange(48), np.arange(48), indexing="ij")
    pulse = 1 + 0.01 * np.exp(-((x - 24.0) ** 2 + (y - 24.0) ** 2) / 8.0)
    energies = {}
    for name, bnd in (("periodic", None), ("sponge", Boundaries.all("far_field", sponge=12, dim=2))):
        solver = LBMSolver((48, 48), lattice="D2Q9", nu=0.01, boundaries=bnd)
        solver.initialize(pulse)
        e0 = np.sum((solver.density() - 1) ** 2)
        solver.step(200)
        energies[name] = np.sum((solver.density() - 1) ** 2) / e0
    assert energies["sponge"] < 0.02
    assert energies["periodic"] > 5 * energies["sponge"]


def test_channel_inlet_outflow_conserves_flux():
    """Velocity inlet, pressure outlet, no-slip walls: steady flux through every section = inlet flux."""
    u_in = 0.04
    bnd = Boundaries(faces={"x-": Face("velocity_inlet", velocity=(u_in, 0.0)), "x+": Face("outflow"),
                            "y-": Face("bounce_back"), "y+": Face("bounce_back")})
    solver = LBMSolver((48, 12), lattice="D2Q9", nu=0.1, collision="bgk", smagorinsky=None, boundaries=bnd)
    solver.step(4000)
    rho, u = solver.density(), solver.velocity()
    flux = (rho * u[..., 0]).sum(axis=1)
    assert np.allclose(flux, u_in * 12, rtol=0.01)
    assert abs(u[-8, :, 0].max() / u_in - 1.5) < 0.05  # developed (parabolic) profile


def test_divergence_error_names_step_cell_and_velocity():
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=0.05, check_every=10)
    f = solver.populations()
    f[:, 9, 3] = np.nan
    solver.set_populations(f)
    with pytest.raises(LBMDivergenceError, match=r"step 10: non-finite.* at cell \(\d+, \d+\); largest finite \|u\|"):
        solver.step(25)
    assert solver.steps == 10
    runaway = LBMSolver((16, 8), lattice="D2Q9", nu=0.05, check_every=1, max_velocity=0.3)
    vel = np.zeros((16, 8, 2))
    vel[12, 5] = (0.4, 0.0)
    runaway.initialize(1.0, vel)
    with pytest.raises(LBMDivergenceError, match=r"step 1: runaway velocity.* at cell \(1[23], 5\); largest finite \|u\| = 0\.[23]"):
        runaway.step(1)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="nu must be > 0"):
        LBMSolver((8, 8), lattice="D2Q9", nu=0.0)
    with pytest.raises(ValueError, match="periodic"):
        LBMSolver((8, 8), lattice="D2Q9", boundaries=Boundaries(faces={"x-": Face("bounce_back")}))
    with pytest.raises(ValueError, match="unknown collision"):
        LBMSolver((8, 8), lattice="D2Q9", collision="mrt")
    with pytest.raises(ValueError, match="shape"):
        LBMSolver((8, 8), lattice="D3Q19")
