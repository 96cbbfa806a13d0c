"""`python -m training.pretrain`: a short run writes its folder; a killed run resumes; bad input fails."""

import json
import os
import signal
import subprocess
import sys
import time
import zipfile

import pytest
import yaml

PY = [sys.executable, "-m", "training.pretrain"]
ENV = {**os.environ, "MUJOCO_GL": "egl"}


def run(args, **kw):
    return subprocess.run(PY + args, capture_output=True, text=True, env=ENV, timeout=300, **kw)


def test_short_run_writes_model_and_config(tmp_path):
    out = tmp_path / "run"
    result = run(["--sim", "mujoco", "--total-steps", "300", "--out", str(out)])
    assert result.returncode == 0, result.stderr
    assert zipfile.is_zipfile(out / "model.zip")
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["sac"]["gamma"] == 0.99 and cfg["sac"]["target_entropy"] == -3.0
    assert cfg["net_arch"] == [256, 256] and cfg["total_steps"] == 300 and cfg["env"]["sim"] == "mujoco"
    final_eval_steps = int((out / "eval.csv").read_text().splitlines()[-1].split(",")[0])
    assert 300 <= final_eval_steps < 300 + cfg["n_envs"]  # SB3 steps all envs together
    assert any((out / "tb").iterdir())
    # refuses to write into a used folder
    again = run(["--total-steps", "300", "--out", str(out)])
    assert again.returncode != 0 and "not empty" in again.stderr


def test_kill_and_resume_continues_step_count(tmp_path):
    override = tmp_path / "small.yaml"
    override.write_text(yaml.safe_dump({"checkpoint_every": 200, "eval_every": 10**9, "n_envs": 2,
                                        "sac": {"buffer_size": 5000, "learning_starts": 100}}))
    out = tmp_path / "run"
    proc = subprocess.Popen(PY + ["--total-steps", "100000", "--config", str(override), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=ENV)
    progress = out / "checkpoints" / "progress.json"
    deadline = time.time() + 240
    while not progress.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert progress.exists(), proc.stderr.read().decode()
    assert not (out / "model.zip").exists()
    at_kill = json.loads(progress.read_text())["num_timesteps"]
    assert at_kill >= 200

    result = run(["--resume", str(out), "--total-steps", str(at_kill + 400)])
    assert result.returncode == 0, result.stderr
    assert f"resuming {out} at {at_kill}" in result.stdout
    with zipfile.ZipFile(out / "model.zip") as z:
        data = json.loads(z.read("data"))
    assert data["num_timesteps"] >= at_kill + 400  # step counting continued, not restarted
    steps = [int(line.split(",")[0]) for line in (out / "episodes.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and steps[-1] > at_kill


def test_unknown_sim_lists_choices():
    result = run(["--sim", "cfd", "--total-steps", "10"])
    assert result.returncode != 0
    assert "mujoco" in result.stderr and "lbm" in result.stderr


def test_misconfigured_fidelity_fails_before_writing(tmp_path):
    result = run(["--sim", "lbm", "--fluid-model", "ellipsoid", "--total-steps", "10",
                  "--out", str(tmp_path / "x")])
    assert result.returncode == 2 and "fluid_model" in result.stderr and "lbm" in result.stderr
    assert not (tmp_path / "x").exists()


def test_resume_without_checkpoint_fails_cleanly(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    (out / "config.yaml").write_text("preset: fast\n")
    before = sorted(p.name for p in out.iterdir())
    result = run(["--resume", str(out)])
    assert result.returncode != 0 and "no complete checkpoint" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == before
    missing = run(["--resume", str(tmp_path / "nope")])
    assert missing.returncode != 0 and "no such run folder" in missing.stderr


@pytest.mark.parametrize("bad", [["--total-steps", "0"], ["--preset", "turbo"], ["--frobnicate"]])
def test_bad_arguments_exit_nonzero(bad, tmp_path):
    result = run(bad + ["--out", str(tmp_path / "x")])
    assert result.returncode != 0 and not (tmp_path / "x").exists()
