"""The coupled LBM fish behind the env: spaces, checkers, policy transfer, determinism, window, errors.

Small grids (dx = 0.04 m) keep these fast; the physics at the real presets is in fidelity.lbm.cases.fish.
"""

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import training  # noqa: F401
from fidelity.lbm.physics import LBMFishPhysics, make_config
from fidelity.lbm.solver import LBMDivergenceError
from fidelity.lbm.window import Window

TINY = {"dx": 0.04, "window": (0.8, 0.8), "sponge": 0.08}


@pytest.fixture(scope="module")
def tiny2d():
    p = LBMFishPhysics(lattice="D2Q9", **TINY)
    yield p
    p.close()


def test_spaces_match_the_mujoco_env():
    lbm = gymnasium.make("FishFastStart-v0", sim="lbm", lattice="D2Q9", **TINY)
    mj = gymnasium.make("FishFastStart-v0", sim="mujoco")
    for a, b in ((lbm.observation_space, mj.observation_space), (lbm.action_space, mj.action_space)):
        assert a.shape == b.shape and a.dtype == b.dtype
        assert np.array_equal(a.low, b.low) and np.array_equal(a.high, b.high)


@pytest.mark.parametrize("lattice, grid", [
    ("D2Q9", TINY),
    # 3-D at dx 0.02: at 0.04 the tank's 12 cells of depth leave the sharp skin's box no free cell
    pytest.param("D3Q19", {**TINY, "dx": 0.02}, marks=pytest.mark.slow)])  # 65 s cold
def test_env_checkers_pass(lattice, grid):
    env = gymnasium.make("FishFastStart-v0", sim="lbm", lattice=lattice, render_mode="rgb_array",
                         render_size=(64, 48), **grid)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


def test_policy_saved_on_mujoco_runs_in_lbm(tmp_path):
    from stable_baselines3 import SAC

    from models.controller import load_sac

    mj = gymnasium.make("FishFastStart-v0", sim="mujoco")
    SAC("MlpPolicy", mj, buffer_size=10, learning_starts=0, seed=0, device="cpu",
        policy_kwargs={"net_arch": [8]}).save(tmp_path / "model.zip")
    # the "cpu" resolution (dx = 0.02 m) in 2-D and a small window: a whole episode of an untrained policy
    lbm = gymnasium.make("FishFastStart-v0", sim="lbm", lattice="D2Q9", window=(0.8, 0.8), sponge=0.08)
    SAC.load(tmp_path / "model.zip", env=lbm, device="cpu")  # SB3's own space check
    policy = load_sac(tmp_path / "model.zip", lbm)
    obs, _ = lbm.reset(seed=0, options={"escape_direction": math.radians(60)})
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):  # the whole 1 s episode
        obs, _, terminated, truncated, _ = lbm.step(policy.predict(obs)[0])
        steps += 1
        assert np.all(np.isfinite(obs))
    assert steps == 50  # the task ends the episode at T_max = 1 s


def _trajectory(p, n=15):
    p.reset(heading=0.3)
    out = []
    for k in range(n):
        s = p.step(np.full(5, math.radians(60) * (1 if k < 8 else -1)))
        out.append(np.concatenate([s.com_pos, s.com_vel, [s.heading], s.joint_pos]))
    return np.array(out)


def test_same_actions_give_bit_identical_trajectories(tiny2d):
    first, second = _trajectory(tiny2d), _trajectory(tiny2d)
    assert np.array_equal(first, second)
    other = LBMFishPhysics(lattice="D2Q9", **TINY)
    assert np.array_equal(first, _trajectory(other))


def test_fluid_turns_the_fish_and_takes_momentum(tiny2d):
    traj = _trajectory(tiny2d)
    assert abs(traj[-1, 4] - 0.3) > math.radians(10)  # heading changed
    assert np.linalg.norm(tiny2d.fluid_momentum()) > 0
    assert np.any(tiny2d.fluid_wrench != 0)


def test_window_follows_the_fish_by_whole_cells():
    p = LBMFishPhysics(lattice="D2Q9", control_dt=0.004, **TINY)
    p.reset()
    start = p.window.origin.copy()
    for _ in range(60):
        p.data.qvel[:3] = (0.5, 0.0, 0.0)  # towed along +x at 0.5 m/s for 0.24 s: 3 cells
        p.step(np.zeros(5))
    com = p.state().com_pos
    moved = p.window.origin - start
    assert moved[0] >= 2 and abs(moved[1]) <= 1  # y: the CoM starts on a cell boundary
    centre = (p.window.origin + (np.asarray(p.solver.shape[:2]) - 1) / 2) * p.units.dx
    assert np.all(np.abs(com - centre) <= p.units.dx)  # drift < 1 cell + rounding


def test_window_geometry():
    w = Window((16, 14, 12), 0.04, (3.6, 3.6, 0.48))
    w.centre_on((0.2, -0.1))
    cells = w.to_lattice(np.array([[0.2, -0.1, 0.0]]))
    assert np.allclose(cells[0, :2], (np.array([16, 14]) - 1) / 2, atol=0.5) and cells[0, 2] == 5.5
    assert w.follow((0.2 + 0.5 * 0.04, -0.1), threshold=1).tolist() == [0, 0, 0]
    assert w.follow((0.2 + 2.0 * 0.04, -0.1), threshold=1).tolist() == [2, 0, 0]
    w.centre_on((10.0, 10.0))  # clamped inside the tank
    x0, x1, y0, y1 = w.extent()
    assert x1 <= 1.8 + 1e-9 and y1 <= 1.8 + 1e-9
    with pytest.raises(ValueError, match="does not fit"):
        Window((200, 10), 0.04, (3.6, 3.6))


def test_bad_options_are_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match="unknown LBM option"):
        make_config("cpu", fluid_model="inertia")
    with pytest.raises(ValueError, match="unknown resolution"):
        make_config("ultra")
    with pytest.raises(ValueError, match="unknown lattice"):
        make_config("cpu", lattice="D3Q27")
    assert make_config("fine").dx == 0.01 and make_config("gpu").arch == "auto"
    assert make_config("refined2").near_body_dx == pytest.approx(0.005)
    with pytest.raises(ValueError, match="levels must be >= 1 and patch_margin >= 4"):
        make_config("cpu", levels=0)
    with pytest.raises(ValueError, match="overlaps the window's sponge"):
        LBMFishPhysics(lattice="D2Q9", levels=2, **TINY)  # a 0.8 m window cannot hold the refined box


def test_lattice_speed_default_shrinks_with_the_2d_spacing(tiny2d):
    """3-D: 0.2 cells/step on every preset; 2-D: 0.2 down to 0.01 m, then 0.2 sqrt(spacing / 0.01 m) (the
    fin's edge flow); an explicit max_lattice_speed wins and the substeps follow it."""
    assert [make_config(r).lattice_speed for r in ("cpu", "refined", "refined3")] == [0.2] * 3
    d2 = [make_config(r, lattice="D2Q9").lattice_speed for r in ("cpu", "refined", "refined2", "refined3")]
    assert d2 == pytest.approx([0.2, 0.2, 0.2 / math.sqrt(2), 0.1])
    assert make_config("refined3", lattice="D2Q9", max_lattice_speed=0.3).lattice_speed == 0.3
    with pytest.raises(ValueError, match="max_lattice_speed in"):
        make_config("cpu", max_lattice_speed=0.5)
    # 2 m/s over a 0.004 s physics step at dx = 0.04 m: 0.2 cells, one substep at 0.2 and two at 0.1
    assert tiny2d.substeps == 1
    slower = LBMFishPhysics(lattice="D2Q9", max_lattice_speed=0.1, **TINY)
    assert slower.substeps == 2
    slower.close()


def test_divergence_names_time_step_and_velocity():
    p = LBMFishPhysics(lattice="D2Q9", check_every=1, **TINY)
    p.reset()
    p.solver.max_velocity = 1e-4  # any motion now counts as runaway
    with pytest.raises(LBMDivergenceError, match=r"t = .* s \(physics step .*largest finite \|u\|"):
        for _ in range(5):
            p.step(np.full(5, 1.0))


def test_window_too_small_for_the_fish_is_a_clear_error():
    p = LBMFishPhysics(lattice="D2Q9", follow=False, **TINY)
    p.reset()
    p.data.qpos[0] = 0.3  # the fish jumps towards the x+ face of a window that stays put
    with pytest.raises(RuntimeError, match="window's edge"):
        p.step(np.zeros(5))


def test_field_images(tiny2d):
    tiny2d.reset()
    tiny2d.step(np.full(5, 1.0))
    for camera in ("vorticity", "speed", "top"):
        frame = tiny2d.render(80, 60, camera=camera)
        assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    assert tiny2d.field("vorticity").shape == tiny2d.solver.shape
    with pytest.raises(ValueError, match="unknown field"):
        tiny2d.field("pressure")


REFINED = {"dx": 0.04, "window": (1.28, 1.28), "sponge": 0.08, "levels": 2}


def test_refined_fluid_keeps_the_env_contract():
    """Two levels (near-body cells 0.02 m): the same spaces, a bit-identical rerun after reset on the CPU,
    the body boundary on the finest level, a window move, and the rendered field at the finest cells."""
    env = gymnasium.make("FishFastStart-v0", sim="lbm", lattice="D2Q9", **REFINED)
    mj = gymnasium.make("FishFastStart-v0", sim="mujoco")
    assert env.observation_space == mj.observation_space and env.action_space == mj.action_space
    physics = env.unwrapped.physics
    assert len(physics.fluid.levels) == 2 and physics.sharp.solver is physics.fluid.finest
    assert physics.near_units.dx == pytest.approx(0.02) and physics.config.near_body_dx == pytest.approx(0.02)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=3, options={"heading": 0.3, "escape_direction": 1.0})
        out = [obs]
        for k in range(6):
            obs, *_ = env.step(np.full(5, 1.0 if k < 3 else -1.0, np.float32))
            out.append(obs)
        physics.fluid.shift((1, 0))
        obs, *_ = env.step(np.zeros(5, np.float32))
        runs.append(np.array(out + [obs]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.isfinite(runs[0]).all() and np.abs(runs[0][-1, 10:15]).max() > 0.1  # the joints moved
    assert np.abs(physics.fluid_wrench).max() > 0  # the fluid pushes back
    field = physics.field("vorticity")
    assert field.shape == (2 * physics.solver.shape[0], 2 * physics.solver.shape[1])
    assert np.isfinite(field).all() and np.abs(field).max() > 0
    env.close()
