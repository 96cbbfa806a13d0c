"""evaluation.bang_bang: the strokes run at the servo's limit, the best of the sweep is its maximum, bad
switch times are refused."""

import json
import math

import numpy as np
import pytest

from evaluation.bang_bang import BangBang, main, parse_switch
from evaluation.cli import make_env
from training.episode import run_episode


def test_the_joints_slew_at_the_servo_limit_then_reverse():
    env = make_env("mujoco", {})
    dt = env.unwrapped.physics.control_dt
    episode = run_episode(env, BangBang(0.2, dt), 0.0, 0.0, seed=0)
    env.close()
    assert np.all(episode.actions[:10] == 1.0) and np.all(episode.actions[10:] == -1.0)
    joints = np.degrees(episode.trajectory.joint_pos)
    rate = np.diff(joints[:4], axis=0) / dt  # the first control steps: slewing towards +60 deg
    # Eq. 7's 300 deg/s, reached from rest within the first control step (200-245 deg/s over it)
    assert np.all(rate[1:] > 0.85 * 300.0) and np.all(rate <= 300.0 * 1.01)
    assert joints[10:].min() < joints[10].min()  # reversed after the switch


def test_the_sweep_reports_its_best_strokes(tmp_path):
    out = tmp_path / "bb"
    assert main(["--switch", "0.1:0.2:0.1", "--out", str(out)]) == 0
    doc = json.loads((out / "bang_bang.json").read_text())
    assert [r["switch_s"] for r in doc["strokes"]] == [0.1, 0.2] and doc["fidelity"] == {"sim": "mujoco"}
    for key, best in doc["best"].items():
        assert best["value"] == max(r[key] for r in doc["strokes"])
        assert math.isfinite(best["value"]) and best["value"] > 0


@pytest.mark.parametrize("text", ["0.1:0.2", "0:0.2:0.1", "0.3:0.2:0.1", "0.1:1.2:0.1", "a:b:c"])
def test_bad_switch_times_are_refused(text):
    import argparse

    with pytest.raises(argparse.ArgumentTypeError):
        parse_switch(text)
