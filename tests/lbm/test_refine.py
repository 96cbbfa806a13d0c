"""Grid refinement: the state transfer kernels, the interface on exact flows, the quick validation cases."""

import numpy as np
import pytest

from fidelity.lbm import boundary as bc
from fidelity.lbm import runtime
from fidelity.lbm.boxes import hollow_box
from fidelity.lbm.cases import load_all
from fidelity.lbm.layout import STREAMED, SWAPPED
from fidelity.lbm.refine import RefinedLBM, round_patch
from fidelity.lbm.solver import LBMSolver

runtime.init("cpu")
CASES = load_all()


def _solver(shape):
    """A solver with the test env's faces (far field + 2-cell sponge on x/y, free slip on z): shared
    kernels."""
    side = bc.Face("far_field", sponge=2)
    faces = {"x-": side, "x+": side, "y-": side, "y+": side}
    if len(shape) == 3:
        faces.update({"z-": "free_slip", "z+": "free_slip"})
    lattice = "D2Q9" if len(shape) == 2 else "D3Q19"
    solver = LBMSolver(shape, lattice=lattice, nu=1e-3, smagorinsky=0.1,
                       boundaries=bc.Boundaries(faces=faces, ambient_u=(0.0,) * len(shape)))
    solver.force_box = None
    return solver


@pytest.mark.parametrize("shape", [(16, 12), pytest.param((16, 12, 6), marks=pytest.mark.slow)],
                         ids=["2d", "3d"])
def test_state_read_and_write_make_one_step(shape):
    """read_state + write_state on every cell is one regularized step (no force), in either in-place
    phase and on the faces (the ghosts beyond the free-slip z faces included); a hollow box leaves its
    inside untouched."""
    rng = np.random.default_rng(1)
    dim = len(shape)
    vel, rho = 0.05 * rng.standard_normal(shape + (dim,)), 1 + 0.01 * rng.standard_normal(shape)
    stepped, transferred = _solver(shape), _solver(shape)
    for s in (stepped, transferred):
        s.initialize(rho, vel)
    box = hollow_box((0,) * dim, shape)
    inner_lo, inner_hi = (2,) * dim, tuple(n - 2 for n in shape)
    hollow = hollow_box((1,) * dim, tuple(n - 1 for n in shape), inner_lo, inner_hi)
    inside = (slice(None),) + tuple(slice(a + 1, b - 1) for a, b in zip(inner_lo, inner_hi, strict=True))
    for phase in (SWAPPED, STREAMED):
        assert transferred._phase == phase
        stepped.step()
        transferred.read_state(box, 1)
        transferred.write_state(box, 1)
        np.testing.assert_allclose(transferred.populations(), stepped.populations(), atol=3e-7)
        # the y and z faces in lane mode (a refined level's ring) = node by node; the last x layer is kept
        # (its state is NaN here: any write there would show)
        before = transferred.populations()
        transferred.read_state(box, 1)
        state = transferred.state.to_numpy()
        state[1, shape[0] - 1] = np.nan
        transferred.state.from_numpy(state)
        transferred.write_state_faces(shape[0] - 1, 1)
        lanes = transferred.populations()
        transferred.set_populations(before)
        faces = hollow_box((0,) * dim, (shape[0] - 1,) + shape[1:], (0,) + (1,) * (dim - 1),
                              (shape[0] - 1,) + tuple(n - 1 for n in shape[1:]))
        transferred.write_state(faces, 1)
        np.testing.assert_allclose(lanes, transferred.populations(), atol=1e-7)
        assert np.abs(lanes - before).max() > 1e-6
        transferred.set_populations(before)
        transferred.step()  # both advance to the other phase
        stepped.step()
        before = transferred.populations()
        transferred.read_state(hollow, 0)
        transferred.write_state(hollow, 0)
        after = transferred.populations()
        np.testing.assert_array_equal(after[inside], before[inside])
        assert np.abs(after - before).max() > 1e-6  # the shell did change
        transferred.set_populations(stepped.populations())  # in phase SWAPPED again
        for s in (stepped, transferred):
            s.step(1 if phase == SWAPPED else 2)


def test_uniform_flow_passes_the_interface_unchanged():
    """Set on the parent only and prolonged into the patch, a uniform stream stays uniform on every node."""
    refined = RefinedLBM((32, 24), lattice="D2Q9", nu=0.02, smagorinsky=0.1, patches=[((8, 6), (23, 17))])
    u = np.array([0.05, -0.03])
    refined.root.initialize(1.0, np.broadcast_to(u, refined.root.shape + (2,)))
    refined.prolong_all(1)  # the patch starts from its parent's flow
    refined.sync()
    refined.step(12)
    for k, level in enumerate(refined.levels):
        owned = refined.weights(k) > 0
        np.testing.assert_allclose(level.solver.velocity()[owned], np.broadcast_to(u, (owned.sum(), 2)),
                                   atol=2e-7)
    assert refined.finest.steps == 24 and refined.steps == 12


def test_no_level_reads_its_force_field_until_told_where():
    """Every level starts with force_box None (refine.py: a sweep that reads the field costs ~1.5x): a
    force left on the root changes nothing; once the root's force_box names the forced cells, it pushes
    the fluid the way it pushes a plain solver's."""
    def run(box):
        refined = RefinedLBM((32, 24), lattice="D2Q9", nu=0.02, smagorinsky=0.1,
                             patches=[((8, 6), (23, 17))])
        assert all(level.solver.force_box is None for level in refined.levels)
        refined.initialize()
        force = np.zeros(refined.root.shape + (2,), np.float32)
        force[2:6, 2:5] = (1e-4, 0.0)  # away from the patch
        refined.root.force.from_numpy(force)
        if box is not None:
            refined.root.force_box = box
        refined.step(3)
        return refined.total_momentum()

    np.testing.assert_array_equal(run(None), np.zeros(2))
    pushed = run(((2, 2), (6, 5)))
    assert pushed[0] == pytest.approx(3 * 12 * 1e-4, rel=1e-3)  # 3 steps x 12 cells x the force
    assert abs(pushed[1]) < 1e-6  # fp32 round-off of the populations summed over the grid

def test_patches_are_checked_and_rounded():
    assert round_patch((4, 4), (11, 12)) == ((4, 4), (11, 12))  # x span 7 = 4 k + 3 stays
    assert round_patch((4, 4), (12, 12)) == ((4, 4), (15, 12))  # 8 -> 11
    with pytest.raises(ValueError, match="keep 2 cells from the parent's faces"):
        RefinedLBM((32, 24), lattice="D2Q9", patches=[((1, 6), (20, 17))])
    with pytest.raises(ValueError, match="corners need 2 components"):
        RefinedLBM((32, 24), lattice="D2Q9", patches=[((4, 6, 1), (20, 17, 3))])


@pytest.mark.parametrize("name", ["refine_tgv", "refine_pulse"])
def test_quick_refinement_case_passes(name, tmp_path):
    rows = CASES[name](quick=True, out=tmp_path)
    assert len(rows) == 2
    for r in rows:
        assert r["passed"], f"{r['quantity']}: measured {r['measured']:.6g}, reference {r['reference']:.6g}"
