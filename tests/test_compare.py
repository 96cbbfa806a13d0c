"""transfer.compare: steps to the threshold on synthetic curves; the report of real tiny runs has every
section and agrees with metrics.json; bad input is refused before anything is written."""

import contextlib
import csv
import io
import json
import re
import shutil

import gymnasium as gym
import numpy as np
import pytest
import yaml
from markdown_tables import table_after

import training  # noqa: F401 - registers the env
from evaluation.curves import RunLog
from evaluation.results import TABLE_ROWS
from training import pretrain
from transfer.compare import main
from transfer.compare_report import learning_curve, learning_summary, steps_to_reach, threshold

# the tiny 2-D LBM grid of tests/lbm; smagorinsky 0.2 because random actions (SAC's first steps) made the
# default 0.1 diverge in about one episode of eight on this grid
TINY_LBM = {"lattice": "D2Q9", "dx": 0.04, "window": [0.8, 0.8], "sponge": 0.08, "smagorinsky": 0.2}
TINY_SAC = {"n_envs": 1, "net_arch": [32, 32], "torch_threads": 1, "eval_every": 50, "eval_directions": 1,
            "checkpoint_every": 50, "sac": {"buffer_size": 1000, "batch_size": 32, "learning_starts": 25}}
# synthetic learning curves (LBM steps, return): two scratch seeds whose mean is -10, -6, -5 (final -5,
# threshold -5.5, reached at step 75); fine-tuned reaches -5.5 at 2.5 / 2.8 * 50 = 44.6 steps
SCRATCH_SEEDS = ([(0, -12.0), (50, -7.0), (100, -4.0)], [(0, -8.0), (50, -5.0), (100, -6.0)])
FINETUNED_CURVE = [(0, -8.0), (50, -5.2), (100, -5.1)]


# ---------------------------------------------------------------- steps to the threshold


def test_threshold_is_ninety_percent_for_positive_and_negative_returns():
    assert threshold(20.0) == pytest.approx(18.0)
    assert threshold(-5.0) == pytest.approx(-5.5)  # 10 % below a negative final return, not above it
    assert threshold(0.0) == 0.0


def test_steps_to_reach_interpolates_between_evaluations():
    steps = np.array([0.0, 100.0, 200.0, 300.0])
    assert steps_to_reach(steps, np.array([0.0, 10.0, 20.0, 20.0]), 15.0) == pytest.approx(150.0)
    # negative returns rising towards -5: -5.5 is crossed a quarter of the way from 100 to 200
    assert steps_to_reach(steps, np.array([-9.0, -6.0, -2.0, -5.0]), -5.5) == pytest.approx(112.5)
    assert steps_to_reach(steps, np.array([1.0, 2.0, 3.0, 4.0]), 0.5) == 0.0  # at the first evaluation
    assert steps_to_reach(steps, np.array([-9.0, -8.0, -7.0, -6.0]), -5.5) is None  # never reached
    # the first crossing counts, not a later one after a dip
    assert steps_to_reach(steps, np.array([0.0, 20.0, 5.0, 20.0]), 10.0) == pytest.approx(50.0)


def _log(name, points):
    steps, returns = zip(*points, strict=True)
    return RunLog(name, np.array(steps, float), np.array(returns, float))


def test_learning_summary_uses_the_mean_curve_over_seeds():
    seeds = [_log(f"s{k}", points) for k, points in enumerate(SCRATCH_SEEDS)]
    curves = {"scratch": learning_curve("scratch", seeds),
              "fine-tuned": learning_curve("fine-tuned", [_log("c", FINETUNED_CURVE)])}
    s = learning_summary(curves)
    np.testing.assert_allclose(curves["scratch"].mean[[0, -1]], [-10.0, -5.0])
    np.testing.assert_allclose(curves["scratch"].spread[[0, -1]], [2.0, 1.0])
    assert s["threshold"] == pytest.approx(-5.5)
    assert s["curves"]["scratch"]["steps_to_threshold"] == pytest.approx(75.0)
    assert s["curves"]["fine-tuned"]["steps_to_threshold"] == pytest.approx(2.5 / 2.8 * 50)
    assert s["ratio_finetuned_to_scratch"] == pytest.approx(2.5 / 2.8 * 50 / 75)
    assert s["equal_budget"]["steps"] == 100 and s["equal_budget"]["fine-tuned"] == pytest.approx(-5.1)


def test_learning_summary_not_reached_and_without_scratch():
    low = {"scratch": learning_curve("scratch", [_log("a", SCRATCH_SEEDS[0])]),
           "fine-tuned": learning_curve("fine-tuned", [_log("b", [(0, -9.0), (100, -6.0)])])}
    s = learning_summary(low)
    assert s["curves"]["fine-tuned"]["steps_to_threshold"] is None and s["ratio_finetuned_to_scratch"] is None
    alone = learning_summary({"fine-tuned": low["fine-tuned"]})
    assert alone["threshold"] is None and "ratio_finetuned_to_scratch" not in alone


# ---------------------------------------------------------------- real tiny runs and their report


def write_curve(folder, points):
    """Replace the run's eval.csv by a synthetic learning curve (same columns)."""
    with open(folder / "eval.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "wall_s", "mean_return", "std_return", "mean_abs_heading_error_deg",
                    "mean_displacement_m"])
        w.writerows([step, 1.0, value, 0.0, 10.0, 0.01] for step, value in points)


def edit_config(folder, **changes):
    cfg = yaml.safe_load((folder / "config.yaml").read_text())
    for key, value in changes.items():
        cfg[key] = value if not isinstance(value, dict) else {**cfg.get(key, {}), **value}
    (folder / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A MuJoCo pretraining run and an LBM run from scratch (tiny grid), both real; copies of the LBM run
    stand in for a second scratch seed (seed 1 in its config) and for a transfer.finetune run
    (`finetune.init` in its config). The LBM runs get synthetic eval.csv files (SCRATCH_SEEDS,
    FINETUNED_CURVE), so that the threshold is crossed between evaluations."""
    root = tmp_path_factory.mktemp("compare")
    tiny = root / "tiny.yaml"
    tiny.write_text(yaml.safe_dump(TINY_SAC))
    mujoco, scratch, seed1, finetuned = (root / name for name in ("mujoco", "scratch", "seed1", "finetuned"))
    assert pretrain.main(["--sim", "mujoco", "--total-steps", "300", "--config", str(tiny),
                          "--out", str(mujoco)]) == 0
    lbm_flags = [arg for k, v in TINY_LBM.items() for arg in ("--lbm", f"{k}={v}")]
    assert pretrain.main(["--sim", "lbm", "--preset", "lbm", *lbm_flags, "--total-steps", "50",
                          "--config", str(tiny), "--out", str(scratch)]) == 0
    shutil.copytree(scratch, seed1)
    shutil.copytree(scratch, finetuned)
    edit_config(seed1, seed=1)
    edit_config(finetuned, finetune={"init": str(mujoco / "model.zip")})
    for folder, points in zip((scratch, seed1, finetuned), (*SCRATCH_SEEDS, FINETUNED_CURVE), strict=True):
        write_curve(folder, points)
    return {"pretrained": [mujoco], "scratch": [scratch, seed1], "finetuned": [finetuned]}


@pytest.fixture(scope="module")
def report(runs, tmp_path_factory):
    """transfer.compare on the runs: 1 direction x 1 trial; its printed output, report and metrics."""
    out = tmp_path_factory.mktemp("report") / "out"
    printed = io.StringIO()
    args = [arg for role, folders in runs.items() for arg in (f"--{role}", *map(str, folders))]
    with contextlib.redirect_stdout(printed):
        rc = main(args + ["--directions", "60", "--trials", "1", "--out", str(out)])
    assert rc == 0
    return {"out": out, "printed": printed.getvalue(), "md": (out / "report.md").read_text(),
            "doc": json.loads((out / "metrics.json").read_text())}


def labelled(rows):
    """{(metric label, method): cells} of a Table III-style table (the label only on a metric's first row)."""
    out, label = {}, None
    for row in rows:
        label = row[0] or label
        out[(label, row[1])] = row[2:]
    return out


def test_report_has_every_section_and_figure(report):
    md = report["md"]
    for heading in ("# Fidelity comparison", "## Summary", "## What was compared",
                    "## Fidelity settings and protocol", "## Table III, MuJoCo (low fidelity)",
                    "## Table III, LBM (high fidelity)", "## Zero-shot gap: LBM ÷ MuJoCo",
                    "## Learning in the LBM", "## Figures"):
        assert re.search(rf"^{re.escape(heading)}", md, re.M), heading
    figures = re.findall(r"^- `([\w.]+\.png)`", md, re.M)
    assert {"learning_curves.png", "gap.png", "fig4_timeseries_lbm.png", "fig5_directions_mujoco.png"} \
        <= set(figures)
    for name in figures:
        assert (report["out"] / name).stat().st_size > 10_000, name
    assert "`lattice=D2Q9`, `dx=0.04`" in md and "`smagorinsky=0.2`" in md  # the LBM runs' settings
    assert "not one of the --pretrained runs" not in md  # the fine-tuned run names the pretrained one
    assert set(report["doc"]["wall_s"]) == {"mujoco", "lbm"} and report["doc"]["wall_s"]["lbm"] > 0
    for line in ("[1/7] baseline in MuJoCo", "[4/7] pretrained s0 in LBM (high fidelity) (zero-shot)",
                 "[7/7] scratch s1 in LBM"):
        assert line in report["printed"]


def test_report_tables_agree_with_metrics_json(report):
    md, doc = report["md"], report["doc"]
    for sim, heading in (("mujoco", "## Table III, MuJoCo"), ("lbm", "## Table III, LBM")):
        table = labelled(table_after(md, heading))
        names = {"mujoco": ["baseline", "pretrained s0"],
                 "lbm": ["baseline", "pretrained s0", "fine-tuned s0", "scratch s0", "scratch s1"]}[sim]
        assert list(doc["evaluations"][sim]) == names
        for name in names:
            agg = doc["evaluations"][sim][name]["60"]["aggregate"]
            for key, label, digits in TABLE_ROWS:
                cell = f"{agg[key]['mean']:.{digits}f}±{agg[key]['sem']:.{digits}f}"
                assert table[(label, name)] == [cell], (sim, name, key)
    pooled = labelled(table_after(md, "## Table III, LBM (high fidelity), each role's runs pooled"))
    agg = doc["pooled"]["lbm"]["scratch"]["60"]
    assert agg["direction_error_deg"]["n"] == 2  # both scratch seeds
    assert pooled[("Steady-state direction error [deg]", "scratch")] == [
        f"{agg['direction_error_deg']['mean']:.1f}±{agg['direction_error_deg']['sem']:.1f}"]
    gap = labelled(table_after(md, "## Zero-shot gap"))
    assert set(doc["zero_shot_gap"]) == {"baseline", "pretrained"}
    for name, per_metric in doc["zero_shot_gap"].items():
        for key, label, _ in TABLE_ROWS:
            mj = doc["pooled"]["mujoco"][name]["60"][key]["mean"]
            lbm = doc["pooled"]["lbm"][name]["60"][key]["mean"]
            assert per_metric[key]["60"] == pytest.approx(lbm / mj)
            assert gap[(label, name)] == [f"{per_metric[key][c]:.2f}" for c in ("60", "all")]


def test_report_learning_numbers_agree_with_metrics_json(report):
    md, learn = report["md"], report["doc"]["learning"]
    assert learn["threshold"] == pytest.approx(-5.5)
    assert learn["curves"]["scratch"]["steps_to_threshold"] == pytest.approx(75.0)
    assert learn["curves"]["fine-tuned"]["steps_to_threshold"] == pytest.approx(2.5 / 2.8 * 50)
    assert learn["ratio_finetuned_to_scratch"] == pytest.approx(2.5 / 2.8 * 50 / 75)
    rows = {row[0]: row for row in table_after(md, "## Learning in the LBM")}
    assert rows["scratch"][1:3] == ["2", "3 / 3"]  # two seeds of three evaluations each
    assert learn["curves"]["scratch"]["evaluations_per_run"] == [3, 3]
    for label, c in learn["curves"].items():
        assert rows[label][3:] == [f"{c['final_step']:.0f}", f"{c['final_return']:.3f}",
                                   f"{c['steps_to_threshold']:.0f}"]
    assert f"fine-tuned ÷ scratch: {learn['ratio_finetuned_to_scratch']:.3f}" in md
    assert f"Threshold: {learn['threshold']:.3f}" in md
    summary = {row[0]: row[1:] for row in table_after(md, "## Summary")}
    err = report["doc"]["pooled"]["lbm"]["scratch"]["60"]["direction_error_deg"]["mean"]
    assert summary["scratch"] == ["–", f"{err:.1f}", "–", summary["scratch"][3]]


# ---------------------------------------------------------------- refusals, before anything is written


@pytest.fixture(scope="module")
def fake_runs(tmp_path_factory):
    """Run folders with an untrained SAC (right spaces, and one with a 12-value observation), no training."""
    from stable_baselines3 import SAC

    root = tmp_path_factory.mktemp("fake")

    class Other(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (12,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (5,), np.float32)

    def make(name, env, sim, options, **extra):
        folder = root / name
        folder.mkdir()
        SAC("MlpPolicy", env, buffer_size=10, learning_starts=0, seed=0, device="cpu",
            policy_kwargs={"net_arch": [8]}).save(folder / "model.zip")
        cfg = {"preset": "lbm", "seed": 0, "env": {"sim": sim, **options}, "total_steps": 100, **extra}
        (folder / "config.yaml").write_text(yaml.safe_dump(cfg))
        write_curve(folder, SCRATCH_SEEDS[0])
        return folder

    good = gym.make("FishFastStart-v0")
    noenv = make("noenv", good, "lbm", {})
    edit_config(noenv, env="lbm")
    return {"mujoco": make("mujoco", good, "mujoco", {}), "noenv": noenv,
            "scratch": make("scratch", good, "lbm", TINY_LBM),
            "finetuned": make("finetuned", good, "lbm", TINY_LBM, finetune={"init": "elsewhere/model.zip"}),
            "coarse": make("coarse", good, "lbm", {**TINY_LBM, "dx": 0.05}, finetune={"init": "x/model.zip"}),
            "mismatch": make("mismatch", Other(), "mujoco", {})}


@pytest.mark.parametrize("args, message", [
    ([], "no policy run given"),
    (["--scratch", "{mujoco}"], "trained in 'mujoco'"),
    (["--pretrained", "{scratch}"], "pass runs trained in the LBM with --finetuned or --scratch"),
    (["--finetuned", "{scratch}"], "no finetune.init"),
    (["--scratch", "{finetuned}"], "fine-tuned from elsewhere/model.zip"),
    (["--scratch", "{scratch}/nope"], "no such folder"),
    (["--scratch", "{scratch}", "{scratch}"], "given twice"),
    (["--scratch", "{noenv}"], "no `env` mapping"),
    (["--scratch", "{scratch}", "--finetuned", "{coarse}"], "'dx': 0.04"),
    (["--scratch", "{scratch}", "--lbm", "dx=0.02"], "--lbm sets the LBM options only"),
    (["--pretrained", "{mismatch}", "--lbm", "lattice=D2Q9", "--lbm", "dx=0.04", "--lbm", "window=[0.8,0.8]"],
     "observation space"),
    (["--pretrained", "{mujoco}", "--directions", "10:0:5"], "--directions"),
    (["--pretrained", "{mujoco}", "--trials", "0"], "--trials 0"),
])
def test_bad_input_exits_2_before_writing(fake_runs, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main([a.format(**fake_runs) for a in args] + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert not out.exists()


def test_disagreeing_options_name_both_sets(fake_runs, tmp_path, capsys):
    assert main(["--scratch", str(fake_runs["scratch"]), "--finetuned", str(fake_runs["coarse"]),
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(fake_runs["scratch"]) in err and str(fake_runs["coarse"]) in err
    assert "'dx': 0.04" in err and "'dx': 0.05" in err


def test_non_empty_out_refused_without_overwrite(fake_runs, tmp_path, capsys):
    (tmp_path / "used.txt").write_text("x")
    assert main(["--pretrained", str(fake_runs["mujoco"]), "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["used.txt"]
