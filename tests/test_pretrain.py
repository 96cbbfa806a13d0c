"""`python -m training.pretrain`: a short run writes its folder; a killed run resumes; bad input fails."""

import json
import os
import signal
import subprocess
import sys
import tarfile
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


def csv_steps(path):
    return [int(line.split(",")[0]) for line in path.read_text().splitlines()[1:]]


def scalar_events(tb):
    """(tag, step) of every scalar TensorBoard event under `tb`, all event files together."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    return [(value.tag, event.step) for path in tb.rglob("*tfevents*")
            for event in EventFileLoader(str(path)).Load() for value in event.summary.value]


def test_killed_run_resumes_with_the_logs_of_an_uninterrupted_run(tmp_path):
    """SIGKILL between two checkpoints, then --resume: continuous step counting, one history in every log
    (issue 15), the killed process's rows after its checkpoint kept aside, a loadable final model."""
    override = tmp_path / "small.yaml"
    override.write_text(yaml.safe_dump({"checkpoint_every": 400, "eval_every": 200, "eval_directions": 2,
                                        "n_envs": 2, "net_arch": [32, 32],
                                        "sac": {"buffer_size": 5000, "learning_starts": 100}}))
    out = tmp_path / "run"
    proc = subprocess.Popen(PY + ["--total-steps", "100000", "--config", str(override), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=ENV)
    progress = out / "checkpoints" / "progress.json"

    def logged_past_checkpoint():  # an evaluation, episodes and TensorBoard events after the last checkpoint
        if not progress.exists() or not (out / "eval.csv").exists():
            return False
        at = json.loads(progress.read_text())["num_timesteps"]
        return (csv_steps(out / "eval.csv")[-1] > at and csv_steps(out / "episodes.csv")[-1] > at
                and any(step > at for _, step in scalar_events(out / "tb")))

    deadline = time.time() + 240
    while not logged_past_checkpoint() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert progress.exists(), proc.stderr.read().decode()
    assert not (out / "model.zip").exists()
    at_kill = json.loads(progress.read_text())["num_timesteps"]
    killed_episodes = [s for s in csv_steps(out / "episodes.csv") if s > at_kill]
    killed_evals = [s for s in csv_steps(out / "eval.csv") if s > at_kill]
    assert at_kill >= 400 and killed_episodes and killed_evals, "the kill did not fall between checkpoints"

    total = at_kill + 600
    result = run(["--resume", str(out), "--total-steps", str(total)])
    assert result.returncode == 0, result.stderr
    assert f"resuming {out} at {at_kill}" in result.stdout
    with zipfile.ZipFile(out / "model.zip") as z:
        assert json.loads(z.read("data"))["num_timesteps"] == total  # continued, not restarted
    # one history: every 50-step episode of both envs once, one evaluation at step 0 and one per 200 steps
    # (the final evaluation at `total` is the periodic one), TensorBoard scalars once per tag and step
    assert csv_steps(out / "episodes.csv") == [s for s in range(100, total + 1, 100) for _ in range(2)]
    assert csv_steps(out / "eval.csv") == list(range(0, total + 1, 200))
    events = scalar_events(out / "tb")
    assert len(events) == len(set(events)) and max(step for _, step in events) > at_kill
    # the killed process's rows after its checkpoint are kept aside, not deleted
    aside = out / f"discarded-{at_kill}"
    assert csv_steps(aside / "episodes.csv") == killed_episodes
    assert csv_steps(aside / "eval.csv") == killed_evals
    with tarfile.open(aside / "tb.tar") as tar:
        assert any("tfevents" in name for name in tar.getnames())
    from stable_baselines3 import SAC

    assert SAC.load(out / "model.zip").num_timesteps == total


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
