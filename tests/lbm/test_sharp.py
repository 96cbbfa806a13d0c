"""The sharp (link-wise) body boundary: its quick validation cases, determinism, mass, and bad input."""

import numpy as np
import pytest

from fidelity.lbm import runtime
from fidelity.lbm import shapes as sh
from fidelity.lbm.boundary import Boundaries
from fidelity.lbm.cases import load_all
from fidelity.lbm.cases.sharp import channel
from fidelity.lbm.sharp import SharpBoundary, SharpBoundaryError
from fidelity.lbm.solver import LBMSolver

runtime.init("cpu")
CASES = load_all()


@pytest.mark.parametrize("name", ["sharp_channel", "sharp_cylinder",
                                  pytest.param("sharp_towed", marks=pytest.mark.slow)])
def test_quick_case_passes(name, tmp_path):
    rows = CASES[name](quick=True, out=tmp_path)
    assert rows
    for r in rows:
        assert r["passed"], f"{r['quantity']}: measured {r['measured']:.6g}, reference {r['reference']:.6g}"


def moving_cylinder(steps: int = 300, speed: float = 0.05):
    """A cylinder of radius 4.3 cells crossing a closed periodic 64 x 32 box at `speed` cells per step;
    returns the impulse history (steps, 2) and the fluid's mean density (its mass, the total less the solid
    nodes', over its cells) per step."""
    solver = LBMSolver((64, 32), lattice="D2Q9", nu=0.02, smagorinsky=None)
    solver.force_box = None
    body = SharpBoundary(solver, 1)
    x0, y0 = 20.0, 15.5
    body.initialize(sh.sphere((x0, y0), 4.3)[None])
    impulse, mass = [], []
    for n in range(steps):
        x = x0 + speed * (n + 0.5)
        body.apply(sh.sphere((x, y0), 4.3, velocity=(speed, 0.0))[None], np.array([[x, y0]]))
        solver.step()
        impulse.append(body.take_impulse()[0, :2])
        solid_mass, _ = body.solid_mass_momentum()
        mass.append((solver.total_mass() - solid_mass) / (64 * 32 - body.counts[1]))
    return np.array(impulse), np.array(mass)


def test_moving_body_is_deterministic_and_keeps_the_fluid_mass():
    first, mass = moving_cylinder()
    second, _ = moving_cylinder()
    assert np.array_equal(first, second)  # fixed-point sums: no order dependence
    drift = np.abs(mass / mass[0] - 1).max()
    assert drift <= 1e-3, f"fluid density drift {drift:.2e} while the body crossed 15 cells"
    assert first[-50:, 0].mean() < 0  # the fluid drags the body back


def test_body_at_a_grid_face_is_refused_but_wraps_on_periodic_axes():
    periodic = SharpBoundary(LBMSolver((32, 32), lattice="D2Q9", nu=0.02, smagorinsky=None), 1)
    periodic.initialize(sh.sphere((16.0, 1.0), 4.0)[None])  # wraps across y = 0
    walls = Boundaries(faces={"y-": "bounce_back", "y+": "bounce_back"})
    solver = LBMSolver((32, 32), lattice="D2Q9", nu=0.02, smagorinsky=None, boundaries=walls)
    walled = SharpBoundary(solver, 1)
    with pytest.raises(SharpBoundaryError, match="reach the grid's faces"):
        walled.initialize(sh.sphere((16.0, 2.0), 4.0)[None])


def test_unknown_body_option_is_refused():
    from fidelity.lbm.physics import make_config

    with pytest.raises(ValueError, match="unknown body boundary 'solid'"):
        make_config("cpu", body="solid")


def test_fish_with_the_sharp_body_swims_in_2d():
    from fidelity.lbm.physics import LBMFishPhysics

    fish = LBMFishPhysics("cpu", lattice="D2Q9", body="sharp")
    fish.reset(seed=0)
    start = fish.state()
    for _ in range(10):  # 0.2 s of a C-start bend
        state = fish.step(np.full(5, np.radians(60.0)))
    band, solid, _ = fish.sharp.counts
    assert band > 50 and solid > 10  # the fish's section at dx = 0.02 m: 3.5 cells wide
    assert np.isfinite(fish.fluid_wrench).all() and np.abs(fish.fluid_wrench[:, :2]).max() > 0.01
    assert abs(state.heading - start.heading) > np.radians(5)  # the bend turns the head
    assert fish.interior_momentum() == pytest.approx(np.zeros(3))  # no fluid inside a sharp skin


def test_two_coupling_intervals_bend_the_fish_alike_with_less_momentum_in_transit():
    """The body moves after each half of the physics step's LBM steps: the same bend (the coupling's
    error is small at 0.2 s), and the added-mass compensation, lagging one interval, holds back less
    momentum (M_a dv over one interval; measured mean over 10 control steps: 0.59 of one interval's)."""
    from fidelity.lbm.physics import LBMFishPhysics

    in_transit, turn = {}, {}
    for n in (1, 2):
        fish = LBMFishPhysics("cpu", lattice="D2Q9", body="sharp", coupling_intervals=n)
        fish.reset(seed=0)
        lag = []
        for _ in range(10):
            state = fish.step(np.full(5, np.radians(60.0)))
            lag.append(np.linalg.norm(fish.added_mass_in_transit()))
        in_transit[n], turn[n] = np.mean(lag), state.heading
        fish.close()
    assert turn[2] == pytest.approx(turn[1], rel=0.02) and abs(turn[1]) > np.radians(45)
    assert in_transit[2] < 0.8 * in_transit[1]


@pytest.mark.slow
def test_skin_books_every_change_of_the_fluids_momentum():
    """Closed box, 3-D, dx 0.01 m, the body moved every finest step: over each physics step the fluid's
    momentum change is minus the impulse the skin booked. A node both uncovered by the hull and swept past
    the fin (at their junction) was booked as if it had held fluid: 5.9e-4 kg m/s lost at t = 0.097 s."""
    from fidelity.lbm.cases import fish as cases

    fish = cases._physics("D3Q19", 0.01, nu=cases.NU, boundary="periodic", follow=False, window=(1.28, 1.28),
                          body="sharp", coupling_intervals=0)
    fish.reset()
    booked, take = np.zeros(3), fish.sharp.take_impulse

    def booking():
        out = take()
        booked[:] += out[:, :3].sum(axis=0) * fish._force_scale * fish.near_units.dt  # N s
        return out

    fish.sharp.take_impulse = booking
    before = fish.fluid_momentum()
    for k in range(30):
        booked[:] = 0.0
        fish.step(cases.c_start(k * cases.PHYSICS_DT))
        after = fish.fluid_momentum()
        assert np.abs(after - before + booked).max() < 2e-6, f"physics step {k}: {after - before + booked}"
        before = after


def test_coupling_intervals_must_divide_the_physics_step():
    from fidelity.lbm.physics import LBMFishPhysics, make_config

    with pytest.raises(ValueError, match="coupling_intervals must be >= 0"):
        make_config("cpu", coupling_intervals=-1)
    assert LBMFishPhysics("cpu", lattice="D2Q9", dx=0.04, coupling_intervals=0).coupling_intervals == 1
    with pytest.raises(ValueError, match=r"does not divide the 2 finest LBM steps.*one of \[1, 2\]"):
        LBMFishPhysics("cpu", lattice="D2Q9", body="sharp", coupling_intervals=4)


def test_disk_blocks_the_links_through_its_circle_only():
    import taichi as ti

    par = ti.field(ti.f32, (1, sh.NPP))
    par.from_numpy(sh.disk((0.0, 0.0, 0.0), 5.0)[None])  # normal +y, centred at the origin

    @ti.kernel
    def crossing(x: ti.f32, z: ti.f32) -> ti.f32:
        return sh.plate_crossing(par, 0, [x, -0.25, z], [x, 0.75, z])

    for x, z in [(0.0, 4.9), (4.9, 0.0), (3.4, 3.4), (-3.4, -3.4)]:  # radius <= 4.9
        assert crossing(x, z) == pytest.approx(0.25)
    for x, z in [(0.0, 5.1), (-5.1, 0.0), (3.6, 3.6)]:  # radius >= 5.09
        assert crossing(x, z) >= 1.0


def test_slip_wall_takes_no_tangential_stress():
    # sharp_channel's geometry with slip walls, the top one sliding along itself (a no-slip one drives
    # Couette flow): a body force accelerates the fluid as a plug, du/dt = F / rho, and the walls take no x
    # force (measured over the last 100 of 400 steps: 1e-9 per step against the drive's 1.3e-3; the first
    # two steps, before the wall's velocity filter has a history, take 1.3e-5 in all)
    steps, force, h = 400, 1e-5, 8
    _, u, exact, wall_force = channel(h, u_top=0.02, force=force, steps=steps, slip=True)
    assert u[np.isfinite(exact)] == pytest.approx(force * steps, rel=0.01)
    assert np.abs(wall_force).max() < 1e-5 * force * 16 * h


def test_slip_wall_needs_the_sharp_body():
    from fidelity.lbm.physics import make_config

    with pytest.raises(ValueError, match="wall='slip' needs the sharp body"):
        make_config("cpu", body="ib", wall="slip")
    with pytest.raises(ValueError, match="unknown wall 'rough'"):
        make_config("cpu", wall="rough")
    assert make_config("cpu").body_wall == "slip" and make_config("cpu", body="ib").body_wall == "no_slip"
    assert make_config("cpu", wall="no_slip").body_wall == "no_slip"
