"""Domain randomization of the MuJoCo fidelity: off by default, seeded, within its ranges, in the compiled
model, one control step of latency; the LBM refuses it."""

import gymnasium
import numpy as np
import pytest

import training  # noqa: F401
from fidelity import fluid_config
from fidelity.fluid_config import GROUPS, FluidConfig, RandomizeConfig
from fidelity.mujoco_fluid import MujocoFishPhysics

ACTIONS = np.sin(0.3 * np.arange(25)[:, None] + np.arange(5))  # joint targets (rad, clipped to +-60 deg)
NO_SPREAD = {"fluid": 0.0, "added_inertia": 0.0, "kp": 0.0, "kd": 0.0}


def run(physics, actions=ACTIONS):
    """Reset (no seed) and step `actions`: (n, 8) CoM position, heading and joint angles per step."""
    physics.reset(heading=0.3)
    return np.array([np.r_[s.com_pos, s.heading, s.joint_pos] for s in map(physics.step, actions)])


def model_arrays(physics) -> dict:
    m = physics.model
    return {"geom_fluid": m.geom_fluid.copy(), "body_mass": m.body_mass.copy(),
            "body_inertia": m.body_inertia.copy(), "gainprm": m.actuator_gainprm.copy(),
            "biasprm": m.actuator_biasprm.copy(), "forcerange": m.actuator_forcerange.copy(),
            "damping": m.dof_damping.copy(), "fluid": np.array([m.opt.density, m.opt.viscosity])}


def same_arrays(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("fluid_model", ["inertia", "ellipsoid"])
def test_off_by_default_is_identical_to_no_option(fluid_model):
    plain, off = MujocoFishPhysics(fluid_model=fluid_model), MujocoFishPhysics(fluid_model=fluid_model,
                                                                              randomize=False)
    assert same_arrays(model_arrays(plain), model_arrays(off))
    assert np.array_equal(run(plain), run(off))
    before = model_arrays(off)
    off.reset(seed=4)
    off.reset()
    assert same_arrays(before, model_arrays(off)) and not off.params.latency


def test_env_without_the_option_equals_randomize_false():
    def obs(env):
        seq = [env.reset(seed=2)[0]]
        for a in ACTIONS[:10] / np.radians(60):
            seq.append(env.step(np.clip(a, -1, 1).astype(np.float32))[0])
        return np.array(seq)

    assert np.array_equal(obs(gymnasium.make("FishFastStart-v0")),
                          obs(gymnasium.make("FishFastStart-v0", randomize=False)))


def episode_params(env) -> np.ndarray:
    p = env.unwrapped.physics.params
    return np.r_[p.fluidcoef.ravel(), p.added_inertia, p.fluid_scale, p.kp, p.kd, float(p.latency)]


def randomized_episodes(seed: int, fluid_model: str, n: int = 4):
    """Parameters and final observations of `n` episodes: a reset with `seed`, then unseeded ones."""
    env = gymnasium.make("FishFastStart-v0", fluid_model=fluid_model, randomize=True)
    env.action_space.seed(seed)
    params, finals = [], []
    for k in range(n):
        env.reset(seed=seed if k == 0 else None)
        params.append(episode_params(env))
        for _ in range(10):
            obs = env.step(env.action_space.sample())[0]
        finals.append(obs)
    return np.array(params), np.array(finals)


@pytest.mark.parametrize("fluid_model", ["inertia", "ellipsoid"])
def test_a_seeded_env_repeats_its_randomized_episodes(fluid_model):
    params, finals = randomized_episodes(7, fluid_model)
    again, finals_again = randomized_episodes(7, fluid_model)
    assert np.array_equal(params, again) and np.array_equal(finals, finals_again)
    assert not np.allclose(params[0], params[1])  # unseeded resets keep drawing
    assert not np.allclose(params, randomized_episodes(8, fluid_model)[0])


def test_an_episode_depends_on_its_draw_only():
    """Each reset writes every parameter from the nominal model: the earlier draws leave nothing behind."""
    rnd = MujocoFishPhysics(fluid_model="ellipsoid", randomize=True)
    rnd.reset(seed=3)
    rnd.reset()
    traj = run(rnd)
    fresh = MujocoFishPhysics(fluid_model="ellipsoid")
    fresh.set_params(rnd.params)
    assert same_arrays(model_arrays(rnd), model_arrays(fresh))
    assert np.array_equal(traj, run(fresh))


@pytest.mark.parametrize("fluid_model", ["inertia", "ellipsoid"])
def test_parameters_vary_in_the_compiled_model_within_the_ranges(fluid_model):
    r = RandomizeConfig()
    nominal = MujocoFishPhysics(fluid_model=fluid_model)
    base = model_arrays(nominal)
    physics = MujocoFishPhysics(fluid_model=fluid_model, randomize=True)
    physics.reset(seed=0)
    fish = np.array([physics.model.geom(g).id for geoms in GROUPS.values() for g in geoms])
    links, dofs = physics._links, physics._servo_dofs
    kp0, kd0, omega = nominal.servo.kp, nominal.servo.kd, nominal.servo.max_speed
    ratios = {"coef": [], "mass": [], "kp": [], "kd": [], "fluid": [], "latency": []}
    for _ in range(100):
        physics.reset()
        a = model_arrays(physics)
        kp, kd = a["gainprm"][:, 0], a["damping"][dofs]
        assert np.array_equal(a["biasprm"][:, 1], -kp) and np.allclose(a["forcerange"][:, 1], kd * omega)
        assert np.all(kp == kp[0]) and np.all(kd == kd[0])
        mass = a["body_mass"][links] / base["body_mass"][links]
        assert np.allclose(a["body_inertia"][links] / base["body_inertia"][links], mass[:, None])
        ratios["coef"].append(a["geom_fluid"][fish, 1:6] / np.where(base["geom_fluid"][fish, 1:6] > 0,
                                                                    base["geom_fluid"][fish, 1:6], 1.0))
        ratios["mass"].append(mass)
        ratios["kp"].append(kp[0] / kp0)
        ratios["kd"].append(kd[0] / kd0)
        ratios["fluid"].append(a["fluid"] / base["fluid"])
        ratios["latency"].append(physics.params.latency)
    x = {k: np.array(v) for k, v in ratios.items()}
    for key, half in (("kp", r.kp), ("kd", r.kd)):
        assert 1 - half <= x[key].min() < 1 - half / 2 and 1 + half / 2 < x[key].max() <= 1 + half
    # added inertia c in U(0, 0.5) (nominal 0): mass x (1 + c M_lat / m), M_lat / m 2-17 for these links
    max_mass = 1 + r.added_inertia * physics._lateral_ratio
    assert np.all(x["mass"] >= 1) and np.all(x["mass"] <= max_mass + 1e-12)
    assert np.all(x["mass"].max(axis=0) > 1 + 0.8 * (max_mass - 1))
    assert 0.1 < x["latency"].mean() < 0.3  # probability 0.2
    if fluid_model == "ellipsoid":
        assert np.all(x["fluid"] == 1.0)
        assert x["coef"].min() >= 1 - r.fluid and x["coef"].max() <= 1 + r.fluid
        assert x["coef"].min() < 1 - 0.8 * r.fluid and x["coef"].max() > 1 + 0.8 * r.fluid
        assert np.ptp(x["coef"][:, 0, 0]) > 0 and not np.allclose(x["coef"][:, 0], x["coef"][:, -1])
    else:  # the inertia model: density and viscosity by one common factor
        assert np.all(x["coef"] == 0.0)  # the geoms keep no ellipsoid coefficients
        assert np.allclose(x["fluid"][:, 0], x["fluid"][:, 1])
        assert 1 - r.fluid <= x["fluid"].min() < 0.8 and 1.2 < x["fluid"].max() <= 1 + r.fluid


def test_latency_applies_each_action_one_control_step_late():
    late = MujocoFishPhysics(randomize=RandomizeConfig(**NO_SPREAD, latency_probability=1.0))
    plain = MujocoFishPhysics()
    delayed = np.vstack([np.zeros(5), ACTIONS[:-1]])  # the first step holds the reset's straight targets
    assert np.array_equal(run(late), run(plain, delayed))
    assert not np.allclose(run(late), run(plain))


def test_the_files_randomize_section_sets_the_ranges(tmp_path):
    path = tmp_path / "fluid.yaml"
    ranges = RandomizeConfig(**NO_SPREAD, latency_probability=1.0)
    path.write_text(fluid_config.to_yaml(FluidConfig(model="ellipsoid", randomize=ranges)))
    env = gymnasium.make("FishFastStart-v0", fluid_config=str(path), randomize=True)
    env.reset(seed=0)
    assert env.unwrapped.physics.randomization == ranges and env.unwrapped.physics.params.latency
    env = gymnasium.make("FishFastStart-v0", fluid_config=str(path))
    env.reset(seed=0)
    assert env.unwrapped.physics.randomization is None and not env.unwrapped.physics.params.latency


def test_bad_randomize_options_are_refused():
    with pytest.raises(ValueError, match="randomize must be True, False or a RandomizeConfig"):
        MujocoFishPhysics(randomize="yes")
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        RandomizeConfig(kp=1.5)
    with pytest.raises(ValueError, match="latency_probability"):
        RandomizeConfig(latency_probability=2.0)


@pytest.mark.parametrize("option", [{"randomize": True}, {"fluid_config": "fluid.yaml"}])
def test_the_lbm_refuses_the_mujoco_options(option):
    from fidelity.lbm.physics import make_config  # the LBM fidelity checks its options here

    with pytest.raises(ValueError, match="unknown LBM option"):
        make_config("cpu", **option)
