"""LBMSolver: streaming/collision against a numpy reference, conservation, boundaries, the IB contract,
the divergence check and determinism (small grids; lattice units)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from fidelity.lbm import runtime, stepper
from fidelity.lbm.boundary import Boundaries, Face
from fidelity.lbm.lattice import D2Q9, D3Q19
from fidelity.lbm.solver import LBMDivergenceError, LBMSolver

runtime.init("cpu")


def reference_step(lat, f, tau, force, far_x=False):
    """One periodic pull-stream + BGK + Guo step in float64 numpy (unshifted populations); far_x: the x
    faces are far-field (populations entering through them are those of rest at density 1)."""
    axes = tuple(range(lat.dim))
    f = np.stack([np.roll(f[i], shift=tuple(lat.c[i]), axis=axes) for i in range(lat.q)])
    if far_x:
        for i in range(lat.q):
            if lat.c[i][0] != 0:
                f[i][0 if lat.c[i][0] > 0 else -1] = lat.w[i]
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


@pytest.mark.parametrize("lattice,shape,x_faces", [
    ("D2Q9", (16, 6), "periodic"), ("D3Q19", (16, 6, 5), "periodic"), ("D2Q9", (16, 6), "far_field"),
    pytest.param("D3Q19", (16, 6, 5), "far_field", marks=pytest.mark.slow),  # 46 s of compiling from cold
])
def test_periodic_bgk_with_force_matches_numpy_reference(lattice, shape, x_faces):
    """Also with far-field x faces: set by lane masks on the rows away from the y/z faces, cell by cell on
    the others."""
    lat = {"D2Q9": D2Q9, "D3Q19": D3Q19}[lattice]
    solver = LBMSolver(shape, lattice=lattice, nu=0.05, collision="bgk", smagorinsky=None,
                       boundaries=Boundaries(faces={"x-": x_faces, "x+": x_faces}))
    random_state(solver)
    force = (1e-3 * np.random.default_rng(3).standard_normal(shape + (lat.dim,))).astype(np.float32)
    solver.force.from_numpy(force)
    f = solver.populations()
    solver.step(3)
    for _ in range(3):
        f = reference_step(lat, f, solver.tau, force.astype(np.float64), far_x=x_faces == "far_field")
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
    solver.step(2)  # default force_box: the whole domain
    solver.force_box = ((3, 1, 2), (8, 6, 7))  # a box around the forced cells: same result, rows skipped
    solver.step(1)
    solver.force_box = ((0, 0, 0), (16, 5, 8))  # cuts the forced region: only the part inside counts
    solver.step(1)
    inside = force[:, :5].sum(axis=(0, 1, 2))
    assert np.allclose(solver.total_momentum() - p0, 3 * force.sum(axis=(0, 1, 2)) + inside, atol=2e-6)
    solver.force_box = (0, 0, 0), solver.shape
    solver.force.fill(0)


def test_recursive_regularization_conserves_and_forces():
    """The recursive-regularized operator (third-order terms) keeps mass and takes sum(F) per step."""
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=1e-4, collision="recursive", smagorinsky=0.1)
    random_state(solver, seed=10, du=0.05)
    force = np.zeros((16, 8, 2), np.float32)
    force[5:9, 2:6] = (2e-4, -1e-4)
    solver.force.from_numpy(force)
    m0, p0 = solver.total_mass(), solver.total_momentum()
    solver.step(50)
    assert abs(solver.total_mass() - m0) / m0 < 1e-6
    assert np.allclose(solver.total_momentum() - p0, 50 * force.sum(axis=(0, 1)), atol=1e-5)


def test_velocity_readout_is_the_guo_velocity_of_the_last_step():
    """Uniform force on fluid at rest in a periodic box: after n steps u = (n - 1/2) F / rho exactly."""
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=0.05)
    force = np.zeros((16, 8, 2), np.float32)
    force[..., 0], force[..., 1] = 1e-4, -2e-5
    solver.force.from_numpy(force)
    solver.step(10)
    assert np.allclose(solver.density(), 1.0, atol=1e-6)
    assert np.allclose(solver.velocity(), 9.5 * force, atol=1e-7)
    assert np.allclose(solver.last_force(), force)
    assert solver.vorticity().shape == (16, 8) and np.abs(solver.vorticity()).max() < 1e-6


def test_unforced_moments_are_those_of_the_streamed_populations():
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=0.05)
    random_state(solver, seed=8)
    solver.step(2)
    pre = solver.populations()  # post-collision, streamed by the next step
    streamed = np.stack([np.roll(pre[i], shift=tuple(D2Q9.c[i]), axis=(0, 1)) for i in range(9)])
    rho = streamed.sum(0)
    u = np.einsum("qd,q...->...d", D2Q9.c, streamed) / rho[..., None]
    solver.force.fill(1e-3)  # must not enter
    solver.rho.fill(-1.0)
    solver.compute_unforced_moments((3, 2), (11, 6))
    got = solver.rho.to_numpy()
    assert np.allclose(got[3:11, 2:6], rho[3:11, 2:6], atol=1e-6)
    assert np.all(got[:3] == -1) and np.all(got[11:] == -1) and np.all(got[:, 6:] == -1)
    assert np.allclose(solver.vel.to_numpy()[3:11, 2:6], u[3:11, 2:6], atol=1e-6)


@pytest.mark.parametrize("x_kind,y_kind", [("bounce_back", "free_slip"), ("free_slip", "bounce_back")])
def test_wall_rules_send_populations_back(x_kind, y_kind):
    """A population leaving through a wall comes back in the same step: bounce-back reverses it in the
    same cell, free slip mirrors its normal component (it lands one cell along the wall). One diagonal
    population per face (x faces: point mode on the edge lanes; y faces: whole lane vectors)."""
    kinds = {"x": x_kind, "y": y_kind}
    faces = {f"{a}{s}": Face(kinds[a]) for a in "xy" for s in "-+"}
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=1e3, collision="bgk", smagorinsky=None,
                       boundaries=Boundaries(faces=faces))
    lat = solver.lattice
    shots = []  # (direction, cell, expected direction, expected cell)
    for face in ("x-", "x+", "y-", "y+"):
        axis, sign = "xy".index(face[0]), (-1 if face[1] == "-" else 1)
        c = np.zeros(2, int)
        c[axis], c[1 - axis] = sign, 1  # diagonal towards the wall, +1 along it
        i = int(np.flatnonzero((lat.c == c).all(axis=1))[0])
        cell = [5, 3]
        cell[axis] = 0 if sign < 0 else solver.shape[axis] - 1
        if kinds[face[0]] == "bounce_back":
            shots.append((i, tuple(cell), int(lat.opposite[i]), tuple(cell)))
        else:
            dest = list(cell)
            dest[1 - axis] += 1
            shots.append((i, tuple(cell), int(lat.mirror(axis)[i]), tuple(dest)))
    f = np.broadcast_to(lat.w.reshape(-1, 1, 1), (lat.q, 16, 8)).copy()
    for i, cell, _, _ in shots:
        f[(i,) + cell] += 1e-3
    solver.set_populations(f)
    solver.step(1)
    g = solver.populations() - lat.w.reshape(-1, 1, 1)
    for _, _, j, dest in shots:
        # the arriving population relaxes with omega = 1/tau ~ 3e-4; 99 % of it is where the rule says
        assert g[(j,) + dest] == pytest.approx(1e-3, rel=0.01)
    assert abs(g.sum() - 4e-3) < 1e-8  # the walls conserve mass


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


INPLACE_CASES = {
    # x far field with sponges (x faces in point mode, pushes wrapping through them), a moving wall and a
    # free-slip face with a sponge on y: corners where a wall outranks the far field
    "2d": ((16, 8), "D2Q9", {"x-": Face("far_field", sponge=2), "x+": Face("far_field", sponge=2),
                             "y-": Face("bounce_back", velocity=(0.02, 0.01)),
                             "y+": Face("free_slip", sponge=2)}, (-1, 1)),
    # walls and free slip on y and z (edges where both reflect or a wall outranks free slip), far-field x
    # (moving walls: the 2-D case)
    "3d": ((16, 6, 5), "D3Q19", {"x-": "far_field", "x+": "far_field", "y-": "bounce_back", "y+": "free_slip",
                                 "z-": "free_slip", "z+": "bounce_back"}, (1, 1, -1)),
}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c == "3d" else c
                                  for c in sorted(INPLACE_CASES)])
def test_inplace_streaming_matches_two_lattice(case, monkeypatch):
    """The in-place (AA) scheme gives the two-lattice sweep's flow to fp32 round-off in both of its storage
    phases: populations (hence density, velocity, momentum), the IB's unforced moments, and a window shift
    taken in either phase (populations pushed out through the walls wait in the ghost layer). In 3-D the
    in-place solver runs the serial-lines loop of large grids, the reference the flat loop."""
    shape, lattice, faces, offset = INPLACE_CASES[case]
    runs = {}
    for streaming in ("inplace", "two_lattice"):
        monkeypatch.setattr(stepper, "SERIAL_MIN_LINES", 0 if streaming == "inplace" else 10**9)
        solver = LBMSolver(shape, lattice=lattice, nu=0.02, collision="bgk", smagorinsky=None,
                           boundaries=Boundaries(faces=faces), streaming=streaming)
        assert solver.inplace == (streaming == "inplace")
        assert solver._stepper.serial == (streaming == "inplace" and len(shape) == 3)
        random_state(solver, seed=11)
        force = np.zeros(shape + (len(shape),), np.float32)
        force[(slice(4, 9),) + (slice(1, 4),) * (len(shape) - 1)] = 1e-3
        solver.force.from_numpy(force)
        out = []
        for n, move in ((1, True), (1, True), (2, False), (3, False)):  # then streamed, swapped, ...
            solver.step(n)
            if move:
                solver.shift(offset)
            solver.compute_unforced_moments((0,) * len(shape), shape)
            out += [solver.populations(), solver.rho.to_numpy()[tuple(slice(0, k) for k in shape)].copy(),
                    solver.total_momentum()]
        runs[streaming] = out
    for got, want in zip(runs["inplace"], runs["two_lattice"], strict=True):
        assert np.abs(got - want).max() < 3e-7


def test_streaming_option_is_checked():
    outflow = Boundaries(faces={"x-": Face("velocity_inlet", velocity=(0.03, 0.0)), "x+": Face("outflow")})
    with pytest.raises(ValueError, match="needs periodic or far-field x faces and no outflow"):
        LBMSolver((16, 8), lattice="D2Q9", boundaries=outflow, streaming="inplace")
    assert not LBMSolver((16, 8), lattice="D2Q9", boundaries=outflow).inplace  # auto: two lattices
    with pytest.raises(ValueError, match="unknown streaming"):
        LBMSolver((16, 8), lattice="D2Q9", streaming="aa")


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


def test_uniform_stream_passes_far_field_faces_and_sponges_unchanged():
    """The ambient stream itself is a fixed point of far-field faces + sponge layers (x faces in point
    mode, y faces on lane vectors)."""
    bnd = Boundaries.all("far_field", sponge=4, dim=2, ambient_u=(0.05, -0.02))
    solver = LBMSolver((32, 16), lattice="D2Q9", nu=0.01, boundaries=bnd)
    vel = np.broadcast_to(np.array([0.05, -0.02]), (32, 16, 2))
    solver.initialize(1.0, vel)
    solver.step(100)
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
    message = r"step 10: non-finite.* at cell \(\d+, \d+\); largest finite \|u\|"
    with pytest.raises(LBMDivergenceError, match=message):
        solver.step(25)
    assert solver.steps == 10
    runaway = LBMSolver((16, 8), lattice="D2Q9", nu=0.05, check_every=1, max_velocity=0.3)
    vel = np.zeros((16, 8, 2))
    vel[10:14, 3:7] = (0.35, 0.0)
    vel[12, 5] = (0.4, 0.0)
    runaway.initialize(1.0, vel)
    message = r"step 1: runaway velocity.* at cell \(1[0-3], [3-6]\); largest finite \|u\| = 0\.3"
    with pytest.raises(LBMDivergenceError, match=message):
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


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="thread pinning is Linux-only and needs two or more CPUs")
def test_taichi_threads_are_pinned_to_distinct_cpus():
    """runtime.init pins Taichi's threads round-robin (unpinned, both workers of a 2-core VM were seen
    sharing one CPU): the threads pinned to one CPU cover at least two distinct CPUs."""
    single = set()
    for tid in os.listdir("/proc/self/task"):
        cpus = os.sched_getaffinity(int(tid))
        if len(cpus) == 1:
            single |= cpus
    assert len(single) >= 2


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="CPU affinity is Linux-only, and one CPU is the machine's own default")
def test_taichi_starts_one_thread_per_cpu_the_process_may_use():
    """Under a one-CPU affinity (`taskset -c 0`: the fine-tunes' one-core runs) runtime.init starts one Taichi
    thread, not Taichi's default of one per core of the machine."""
    cpu = min(os.sched_getaffinity(0))
    code = (f"import os; os.sched_setaffinity(0, {{{cpu}}}); import taichi as ti; "
            "from fidelity.lbm import runtime; runtime.init('cpu'); "
            "print(ti.lang.impl.current_cfg().cpu_max_num_threads)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[-1] == "1"


def test_auto_arch_falls_back_to_the_cpu_without_crashing():
    """arch="auto" (the "gpu" preset) on a machine without a GPU backend runs on the CPU; Taichi's own
    ti.gpu list probes OpenGL, which segfaulted on this headless VM."""
    code = "from fidelity.lbm import runtime; print(runtime.init('auto'))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[-1] in ("x64", "arm64", "cuda", "vulkan", "metal")


def test_body_force_can_change_between_steps():
    # uniform force density F in a periodic box adds F to the momentum density each step (Guo), so the
    # velocity read after 10 steps with F = 1e-5 switched on after 5 at rest is that of 9.5 steps (the
    # readout is the last step's Guo velocity, half a step of force included)
    solver = LBMSolver((16, 8), lattice="D2Q9", nu=0.05, body_force=(0.0, 0.0))
    solver.step(5)
    solver.set_body_force((1e-5, 0.0))
    solver.step(10)
    u = solver.velocity()
    assert u[..., 0] == pytest.approx(9.5e-5, rel=1e-4) and np.abs(u[..., 1]).max() < 1e-12
    with pytest.raises(ValueError, match="needs 2 components"):
        solver.set_body_force((1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="built without a body force"):
        LBMSolver((16, 8), lattice="D2Q9", nu=0.05).set_body_force((1e-5, 0.0))
