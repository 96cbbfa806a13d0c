"""Reward terms (Eqs. 1-4), the stage switch, observation layout/frames (Eq. 5) and action scaling."""

import math

import numpy as np
import pytest

from fidelity.base import FishState
from training.task import FastStartTask, RewardWeights, TaskConfig

W = RewardWeights()


def state(heading=0.0, com=(0.0, 0.0), vel=(0.0, 0.0), jvel=None, yaw_rate=0.0, jpos=None, t=0.0):
    return FishState(time=t, com_pos=np.array(com, float), com_vel=np.array(vel, float),
                     head_pos=np.zeros(2), heading=heading, yaw_rate=yaw_rate,
                     joint_pos=np.zeros(5) if jpos is None else np.asarray(jpos, float),
                     joint_vel=np.zeros(5) if jvel is None else np.asarray(jvel, float),
                     link_pos=np.zeros((6, 3)), link_quat=np.tile([1.0, 0, 0, 0], (6, 1)))


def test_stage1_reward_is_heading_error_reduction():
    task = FastStartTask()
    task.reset_episode(state(heading=0.0), escape_direction=1.0)  # phi_0 = 1 rad
    reward, terms = task.update(state(heading=0.4))  # phi_1 = 0.6 rad
    assert terms["r_turn"] == pytest.approx(W.w1 * 0.4)
    assert reward == pytest.approx(W.w1 * 0.4)
    assert terms["stage"] == 1 and terms["r_accel"] == 0.0


def test_stage_switch_on_sign_change_then_velocity_reward():
    task = FastStartTask()
    task.reset_episode(state(heading=0.0), escape_direction=0.5)
    task.update(state(heading=0.3))  # phi 0.5 -> 0.2, still Stage I
    _, terms = task.update(state(heading=0.6))  # phi 0.2 -> -0.1: crosses the target
    assert terms["stage"] == 2 and terms["stage_switch_step"] == 2
    assert terms["r_turn"] == pytest.approx(W.w1 * (0.2 - 0.1))  # the crossing step is still Stage I
    v = np.array([0.3, 0.1])
    reward, terms = task.update(state(heading=0.6, vel=v))
    p = np.array([math.cos(0.5), math.sin(0.5)])
    assert terms["r_turn"] == 0.0
    assert terms["r_accel"] == pytest.approx(W.w2 * v @ p)
    assert reward == pytest.approx(W.w2 * v @ p)


def test_the_lateral_term_takes_the_speed_across_the_goal_from_stage_two_only():
    task = FastStartTask(TaskConfig(weights=RewardWeights(w4=4.0)))
    task.reset_episode(state(heading=0.0), escape_direction=0.0)  # goal +x, the head on it: phi = 0
    _, terms = task.update(state(heading=0.1, vel=(0.0, 0.5)))  # phi -0.1, Stage I: no velocity term
    assert terms["stage"] == 1 and terms["r_accel"] == 0.0
    task.update(state(heading=-0.1))  # phi -0.1 -> 0.1 crosses the goal: Stage II from the next step
    _, terms = task.update(state(heading=-0.1, vel=(0.3, -0.4)))
    assert terms["stage"] == 2 and terms["r_accel"] == pytest.approx(W.w2 * 0.3 - 4.0 * 0.4)


def test_wrap_across_pi_is_not_a_crossing():
    task = FastStartTask()
    task.reset_episode(state(heading=0.0), escape_direction=math.pi - 0.05)  # target behind the fish
    _, terms = task.update(state(heading=-0.1))  # phi jumps from +3.09 to -3.08 through +-pi
    assert terms["stage"] == 1


def test_joint_velocity_penalty():
    task = FastStartTask()
    task.reset_episode(state(), escape_direction=0.0)
    jvel = np.array([1.0, -2.0, 0.5, 0.0, 3.0])
    reward, terms = task.update(state(jvel=jvel))
    assert terms["r_penalty"] == pytest.approx(-W.w0 * (1 + 4 + 0.25 + 9))
    assert reward == pytest.approx(terms["r_penalty"])


def test_terminal_displacement_term_only_at_the_last_step():
    task = FastStartTask(TaskConfig(max_steps=3))
    escape = math.radians(60)
    task.reset_episode(state(com=(1.0, 2.0)), escape_direction=escape)
    for _ in range(2):
        _, terms = task.update(state(com=(1.5, 2.5)))
        assert terms["r_terminal"] == 0.0 and not task.done
    _, terms = task.update(state(com=(1.2, 2.4)))
    assert task.done
    p = np.array([math.cos(escape), math.sin(escape)])
    assert terms["r_terminal"] == pytest.approx(W.w3 * np.array([0.2, 0.4]) @ p)


def test_observation_layout_and_body_frame():
    task = FastStartTask()
    jpos, jvel = np.arange(5) * 0.1, np.arange(5) * -0.2
    # fish rotated by +90 deg, escape along world +x: seen in the body frame rotated by -90 deg
    s = state(heading=math.pi / 2, vel=(0.0, 0.3), yaw_rate=1.5, jpos=jpos, jvel=jvel)
    task.reset_episode(s, escape_direction=0.0)
    obs = task.observe(s)
    assert obs.shape == (17,) and obs.dtype == np.float32
    assert np.allclose(obs[0:2], [0.0, -1.0], atol=1e-7)
    assert obs[2] == pytest.approx(1.5)
    assert np.allclose(obs[3:5], [0.3, 0.0], atol=1e-7)  # moving forward along its own heading
    assert np.allclose(obs[5:10], jpos) and np.allclose(obs[10:15], jvel)
    assert obs[15] == 0.0 and obs[16] == 0.0


def test_stage_progress_reaches_one_at_the_end():
    task = FastStartTask(TaskConfig(max_steps=10))
    task.reset_episode(state(heading=0.0), escape_direction=0.2)
    task.update(state(heading=0.1))
    assert task.observe(state())[15] == pytest.approx(0.1)
    task.update(state(heading=0.3))  # crosses at step 2
    assert task.observe(state())[15] == 0.0 and task.observe(state())[16] == 1.0
    for _ in range(8):
        task.update(state(heading=0.3))
    assert task.done and task.observe(state())[15] == pytest.approx(1.0)


def test_action_scaling_and_clipping():
    task = FastStartTask()
    targets = task.action_to_targets(np.array([-1.0, -0.5, 0.0, 0.5, 2.0]))
    assert np.allclose(np.degrees(targets), [-60, -30, 0, 30, 60])
    with pytest.raises(ValueError, match="NaN"):
        task.action_to_targets(np.array([0.0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="shape"):
        task.action_to_targets(np.zeros(4))


def test_the_observation_table_makes_the_slices_and_the_bounds():
    from training.env import observation_space
    from training.task import OBS_SIZE, OBS_SLICE, OBSERVATION

    assert OBS_SIZE == 17 and [f.name for f in OBSERVATION] == list(OBS_SLICE)
    assert [OBS_SLICE[f.name].stop - OBS_SLICE[f.name].start for f in OBSERVATION] == [2, 1, 2, 5, 5, 1, 1]
    space = observation_space()
    assert space.shape == (17,) and np.all(space.low[OBS_SLICE["J"]] == np.float32(-np.pi))
    assert space.low[15] == 0.0 and space.high[16] == 1.0 and np.isinf(space.high[OBS_SLICE["Jdot"]]).all()
