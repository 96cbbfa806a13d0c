"""`python -m transfer.finetune`: a MuJoCo-pretrained policy fine-tuned on a tiny LBM grid, resumed; the
replay buffer carried over; policies that do not fit refused before anything is written."""

import json
import zipfile

import numpy as np
import pytest
import yaml
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer

from training.config import RunConfig
from training.env import action_space, observation_space
from training.pretrain import main as pretrain
from training.pretrain import make_envs
from transfer import replay
from transfer.finetune import main as finetune
from transfer.finetune_sac import FinetuneSAC

# a 2-D section on a coarse grid: the fine-tuning machinery, not the fluid, is under test here (the D3Q19
# kernels took 170 s of compiling from a cold cache; the env's 3-D contract is tests/lbm/test_physics.py's)
TINY_LBM = ["--lattice", "D2Q9", "--lbm", "dx=0.04", "--lbm", "window=[0.8,0.8]", "--lbm", "sponge=0.08"]


def write_yaml(path, doc):
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    """A 300-step MuJoCo run (2 envs, [32, 32] networks) with its checkpoint and replay buffer."""
    root = tmp_path_factory.mktemp("pretrained")
    small = write_yaml(root / "small.yaml", {"n_envs": 2, "net_arch": [32, 32], "eval_every": 300,
                                             "eval_directions": 1, "checkpoint_every": 300,
                                             "sac": {"buffer_size": 2000, "learning_starts": 100}})
    assert pretrain(["--total-steps", "300", "--config", str(small), "--out", str(root / "run")]) == 0
    return root / "run"


def test_finetune_on_a_tiny_lbm_grid_then_resume(tmp_path, pretrained, capsys):
    small = write_yaml(tmp_path / "small.yaml", {"total_steps": 60, "eval_every": 60,
                                                 "eval_directions": 1, "checkpoint_every": 30,
                                                 "sac": {"batch_size": 16}})
    out = tmp_path / "ft"
    assert finetune(["--init", str(pretrained), "--buffer", "0.5", "--critic-warmup", "20", *TINY_LBM,
                     "--config", str(small), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "carried 150 pretraining transitions over" in printed and "timing: one control step" in printed
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["env"] == {"sim": "lbm", "lattice": "D2Q9", "dx": 0.04, "window": [0.8, 0.8], "sponge": 0.08,
                          "body": "sharp", "wall": "slip", "coupling_intervals": 0}  # the body pinned
    provenance = cfg["finetune"]
    assert provenance["init"] == str(pretrained / "model.zip") and provenance["init_steps"] == 300
    assert provenance["init_env"] == {"sim": "mujoco"} and provenance["buffer"] == 0.5
    model = SAC.load(out / "model.zip")
    assert model.num_timesteps == 60  # LBM steps, counted from 0
    # eval.csv starts with the zero-shot policy at step 0
    assert [int(row.split(",")[0]) for row in (out / "eval.csv").read_text().splitlines()[1:]] == [0, 60]

    assert finetune(["--resume", str(out), "--total-steps", "90"]) == 0
    with zipfile.ZipFile(out / "model.zip") as z:
        data = json.loads(z.read("data"))
    assert data["num_timesteps"] == 90 and data["actor_starts"] == 20  # warm-up: buffer >= one batch
    pretrained_actor = SAC.load(pretrained / "model.zip").actor.state_dict()
    tuned_actor = SAC.load(out / "model.zip").actor.state_dict()
    assert any(not np.allclose(pretrained_actor[k], tuned_actor[k]) for k in pretrained_actor)


def other_spaces_model(path):
    """An untrained SAC ([32, 32]) on a 12-value observation."""
    import gymnasium as gym

    class Twelve(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (12,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (5,), np.float32)

    SAC("MlpPolicy", Twelve(), buffer_size=10, policy_kwargs={"net_arch": [32, 32]}).save(path)
    return path


@pytest.mark.parametrize("mismatch, message", [("network", "hidden layers [32, 32]"),
                                               ("spaces", "observation space")])
def test_policies_that_do_not_fit_are_refused_before_writing(tmp_path, pretrained, capsys, mismatch, message):
    init = pretrained if mismatch == "network" else other_spaces_model(tmp_path / "other.zip")
    config = write_yaml(tmp_path / "c.yaml", {"net_arch": [64, 64]} if mismatch == "network" else {})
    out = tmp_path / "ft"
    assert finetune(["--init", str(init), *TINY_LBM, "--config", str(config), "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_bad_init_and_buffer_choices_exit_non_zero(tmp_path, pretrained, capsys):
    out = tmp_path / "ft"
    assert finetune(["--init", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "no model.zip" in capsys.readouterr().err
    alone = tmp_path / "alone"
    alone.mkdir()
    (alone / "model.zip").write_bytes((pretrained / "model.zip").read_bytes())
    assert finetune(["--init", str(alone / "model.zip"), "--buffer", "keep", "--out", str(out)]) == 2
    assert "no replay buffer" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        finetune(["--init", str(pretrained), "--buffer", "1.5"])
    assert not out.exists()


def test_carried_transitions_keep_their_order_in_another_env_layout():
    """8 envs' transitions, written row by row, land in a 2-env buffer in collection order."""
    old = ReplayBuffer(40, observation_space(), action_space(), n_envs=8)
    for step in range(3):  # 3 rows of 8 envs
        obs = np.full((8, 17), 0, np.float32) + step * 8 + np.arange(8)[:, None]
        old.add(obs, obs + 0.5, np.zeros((8, 5), np.float32), obs[:, 0], np.zeros(8), [{}] * 8)
    data = replay.transitions(old)
    assert data["observations"][:, 0].tolist() == list(range(24))
    new = ReplayBuffer(100, observation_space(), action_space(), n_envs=2)
    assert replay.fill(new, data) == 24 and new.pos == 12
    assert new.observations[:12, :, 0].ravel().tolist() == list(range(24))
    assert np.array_equal(new.next_observations[:12].reshape(24, 17), data["next_observations"])
    half = replay.subsample(data, 0.5, np.random.default_rng(0))
    kept = half["rewards"].tolist()
    assert len(kept) == 12 and kept == sorted(kept) and len(set(kept)) == 12


def test_runs_recorded_before_the_sharp_default_keep_their_body():
    """An LBM run's config.yaml from before the body options were pinned ran with the immersed boundary,
    coupled once per physics step: that is what resuming or evaluating it rebuilds."""
    from fidelity.cli import run_env

    assert run_env({"sim": "lbm", "resolution": "refined"}) == {
        "sim": "lbm", "resolution": "refined", "body": "ib", "wall": "no_slip", "coupling_intervals": 1}
    pinned = {"sim": "lbm", "body": "sharp", "wall": "slip", "coupling_intervals": 0}
    assert run_env(pinned) == pinned and run_env({"sim": "mujoco"}) == {"sim": "mujoco"}


def anchored_run(tmp_path, pretrained, weight: float, name: str):
    """80 MuJoCo steps from the pretrained run, updates from the first batch, the actor moving at once."""
    small = write_yaml(tmp_path / "anchor.yaml", {"total_steps": 80, "n_envs": 1, "eval_every": 80,
                                                  "eval_directions": 1, "checkpoint_every": 40,
                                                  "sac": {"batch_size": 16, "learning_rate": 0.003}})
    out = tmp_path / name
    assert finetune(["--init", str(pretrained), "--sim", "mujoco", "--critic-warmup", "0",
                     "--anchor-weight", str(weight), "--anchor-steps", "1000", "--learning-rate", "0.003",
                     "--config", str(small), "--out", str(out)]) == 0
    return out


def action_shift(pretrained, run) -> float:
    """Mean |a(s) - a0(s)| of the run's actor against the pretrained one at random observations."""
    import torch

    obs = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (256, 17)), dtype=torch.float32)
    with torch.no_grad():
        a0 = SAC.load(pretrained / "model.zip").actor(obs, deterministic=True)
        a = SAC.load(run / "model.zip").actor(obs, deterministic=True)
    return float((a - a0).abs().mean())


def test_the_anchor_holds_the_actor_near_the_pretrained_one_and_survives_a_resume(tmp_path, pretrained,
                                                                                  capsys):
    free = action_shift(pretrained, anchored_run(tmp_path, pretrained, 0.0, "free"))
    anchored = anchored_run(tmp_path, pretrained, 1000.0, "anchored")
    held = action_shift(pretrained, anchored)
    # the same seed and updates, only the anchor differs (deterministic: 0.035 and 0.010 measured; the
    # anchored actor moves by Adam's step size about the pretrained one)
    assert free > 0.02 and held < 0.4 * free
    provenance = yaml.safe_load((anchored / "config.yaml").read_text())["finetune"]
    assert provenance["anchor_weight"] == 1000.0 and provenance["anchor_steps"] == 1000
    model = FinetuneSAC.load(anchored / "model.zip")
    assert model.anchor_model == str(pretrained / "model.zip") and model.actor_starts == 16
    model.num_timesteps = 516  # halfway through the decay
    assert model.current_anchor_weight() == pytest.approx(500.0)
    model.num_timesteps = 2000
    assert model.current_anchor_weight() == 0.0

    assert finetune(["--resume", str(anchored), "--total-steps", "120"]) == 0  # the anchor rebuilt
    moved = tmp_path / "moved.zip"
    (pretrained / "model.zip").rename(moved)
    try:
        assert finetune(["--resume", str(anchored), "--total-steps", "160"]) == 2
        assert "anchor policy" in capsys.readouterr().err
    finally:
        moved.rename(pretrained / "model.zip")


def test_a_fine_tune_keeps_its_pretrains_reward_unless_its_config_names_one(tmp_path, pretrained):
    """The lateral term (training.task, w4) is recorded, reaches the run's envs, and a fine-tune from that
    run keeps it."""
    def run(init, name, reward=None):
        doc = {"total_steps": 40, "n_envs": 1, "eval_every": 40, "eval_directions": 1, "checkpoint_every": 40,
               "sac": {"batch_size": 16}, **({"reward": reward} if reward is not None else {})}
        out = tmp_path / name
        assert finetune(["--init", str(init), "--sim", "mujoco", "--config", str(write_yaml(
            tmp_path / f"{name}.yaml", doc)), "--out", str(out)]) == 0
        return yaml.safe_load((out / "config.yaml").read_text())["reward"], out

    paper, _ = run(pretrained, "paper")
    lateral, lateral_run = run(pretrained, "lateral", {"w4": 10.0})
    assert paper["w4"] == 0.0 and lateral == {**paper, "w4": 10.0}
    envs = make_envs(RunConfig.from_dict(yaml.safe_load((lateral_run / "config.yaml").read_text())), 0)
    try:  # the run's training and evaluation envs pay the term
        assert {e.unwrapped.task.config.weights.w4 for e in (*envs.venv.envs, envs.eval_env)} == {10.0}
    finally:
        envs.close()
    assert run(lateral_run, "inherited")[0] == lateral
    assert run(lateral_run, "named", {"w4": 0.0})[0] == paper
