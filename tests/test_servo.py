"""The shared PD servo (Eq. 7 with the 300 deg/s limit) on the floating fish, in both fluid models."""

import math

import numpy as np
import pytest

from fidelity.base import substep_count
from fidelity.mujoco_fluid import MujocoFishPhysics

STEP = math.radians(60.0)
LIMIT = math.radians(300.0)


@pytest.mark.parametrize("fluid_model", ["inertia", "ellipsoid"])
def test_60_degree_step_response(fluid_model):
    physics = MujocoFishPhysics(fluid_model=fluid_model)
    physics.reset()
    n = 100  # 0.4 s of physics steps; read every 0.004 s
    q, qd = np.empty((n, 5)), np.empty((n, 5))
    physics.data.ctrl[:] = STEP
    for i in range(n):
        physics._advance(1)
        q[i], qd[i] = physics.data.qpos[3:8], physics.data.qvel[3:8]
    t = (np.arange(n) + 1) * physics.physics_dt
    t90 = np.array([t[np.argmax(q[:, j] >= 0.9 * STEP)] for j in range(5)])
    assert np.all(q.max(axis=0) >= 0.9 * STEP)
    assert np.all(t90 <= 0.25), t90
    assert np.all(q.max(axis=0) <= 1.10 * STEP)  # overshoot <= 10 %
    assert np.abs(qd).max() <= 1.05 * LIMIT  # never more than 5 % above 300 deg/s


def test_targets_beyond_range_are_clipped():
    physics = MujocoFishPhysics()
    physics.reset()
    for _ in range(30):
        state = physics.step(np.full(5, 3.0))
    assert np.all(state.joint_pos <= STEP + 1e-3)
    assert np.allclose(physics.data.ctrl, STEP)


def test_nan_targets_raise():
    physics = MujocoFishPhysics()
    with pytest.raises(ValueError, match="NaN"):
        physics.step(np.array([0, 0, np.nan, 0, 0]))


def test_control_step_must_be_whole_multiple():
    assert substep_count(0.02, 0.004) == 5
    with pytest.raises(ValueError, match="whole multiple"):
        substep_count(0.021, 0.004)
    with pytest.raises(ValueError, match="whole multiple"):
        MujocoFishPhysics(control_dt=0.01, physics_dt=0.003)


def test_unknown_fluid_model():
    with pytest.raises(ValueError, match="inertia"):
        MujocoFishPhysics(fluid_model="potential")


def test_mujoco_physics_is_deterministic():
    runs = []
    for _ in range(2):
        physics = MujocoFishPhysics(fluid_model="ellipsoid")
        physics.reset(heading=0.3)
        for k in range(40):
            state = physics.step(np.sin(0.3 * k + np.arange(5)))
        runs.append(np.concatenate([state.com_pos, state.joint_pos, [state.heading]]))
    assert np.array_equal(runs[0], runs[1])
