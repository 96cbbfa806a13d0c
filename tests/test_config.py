"""training.config: every preset and every committed run folder's config.yaml reads as a RunConfig and
writes back unchanged; a missing, unknown or mistyped key is refused with its name, before a run starts."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from training.config import RunConfig
from training.pretrain import load_presets
from training.runs import RunError
from training.task import RewardWeights

ROOT = Path(__file__).resolve().parents[1]
RUNS = sorted((ROOT / "docs" / "results").glob("*/config.yaml"))
RUN_KEYS = {"preset": "fast", "seed": 0, "device": "cpu", "env": {"sim": "mujoco"}}


def preset(name="fast", **changes) -> dict:
    return {**RUN_KEYS, **load_presets()[name], **changes}


@pytest.mark.parametrize("name", sorted(load_presets()))
def test_every_preset_is_a_run_config(name):
    config = RunConfig.from_dict(preset(name))
    assert config.sac.batch_size == load_presets()[name]["sac"]["batch_size"]
    assert RunConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize("path", RUNS, ids=lambda p: p.parent.name)
def test_committed_runs_read_and_write_back(path):
    """Runs written before a field existed read with the behaviour they ran with (no anchor, no workers,
    the paper's reward)."""
    data = yaml.safe_load(path.read_text())
    config = RunConfig.from_dict(data, str(path))
    back = config.to_dict()
    if config.finetune is not None and "anchor_weight" not in data["finetune"]:
        assert (config.finetune.anchor_weight, config.finetune.anchor_steps) == (0.0, 0)
        back["finetune"] = {k: v for k, v in back["finetune"].items() if not k.startswith("anchor_")}
    if "reward" not in data:  # runs before the lateral term: the paper's weights
        assert config.reward == RewardWeights()
        del back["reward"]
    assert {k: v for k, v in back.items() if k in data or v is not None} == data


@pytest.mark.parametrize("change, message", [
    ({"total_steps": "ten"}, "config.total_steps must be int, not 'ten'"),
    ({"sac": {**load_presets()["fast"]["sac"], "tau": "soft"}}, "config.sac.tau must be float"),
    ({"eval_evry": 5}, "unknown config key(s) ['eval_evry']"),
    ({"net_arch": [256, "wide"]}, "config.net_arch must be list"),
    ({"n_envs": True}, "config.n_envs must be int"),
])
def test_bad_values_are_named(change, message):
    with pytest.raises(RunError) as err:
        RunConfig.from_dict(preset(**change))
    assert message in str(err.value)


def test_a_missing_key_is_named():
    data = preset()
    del data["eval_every"]
    with pytest.raises(RunError, match="config.eval_every is missing"):
        RunConfig.from_dict(data)


def test_the_cli_refuses_a_mistyped_override_before_writing(tmp_path):
    override = tmp_path / "over.yaml"
    override.write_text("eval_every: often\n")
    result = subprocess.run([sys.executable, "-m", "training.pretrain", "--config", str(override),
                             "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "config.eval_every must be int, not 'often'" in result.stderr
    assert not (tmp_path / "run").exists()
