"""transfer.results_page: the page's numbers are those of the comparisons' metrics.json (a synthetic one
whose answers are computable by hand), the paper's ratios are its Table III's, and bad input is refused."""

import json

import numpy as np
import pytest
from markdown_tables import table_after

from evaluation.metrics import METRIC_KEYS
from transfer.results_page import PAPER_TABLE3, TABLE3_DIRECTIONS, main

DIRECTIONS = [float(d) for d in TABLE3_DIRECTIONS]
# every metric: baseline 1, pretrained 2, fine-tuned 3 in every direction, except the fine-tuned direction
# error, 0.5 (better than the baseline's 1) at 30 and 45 deg and 4 elsewhere
LEVEL = {"baseline": 1.0, "pretrained": 2.0, "fine-tuned": 3.0}


def fine_tuned_error(direction: float) -> float:
    return 0.5 if direction in (30.0, 45.0) else 4.0


def aggregate(controller: str, key: str, direction: float) -> dict:
    value = LEVEL[controller]
    if controller == "fine-tuned" and key == "direction_error_deg":
        value = fine_tuned_error(direction)
    return {"mean": value, "std": 0.0, "sem": 0.0, "n": 1}


def compare_doc(directions, runs=("policies/p", "policies/f")) -> dict:
    roles = {"mujoco": ("baseline", "pretrained"), "lbm": ("baseline", "pretrained", "fine-tuned")}
    return {
        "runs": [{"role": role, "folder": str(folder)} for role, folder in zip(("pretrained", "fine-tuned"),
                                                                               runs, strict=True)],
        "fidelities": {"mujoco": {"options": {}}, "lbm": {"options": {"resolution": "refined"}}},
        "protocol": {"directions_deg": directions, "trials": 5, "seed": 0, "heading_jitter_deg": 2.0,
                     "steady_window_s": 0.2},
        "wall_s": {"mujoco": 60.0, "lbm": 540.0},
        "pooled": {sim: {ctl: {f"{d:g}": {key: aggregate(ctl, key, d) for key in METRIC_KEYS}
                               for d in directions} for ctl in ctls} for sim, ctls in roles.items()},
    }


def write_compare(folder, directions=DIRECTIONS, runs=("policies/p", "policies/f")):
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps(compare_doc(directions, runs)))
    (folder / "fig5_directions_lbm.png").write_bytes(b"png")
    return folder


def test_the_page_carries_the_comparisons_numbers(tmp_path):
    policy = tmp_path / "policy"  # a shipped policy's provenance: its training compute
    policy.mkdir()
    (policy / "provenance.yaml").write_text("env_steps: 20000\nwall_time_s: 7200\n")
    arm = write_compare(tmp_path / "results" / "protocol_a", runs=(policy, tmp_path / "not_shipped"))
    out = tmp_path / "results.md"
    assert main(["--arm", f"A={arm}", "--out", str(out)]) == 0
    md = out.read_text()
    assert "evaluation wall time 10 min in all" in md and "`{\"resolution\": \"refined\"}`" in md
    summary = {row[1]: row[2:] for row in table_after(md, "## Summary")}
    assert summary["MuJoCo, baseline"][0] == "1.0" and summary["LBM, pretrained (zero-shot)"][2] == "2.00"
    mean_error = np.mean([fine_tuned_error(d) for d in DIRECTIONS])
    assert summary["LBM, fine-tuned"][0] == f"{mean_error:.1f}"
    assert ("- A: moved into the LBM zero-shot, the pretrained policy's displacement goes 2.00 → 2.00 BL "
            "and its direction error 2.0 → 2.0°; fine-tuning in the LBM takes them to 3.00 BL and "
            f"{mean_error:.1f}° (the baseline in the LBM: 1.00 BL, 1.0°).") in md
    ratios = {row[0]: row[1:] for row in table_after(md, "## Ours ÷ baseline")}
    ours, theirs = (np.array(v) for v in PAPER_TABLE3["stage1_max_speed_bl_s"])
    assert ratios["Stage I max speed [BL/s]"] == [f"{np.mean(ours / theirs):.2f}", "2.00", "2.00", "3.00"]
    wins = table_after(md, "## Fine-tuned against the baseline")
    assert wins[0] == ["30°", "**0.5 / 1.0**", "**3.00 / 1.00**"] and wins[2][1] == "4.0 / 1.0"
    assert "A: direction error in 2, displacement in 7 of 7 directions" in md
    assert "](results/protocol_a/fig5_directions_lbm.png)" in md  # relative to the page
    assert f"| `{policy}` | 20,000 | 120 |" in md and "not_shipped" not in md.split("## Compute")[1]
    assert "- A, LBM, fine-tuned: Stage I max speed 3.00–3.00 BL/s" in md
    assert "max acc. along goal at 60° 3.0 BL/s², direction error 0.5–4.0°" in md


def test_the_finer_lbm_stands_beside_the_lbm_rows(tmp_path):
    """A evaluation.evaluate folder of the arm's controllers in a finer LBM: its numbers beside the arm's."""
    tuned = tmp_path / "tuned"
    arm = write_compare(tmp_path / "a", runs=(tmp_path / "pre", tuned))
    finer = tmp_path / "finer"
    finer.mkdir()
    controllers = {"baseline": {"displacement_bl": 1.25}, "tuned/model": {"displacement_bl": 3.5}}
    doc = {"protocol": {"sim": "lbm", "fidelity": {"sim": "lbm", "resolution": "refined2"}, "trials": 1,
                        "wall_s": 600.0,
                        "controllers": {"baseline": "baseline", "tuned/model": str(tuned / "model.zip")}},
           "controllers": {name: {"60": {"aggregate": {k: {"mean": values.get(k, 1.0)} for k in METRIC_KEYS}}}
                           for name, values in controllers.items()}}
    (finer / "metrics.json").write_text(json.dumps(doc))
    out = tmp_path / "page.md"
    assert main(["--arm", f"A={arm}", "--finer", f"A={finer}", "--out", str(out)]) == 0
    rows = {(row[1], row[2]): row[3:] for row in table_after(out.read_text(), "## Resolution error bar")}
    assert rows["fine-tuned", "60°"] == ["4.0 → 1.0 (-3.0)", "3.00 → 3.50 (+0.50)", "3.00 → 1.00 (-2.00)"]
    assert rows["baseline", "60°"][1] == "1.00 → 1.25 (+0.25)"
    assert main(["--arm", f"A={arm}", "--finer", f"B={finer}", "--out", str(out)]) == 2  # no arm B


def test_the_full_circle_table(tmp_path):
    """A full-circle evaluation: per controller the mean and worst direction error over its directions."""
    arm, circle = write_compare(tmp_path / "a"), tmp_path / "circle"
    circle.mkdir()
    errors = {"-90": 10.0, "0": 4.0, "90": 16.0}
    doc = {"protocol": {"sim": "mujoco"}, "controllers": {"baseline": {
        d: {"aggregate": {k: {"mean": errors[d] if k == "direction_error_deg" else 0.5} for k in METRIC_KEYS}}
        for d in errors}}}
    (circle / "metrics.json").write_text(json.dumps(doc))
    out = tmp_path / "page.md"
    assert main(["--arm", f"A={arm}", "--circle", f"A={circle}", "--out", str(out)]) == 0
    rows = table_after(out.read_text(), "## The full circle")
    assert rows == [["A", "baseline", "3", "10.0", "16.0", "0.5", "0.50"]]
    assert main(["--arm", f"A={arm}", "--circle", str(circle), "--out", str(out)]) == 2  # no LABEL=


def test_the_bang_bang_reference(tmp_path):
    arm, strokes = write_compare(tmp_path / "a"), tmp_path / "bb"
    strokes.mkdir()
    values = {"max_speed_bl_s": 0.84, "max_forward_speed_bl_s": 0.8, "max_accel_bl_s2": 12.0,
              "max_yaw_rate_deg_s": 765.0}
    best = {k: {"value": v, "switch_s": 0.2} for k, v in values.items()}
    (strokes / "bang_bang.json").write_text(json.dumps({"fidelity": {"sim": "mujoco"}, "best": best}))
    out = tmp_path / "page.md"
    assert main(["--arm", f"A={arm}", "--bang-bang", f"MuJoCo={strokes}", "--out", str(out)]) == 0
    row = table_after(out.read_text(), "## A bang-bang reference")[0]
    assert row == ['MuJoCo (`{"sim": "mujoco"}`)', "0.84 (0.2 s)", "0.80 (0.2 s)", "12.00 (0.2 s)",
                   "765.00 (0.2 s)"]
    assert main(["--arm", f"A={arm}", "--bang-bang", f"MuJoCo={tmp_path}", "--out", str(out)]) == 2


def test_a_protocol_without_the_papers_directions_says_so(tmp_path):
    arm = write_compare(tmp_path / "a", [60.0, 150.0])
    out = tmp_path / "page.md"
    assert main(["--arm", f"A={arm}", "--out", str(out)]) == 0
    assert "lacks the paper's directions [30, 45, 90, 120, 135]" in out.read_text()


def test_bad_arms_are_refused_before_writing(tmp_path, capsys):
    out = tmp_path / "page.md"
    assert main(["--arm", str(tmp_path), "--out", str(out)]) == 2
    assert "use LABEL=DIR" in capsys.readouterr().err
    assert main(["--arm", f"A={tmp_path / 'none'}", "--out", str(out)]) == 2
    assert "run python -m transfer.compare" in capsys.readouterr().err
    a, b = write_compare(tmp_path / "a"), write_compare(tmp_path / "b", [60.0])
    assert main(["--arm", f"A={a}", "--arm", f"B={b}", "--out", str(out)]) == 2
    assert "different protocols" in capsys.readouterr().err
    assert main(["--arm", f"A={a}", "--flow", str(tmp_path / "no.png"), "--out", str(out)]) == 2
    assert not out.exists()
    with pytest.raises(SystemExit):
        main(["--out", str(out)])  # --arm is required
