"""Metrics on synthetic trajectories whose answers are computable by hand."""

import math

import numpy as np
import pytest

from evaluation.metrics import (
    METRIC_KEYS,
    Trajectory,
    accel_goal_bl_s2,
    aggregate,
    direction_error_deg,
    displacement_bl,
    trial_metrics,
    wrap_angle,
)

L = 0.32  # m, body length used throughout
DT = 0.02
T = np.arange(51) * DT  # 0 .. 1.0 s, like one episode


def make(pos, vel, heading, yaw_rate=None, stage=None, target=0.0):
    n = len(T)
    return Trajectory(
        time=T,
        com_pos=np.asarray(pos, float),
        com_vel=np.asarray(vel, float),
        heading=np.broadcast_to(np.asarray(heading, float), (n,)).copy(),
        yaw_rate=np.zeros(n) if yaw_rate is None else np.broadcast_to(yaw_rate, (n,)).copy(),
        stage=np.ones(n, int) if stage is None else np.asarray(stage),
        target=target,
        midline=np.zeros((n, 0, 2)),
        joint_pos=np.zeros((n, 0)),
    )


def test_wrap_angle_range():
    np.testing.assert_allclose(wrap_angle([math.pi, -math.pi, 3 * math.pi / 2, 0.1]),
                               [math.pi, math.pi, -math.pi / 2, 0.1])


def test_straight_line_at_constant_speed_off_target():
    u, beta = 0.16, math.radians(20.0)  # 0.5 BL/s along 20° while the target is 0°
    d = np.array([math.cos(beta), math.sin(beta)])
    traj = make(pos=np.outer(u * T, d), vel=np.tile(u * d, (len(T), 1)), heading=beta)
    m = trial_metrics(traj, L)
    assert m["direction_error_deg"] == pytest.approx(20.0)
    assert m["mean_velocity_direction_error_deg"] == pytest.approx(20.0)
    assert m["max_forward_speed_bl_s"] == pytest.approx(0.5)
    assert m["displacement_bl"] == pytest.approx(0.5 * 1.0 * math.cos(beta))  # 0.5 BL/s for 1 s, projected
    assert m["max_angular_velocity_deg_s"] == pytest.approx(0.0)
    assert m["max_accel_goal_bl_s2"] == pytest.approx(0.0, abs=1e-9)
    # never left Stage I: the whole episode, flagged
    assert m["stage1_duration_s"] == pytest.approx(1.0)
    assert m["stage1_completed"] is False
    assert m["stage1_max_speed_bl_s"] == pytest.approx(0.5)


def test_a_velocity_swinging_about_the_target_errs_only_in_the_steady_state_error():
    """The velocity swings +-20 deg about the target at 5 Hz (a tail beat, sampled at 50 Hz: one period in
    the 10-sample window): the instantaneous errors average 20 deg x the mean |sin| of those samples, the
    window's mean velocity points at the target."""
    u, swing = 0.16, np.radians(20.0) * np.sin(2 * math.pi * 5.0 * T)
    vel = u * np.stack([np.cos(swing), np.sin(swing)], axis=1)
    traj = make(pos=np.cumsum(vel, axis=0) * DT, vel=vel, heading=swing)
    m = trial_metrics(traj, L)
    expected = 20.0 * np.mean(np.abs(np.sin(2 * math.pi * 5.0 * T[-10:])))
    assert m["direction_error_deg"] == pytest.approx(expected) and expected > 10.0
    assert m["mean_velocity_direction_error_deg"] == pytest.approx(0.0, abs=1e-6)


def test_at_rest_the_heading_stands_in_for_the_velocity_direction():
    traj = make(pos=np.zeros((51, 2)), vel=np.zeros((51, 2)), heading=0.0, target=math.radians(60))
    np.testing.assert_allclose(direction_error_deg(traj), 60.0)
    assert direction_error_deg(traj, signed=True)[0] == pytest.approx(60.0)  # target is to the left


def test_constant_rate_turn():
    omega, radius = math.radians(90.0), 0.16  # 90 deg/s on a circle of 0.5 BL
    h = omega * T
    pos = radius * np.stack([np.sin(h), 1 - np.cos(h)], axis=1)
    vel = radius * omega * np.stack([np.cos(h), np.sin(h)], axis=1)
    traj = make(pos, vel, heading=h, yaw_rate=omega, target=omega * T[-1])  # target = final direction
    m = trial_metrics(traj, L)
    assert m["max_angular_velocity_deg_s"] == pytest.approx(90.0)
    assert m["max_forward_speed_bl_s"] == pytest.approx(radius * omega / L)
    # the last 10 samples lag the target by 0, 1.8, ..., 16.2 deg: mean 8.1 deg
    assert m["direction_error_deg"] == pytest.approx(90.0 * DT * 4.5)
    # chord from the start to the end (a quarter circle) projected on the 90 deg target: radius / L
    assert m["displacement_bl"] == pytest.approx(radius / L)


def test_known_acceleration_pulse():
    a0 = 3.2  # m/s², 10 BL/s², from t = 0.2 s to 0.4 s along the target (60 deg)
    p = np.array([math.cos(math.pi / 3), math.sin(math.pi / 3)])
    ramp = np.clip(T - 0.2, 0.0, 0.2)
    dist = 0.5 * a0 * ramp**2 + a0 * 0.2 * np.clip(T - 0.4, 0.0, None)
    traj = make(np.outer(dist, p), np.outer(a0 * ramp, p), heading=math.pi / 3, target=math.pi / 3)
    acc = accel_goal_bl_s2(traj, L)
    assert trial_metrics(traj, L)["max_accel_goal_bl_s2"] == pytest.approx(10.0)
    np.testing.assert_allclose(acc[11:20], 10.0)  # inside the ramp central differences are exact
    assert acc[10] == pytest.approx(5.0)  # the kink at 0.2 s is half-resolved by central differences
    np.testing.assert_allclose(acc[:10], 0.0, atol=1e-12)
    assert displacement_bl(traj, L)[-1] == pytest.approx((0.5 * a0 * 0.04 + a0 * 0.2 * 0.6) / L)


def test_stage_switch_at_known_step():
    stage = np.where(np.arange(51) < 7, 1, 2)  # the heading crossed the target at step 7
    speed = 0.032 * np.arange(51)  # 0.1 BL/s more at every sample
    traj = make(np.zeros((51, 2)), np.stack([speed, 0 * speed], axis=1), heading=0.0, stage=stage)
    m = trial_metrics(traj, L)
    assert m["stage1_duration_s"] == pytest.approx(0.14)
    assert m["stage1_completed"] is True
    assert m["stage1_max_speed_bl_s"] == pytest.approx(0.6)  # sample 6, the last one in Stage I
    assert m["max_forward_speed_bl_s"] == pytest.approx(5.0)


def test_aggregate_mean_std_sem():
    rows = [dict.fromkeys(METRIC_KEYS, v) | {"stage1_completed": v > 1} for v in (1.0, 2.0, 3.0)]
    agg = aggregate(rows)
    for key in METRIC_KEYS:
        assert agg[key]["mean"] == pytest.approx(2.0)
        assert agg[key]["std"] == pytest.approx(math.sqrt(2 / 3))
        assert agg[key]["sem"] == pytest.approx(1 / math.sqrt(3))
        assert agg[key]["n"] == 3
    assert agg["stage1_completed_fraction"]["mean"] == pytest.approx(2 / 3)
    assert aggregate(rows[:1])["displacement_bl"]["sem"] == 0.0
    with pytest.raises(ValueError, match="zero trials"):
        aggregate([])


def test_trajectory_rejects_mismatched_lengths():
    with pytest.raises(ValueError, match="com_vel"):
        Trajectory(T, np.zeros((51, 2)), np.zeros((50, 2)), np.zeros(51), np.zeros(51), np.ones(51), 0.0,
                   np.zeros((51, 0, 2)), np.zeros((51, 0)))
