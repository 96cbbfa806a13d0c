"""The shipped policies (policies/): each folder is a complete record (model, config, provenance), loads in
both fidelities, and in MuJoCo beats the baseline's displacement along the goal at 60 deg."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from evaluation.cli import make_env
from evaluation.results import run_protocol
from fidelity.cli import run_env
from models.load import load_controller
from training.runs import read_config

POLICIES = sorted(p for p in (Path(__file__).parents[1] / "policies").iterdir() if p.is_dir())
PROVENANCE_KEYS = {"run", "arm", "trained_in", "command", "env_steps", "wall_time_s", "committed_in", "date"}
# the LBM's spaces do not depend on its grid: the cheapest one that builds (as tests/test_finetune.py)
TINY_LBM = {"lattice": "D2Q9", "dx": 0.04, "window": [0.8, 0.8], "sponge": 0.08}


def test_the_four_policies_of_the_two_arms_are_shipped():
    assert [p.name for p in POLICIES] == ["finetuned_calib_rand_refined", "finetuned_plain_refined",
                                          "pretrained_calib_rand", "pretrained_plain"]


@pytest.mark.parametrize("folder", POLICIES, ids=lambda p: p.name)
def test_each_policy_is_a_complete_record(folder):
    provenance = yaml.safe_load((folder / "provenance.yaml").read_text())
    assert set(provenance) == PROVENANCE_KEYS
    run = Path(__file__).parents[1] / provenance["run"]
    for name in ("model.zip", "config.yaml", "eval.csv"):  # the run folder's files, not copies
        assert (folder / name).resolve() == (run / name).resolve() and (run / name).is_file()
    config = read_config(folder)
    assert run_env(config["env"]) == provenance["trained_in"]  # the fidelity as built, body included
    assert config["total_steps"] == provenance["env_steps"]
    assert provenance["command"].split()[2] in ("training.pretrain", "transfer.finetune")


@pytest.fixture(scope="module")
def envs():
    mujoco, lbm = make_env("mujoco", {}), make_env("lbm", TINY_LBM)
    yield mujoco, lbm
    mujoco.close()
    lbm.close()


@pytest.mark.parametrize("folder", POLICIES, ids=lambda p: p.name)
def test_each_policy_loads_in_both_fidelities_and_beats_the_baseline_in_mujoco(folder, envs):
    mujoco, lbm = envs
    for env in (mujoco, lbm):
        controller = load_controller(str(folder / "model.zip"), env)
        obs, _ = env.reset(seed=0)
        controller.reset()
        action, _ = controller.predict(obs)
        assert action.shape == (5,) and np.all(np.abs(action) <= 1.0)
        env.step(action)
    policy = run_protocol(mujoco, load_controller(str(folder / "model.zip"), mujoco), "policy", [60.0], 1, 0)
    baseline = run_protocol(mujoco, load_controller("baseline", mujoco), "baseline", [60.0], 1, 0)
    assert policy[0].metrics["displacement_bl"] > baseline[0].metrics["displacement_bl"]
