"""The baseline C-start: servo limits in every step, turning side, symmetry, calibration record."""

import math

import gymnasium as gym
import numpy as np
import pytest
import yaml

import training  # noqa: F401 - registers the env
from evaluation.protocol import parse_directions
from evaluation.results import run_protocol, summary
from models.baseline import PARAMS_YAML, BaselineController, BaselineParams
from models.controller import ControllerError
from models.load import load_controller
from training.episode import run_episode


@pytest.fixture(scope="module")
def env():
    e = gym.make("FishFastStart-v0", sim="mujoco")
    yield e
    e.close()


def start(direction_deg, heading=0.0):
    """run_episode's (heading, escape direction) in rad for a target `direction_deg` off `heading`."""
    return heading, heading + math.radians(direction_deg)


@pytest.mark.parametrize("direction", [15.0, 60.0, 120.0, 165.0, -90.0, 180.0])
def test_commands_respect_range_and_rate_in_every_step(env, direction):
    controller = load_controller("baseline", env)
    episode = run_episode(env, controller, *start(direction))
    a = episode.actions
    assert a.shape == (50, 5)
    assert np.all(np.abs(a) <= 1.0)  # +-60 deg
    rate = np.abs(np.diff(np.vstack([np.zeros(5), a]), axis=0)) * math.radians(60.0) / 0.02  # rad/s
    assert rate.max() <= math.radians(300.0) * (1 + 1e-6)
    assert rate.max() > 0.5 * math.radians(300.0)  # it does use the servo's speed


@pytest.mark.parametrize("direction", [45.0, -45.0])
def test_stage1_turns_the_head_towards_the_target(env, direction):
    """The bend sign (LEFT_BEND) matches the env's joint convention: a pure Stage 1 bend turns the head."""
    controller = BaselineController.for_env(env, BaselineParams(switch_lead=(0.0, 0.0)))
    episode = run_episode(env, controller, *start(direction), max_steps=6)
    assert controller.stage == 1
    turned = math.degrees(episode.trajectory.heading[-1])
    assert math.copysign(1.0, turned) == math.copysign(1.0, direction) and abs(turned) > 10.0


def test_right_turns_mirror_left_turns(env):
    controller = load_controller("baseline", env)
    left = run_episode(env, controller, *start(75.0)).actions
    right = run_episode(env, controller, *start(-75.0)).actions
    np.testing.assert_allclose(left, -right, atol=1e-5)


def test_calibration_record_reproduces(env):
    """The errors recorded in baseline.yaml are what the stored parameters give on the calibration trials.

    Fails when the physics changed since the calibration: rerun `python -m evaluation.calibrate_baseline`."""
    record = yaml.safe_load(PARAMS_YAML.read_text())["calibration"]
    controller = BaselineController.for_env(env)
    directions = parse_directions(",".join(str(d) for d in record["directions_deg"]))
    results = run_protocol(env, controller, "baseline", directions, record["trials"], record["seed"])
    s = summary(results)["baseline"]
    assert s["mean"] == pytest.approx(record["mean_direction_error_deg"], abs=1e-3)
    assert s["worst"] == pytest.approx(record["worst_direction_error_deg"], abs=1e-3)


def test_params_validation_and_yaml(tmp_path):
    with pytest.raises(ValueError, match="bend_amp"):
        BaselineParams(bend_amp=(0.5, 1.5))
    p = tmp_path / "b.yaml"
    p.write_text(yaml.safe_dump({"params": {"bend_amp": [0.2, 0.9], "flip_s": 0.12}}))
    params = BaselineParams.from_yaml(p)
    assert params.bend_amp == (0.2, 0.9) and params.flip_s == 0.12
    p.write_text(yaml.safe_dump({"params": {"bend_ampp": [0.2, 0.9]}}))
    with pytest.raises(ControllerError, match="unknown baseline parameters"):
        BaselineParams.from_yaml(p)


def test_baseline_with_another_parameter_file(env, tmp_path):
    p = tmp_path / "other.yaml"
    p.write_text(yaml.safe_dump({"params": {"flip_s": 0.2}}))
    controller = load_controller(f"baseline:{p}", env)
    assert controller.name == "baseline:other" and controller.params.flip_s == 0.2
    with pytest.raises(ControllerError, match="does not exist"):
        load_controller(f"baseline:{tmp_path / 'missing.yaml'}", env)
    p.write_text("just text")
    with pytest.raises(ControllerError, match="no 'params:' mapping"):
        load_controller(f"baseline:{p}", env)


def test_baseline_rejects_batched_observations(env):
    controller = load_controller("baseline", env)
    with pytest.raises(ValueError, match="one env at a time"):
        controller.predict(np.zeros((2, 17), np.float32))
