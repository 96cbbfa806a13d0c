"""transfer.calibrate: LBM recordings (tiny 2-D grid, short rollouts), a fit that lowers the trajectory error,
the fluid YAML in the env, resuming and reproducibility, refusals of bad input and bad YAML."""

import math

import gymnasium
import numpy as np
import pytest
import yaml

import training  # noqa: F401
from fidelity import fluid_config
from fidelity.fluid_config import GROUPS, FluidConfig
from transfer import calibrate, fluid_fit, recordings

# the tiny LBM grid of tests/lbm/test_physics.py, in 2-D; 10 control steps per rollout
TINY = ["--resolution", "cpu", "--lattice", "D2Q9", "--lbm", "dx=0.04", "--lbm", "window=[0.8,0.8]",
        "--lbm", "sponge=0.08"]
ARGS = TINY + ["--directions", "60", "--random", "2", "--max-steps", "10", "--max-iterations", "8"]
FIT, HELD_OUT = ["baseline_60deg", "random_s0_0"], ["random_s0_1"]


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibrate") / "tiny"
    assert calibrate.main(ARGS + ["--out", str(out)]) == 0
    return out


def load_recordings(out, names):
    return [recordings.load(out / "rollouts" / f"{name}.npz") for name in names]


def test_writes_recordings_yaml_and_report(calibrated):
    assert sorted(p.name for p in calibrated.iterdir()) == ["fluid.yaml", "report.md", "rollouts"]
    assert sorted(p.stem for p in (calibrated / "rollouts").iterdir()) == sorted(FIT + HELD_OUT)
    rec = load_recordings(calibrated, ["random_s0_0"])[0]
    assert rec.actions.shape == (10, 5) and rec.states["com_pos"].shape == (11, 2)
    assert np.array_equal(rec.actions[0], rec.actions[4])  # held for 5 control steps
    assert not np.array_equal(rec.actions[4], rec.actions[5])
    assert rec.meta["lbm"]["lattice"] == "D2Q9" and rec.meta["lbm"]["dx"] == 0.04
    prov = yaml.safe_load((calibrated / "fluid.yaml").read_text())["provenance"]
    assert [r["name"] for r in prov["rollouts"]["fit"]] == FIT
    assert [r["name"] for r in prov["rollouts"]["held_out"]] == HELD_OUT
    assert prov["lbm"]["options"]["resolution"] == "cpu" and prov["optimizer"]["nfev"] >= 1
    report = (calibrated / "report.md").read_text()
    for part in ("## Trajectory error", "## Per rollout", "## Fitted parameters", "held_out", "calibrated"):
        assert part in report


def test_the_fit_lowers_the_trajectory_error(calibrated):
    """Replayed here: the recorded actions in MuJoCo's defaults and in the env loaded from the YAML."""
    recs = load_recordings(calibrated, FIT)
    path = calibrated / "fluid.yaml"
    before = fluid_fit.trajectory_errors(gymnasium.make("FishFastStart-v0", fluid_model="ellipsoid"), recs)
    after = fluid_fit.trajectory_errors(gymnasium.make("FishFastStart-v0", fluid_config=str(path)), recs)
    assert after["all"]["objective"] < 0.5 * before["all"]["objective"]
    assert after["all"]["rms_heading_deg"] < before["all"]["rms_heading_deg"]
    errors = yaml.safe_load(path.read_text())["provenance"]["errors"]  # the YAML's figures are the env's
    fit = {model: e["objective"] for model, e in errors["fit"].items()}
    assert fit[calibrate.CALIBRATED] == pytest.approx(after["all"]["objective"], rel=1e-5)
    assert fit[calibrate.ELLIPSOID_DEFAULT] == pytest.approx(before["all"]["objective"], rel=1e-5)
    models = {calibrate.MUJOCO_DEFAULT, calibrate.ELLIPSOID_DEFAULT, calibrate.CALIBRATED}
    assert set(errors["held_out"]) == models
    assert fluid_config.load(path) != fluid_fit.start_config()


def test_the_yaml_loads_into_the_env_and_changes_mujocos_trajectory(calibrated):
    config = fluid_config.load(calibrated / "fluid.yaml")
    env = gymnasium.make("FishFastStart-v0", sim="mujoco", fluid_config=calibrated / "fluid.yaml")
    physics = env.unwrapped.physics
    assert physics.fluid_model == "ellipsoid"
    for group, geoms in GROUPS.items():
        for geom in geoms:
            assert np.array_equal(physics.model.geom_fluid[physics.model.geom(geom).id, 1:6],
                                  config.groups[group].fluidcoef)
    default = gymnasium.make("FishFastStart-v0", sim="mujoco", fluid_model="ellipsoid")
    links = physics._links
    heavier = physics.model.body_mass[links] / default.unwrapped.physics.model.body_mass[links]
    lateral = physics._lateral_ratio
    expected = 1 + np.array([config.groups[g].added_inertia for g in GROUPS])[physics._link_group] * lateral
    assert np.allclose(heavier, expected)
    rec = load_recordings(calibrated, HELD_OUT)[0]
    assert not np.allclose(fluid_fit.replay(env, rec)[0], fluid_fit.replay(default, rec)[0])


def test_rerun_reuses_the_recordings_and_gives_the_same_yaml(calibrated, capsys):
    text = (calibrated / "fluid.yaml").read_text()
    stamps = {p.name: p.stat().st_mtime_ns for p in (calibrated / "rollouts").iterdir()}
    assert calibrate.main(ARGS + ["--out", str(calibrated)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert calibrate.main(ARGS + ["--out", str(calibrated), "--overwrite"]) == 0
    assert "recorded" not in capsys.readouterr().out  # nothing recorded again
    assert (calibrated / "fluid.yaml").read_text() == text
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (calibrated / "rollouts").iterdir()}


def tiny_sac(path, seed):
    from stable_baselines3 import SAC

    SAC("MlpPolicy", gymnasium.make("FishFastStart-v0"), buffer_size=10, seed=seed, device="cpu",
        policy_kwargs={"net_arch": [8]}).save(path)


def test_policy_rollouts_are_recorded_and_fitted_beside_the_reused_ones(calibrated, tmp_path, capsys):
    policy = tmp_path / "model.zip"
    tiny_sac(policy, seed=0)
    out = tmp_path / "with_policy"
    (out / "rollouts").mkdir(parents=True)
    for name in FIT + HELD_OUT:
        src = calibrated / "rollouts" / f"{name}.npz"
        (out / "rollouts" / src.name).write_bytes(src.read_bytes())
    assert calibrate.main(ARGS + ["--policy", str(policy), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "recorded policy0_60deg" in printed and printed.count("recorded ") == 1  # the others reused
    rec = load_recordings(out, ["policy0_60deg"])[0]
    assert rec.meta["kind"] == "policy" and rec.meta["policy_sha256"] == recordings.file_sha256(policy)
    assert rec.actions.shape == (10, 5) and np.all(np.abs(rec.actions) <= 1)
    prov = yaml.safe_load((out / "fluid.yaml").read_text())["provenance"]
    assert [r["name"] for r in prov["rollouts"]["fit"]] == FIT + ["policy0_60deg"]
    assert prov["rollouts"]["fit"][-1]["policy"] == str(policy)
    assert f"policy0 = `{policy}`" in (out / "report.md").read_text()
    tiny_sac(policy, seed=1)  # another policy in the same file: only its rollout is recorded again
    assert calibrate.main(ARGS + ["--policy", str(policy), "--out", str(out), "--overwrite"]) == 0
    printed = capsys.readouterr().out
    assert "recorded policy0_60deg" in printed and printed.count("recorded ") == 1
    assert load_recordings(out, ["policy0_60deg"])[0].meta["policy_sha256"] == recordings.file_sha256(policy)


def test_recordings_made_with_other_settings_are_refused(calibrated, tmp_path, capsys):
    out = tmp_path / "resume"
    (out / "rollouts").mkdir(parents=True)
    src = calibrated / "rollouts" / "baseline_60deg.npz"
    (out / "rollouts" / src.name).write_bytes(src.read_bytes())
    args = [a if a != "dx=0.04" else "dx=0.05" for a in ARGS]
    assert calibrate.main(args + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "baseline_60deg.npz" in err and "lbm.dx" in err and "--overwrite" in err
    assert [p.name for p in (out / "rollouts").iterdir()] == ["baseline_60deg.npz"]


@pytest.mark.parametrize("extra, message", [
    (["--sim", "mujoco"], "records in the LBM"),
    (["--fluid-config", "x.yaml"], "configure the MuJoCo fidelity"),
    (["--randomize"], "configure the MuJoCo fidelity"),
    (["--directions", "north"], "--directions"),
    (["--random", "-1"], "--random"),
    (["--max-steps", "51"], "--max-steps"),
    (["--lbm", "nosuch=1"], "unknown LBM option"),
    (["--policy", "nosuch.zip"], "--policy nosuch.zip"),
])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    assert calibrate.main(ARGS + extra + ["--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_out_folder_of_other_files_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert calibrate.main(ARGS + ["--out", str(tmp_path)]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    assert calibrate.main(ARGS + ["--out", str(tmp_path / "notes.txt")]) == 2


GOOD = fluid_config.to_yaml(FluidConfig(model="ellipsoid"))


@pytest.mark.parametrize("text, message", [
    (None, "cannot read it"),
    ("groups: [unclosed", "not valid YAML"),
    ("format: something-else\n", "expected 'format: fishstart-fluid/1'"),
    (GOOD.replace("  tail:", "  fin:"), r"missing \['tail'\], unknown \['fin'\]"),
    (GOOD.replace("fluidcoef: [0.5, 0.25, 1.5, 1.0, 1.0]", "fluidcoef: [0.5, 0.25]", 1), "fluidcoef needs 5"),
    (GOOD.replace("added_inertia: 0.0", "added_inertia: -1.0", 1), "added_inertia must be"),
    (GOOD.replace("latency_probability: 0.2", "latency: 0.2"), r"key\(s\) \['latency'\] in randomize"),
    (GOOD.replace("fluid: 0.3", "fluid: 1.5"), r"\[0, 1\)"),
    (GOOD.replace("model: ellipsoid", "model: potential"), "unknown fluid_model"),
])
def test_a_bad_yaml_is_refused_naming_the_file_and_the_fix(tmp_path, text, message):
    path = tmp_path / "fluid.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        gymnasium.make("FishFastStart-v0", fluid_config=str(path))
    assert str(path) in str(err.value) and "transfer.calibrate" in str(err.value)


def test_fluid_config_and_the_fluid_options_exclude_each_other(tmp_path):
    path = tmp_path / "fluid.yaml"
    path.write_text(GOOD)
    with pytest.raises(ValueError, match=r"drop \['fluid_model'\]"):
        gymnasium.make("FishFastStart-v0", fluid_config=str(path), fluid_model="ellipsoid")
    assert fluid_config.load(path) == FluidConfig(model="ellipsoid")  # the written defaults round-trip
    assert math.isclose(fluid_config.load(path).groups["tail"].fluidcoef[2], 1.5)
