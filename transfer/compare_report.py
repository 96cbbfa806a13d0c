"""Numbers and text of the `transfer.compare` report: zero-shot gap, LBM learning curves, report.md.

- zero-shot gap: per controller run in both fidelities and per metric, the LBM mean over trials divided by
  the MuJoCo mean, per direction and over all directions pooled ("all"); None where the MuJoCo mean is 0.
- learning curves: the evaluation return of eval.csv (mean over the run's evaluation directions) against
  LBM env steps; with several runs (seeds) their mean ± 1 std on a common step grid (`evaluation.curves`).
- threshold: final − 0.1·|final| of the from-scratch mean curve's last evaluation ("90 % of the final
  return", also for negative returns); steps to reach it: the first crossing of the mean curve, linear
  between the two evaluations around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluation.curves import RunLog, curve
from evaluation.results import TABLE_ROWS, TrialResult, by_controller_direction, direction_key, table_markdown

THRESHOLD_FRACTION = 0.1  # threshold = final - 0.1 |final|
SIM_SHORT = {"mujoco": "MuJoCo", "lbm": "LBM"}
SIM_LABELS = {"mujoco": "MuJoCo (low fidelity)", "lbm": "LBM (high fidelity)"}
SUMMARY_ROWS = (("direction_error_deg", "direction error [deg]", 1),
                ("displacement_bl", "displacement [BL]", 2))


def _mean(results: list[TrialResult], key: str) -> float:
    return float(np.mean([r.metrics[key] for r in results]))


def _ratio(num: float, den: float) -> float | None:
    return num / den if den != 0 else None


def zero_shot_gap(mujoco: list[TrialResult], lbm: list[TrialResult]) -> dict:
    """{controller: {metric: {"60": LBM ÷ MuJoCo, ..., "all": ...}}} for the controllers run in both."""
    low, high = by_controller_direction(mujoco), by_controller_direction(lbm)
    out = {}
    for name in (n for n in low if n in high):
        cells = {direction_key(d): (rs, high[name][d]) for d, rs in low[name].items() if d in high[name]}
        cells["all"] = tuple([r for rs in fid[name].values() for r in rs] for fid in (low, high))
        out[name] = {key: {col: _ratio(_mean(b, key), _mean(a, key)) for col, (a, b) in cells.items()}
                     for key, _, _ in TABLE_ROWS}
    return out


@dataclass(frozen=True)
class LearningCurve:
    """Evaluation return against LBM env steps: mean and spread (±1 std, 0 for one run) over the runs."""

    label: str
    runs: list[RunLog]
    steps: np.ndarray
    mean: np.ndarray
    spread: np.ndarray


def learning_curve(label: str, runs: list[RunLog]) -> LearningCurve:
    """The mean curve of `runs` (eval.csv logs, one per seed), unsmoothed, up to the shortest run."""
    steps, mean, spread = curve(runs, window=1)
    return LearningCurve(label, runs, steps, mean, spread)


def threshold(final: float) -> float:
    """"90 % of `final`" that also works for negative returns: final − 0.1·|final|."""
    return final - THRESHOLD_FRACTION * abs(final)


def steps_to_reach(steps: np.ndarray, values: np.ndarray, level: float) -> float | None:
    """First step at which `values` (sampled at `steps`) reaches `level`, linear between the samples around
    the crossing; the first step if already there; None if never reached."""
    above = np.flatnonzero(values >= level)
    if not above.size:
        return None
    i = int(above[0])
    if i == 0:
        return float(steps[0])
    s0, s1, v0, v1 = steps[i - 1], steps[i], values[i - 1], values[i]
    return float(s0 + (level - v0) / (v1 - v0) * (s1 - s0))


def _curve_record(c: LearningCurve, level: float | None) -> dict:
    reached = steps_to_reach(c.steps, c.mean, level) if level is not None else None
    return {"runs": [r.name for r in c.runs], "evaluations_per_run": [len(r.steps) for r in c.runs],
            "steps": c.steps.tolist(), "mean_return": c.mean.tolist(),
            "std_return": c.spread.tolist(), "final_step": float(c.steps[-1]),
            "final_return": float(c.mean[-1]), "steps_to_threshold": reached,
            "by_first_evaluation": reached is not None and reached == float(c.steps[0])}


def learning_summary(curves: dict[str, LearningCurve], scratch: str = "scratch",
                     finetuned: str = "fine-tuned") -> dict:
    """Per curve its record; the threshold from the `scratch` curve; the `finetuned` ÷ `scratch` ratio of
    the steps to reach it (None if the fine-tuned curve does not reach it, or scratch is there at step 0);
    the two mean returns at their common last step ("equal_budget")."""
    level = threshold(float(curves[scratch].mean[-1])) if scratch in curves else None
    out = {"threshold_rule": f"final - {THRESHOLD_FRACTION:g}*|final| of the {scratch} mean curve",
           "threshold": level, "curves": {k: _curve_record(c, level) for k, c in curves.items()}}
    if finetuned in curves and scratch in curves:
        ft, sc = (out["curves"][k]["steps_to_threshold"] for k in (finetuned, scratch))
        out["ratio_finetuned_to_scratch"] = ft / sc if ft is not None and sc else None
        budget = min(curves[finetuned].steps[-1], curves[scratch].steps[-1])
        out["equal_budget"] = {"steps": float(budget), **{
            k: float(np.interp(budget, curves[k].steps, curves[k].mean)) for k in (finetuned, scratch)}}
    return out


# ---------------------------------------------------------------- report.md


def _options(options: dict) -> str:
    return ", ".join(f"`{k}={v}`" for k, v in options.items()) if options else "the env's defaults"


def _steps(x: float | None) -> str:
    return "not reached" if x is None else f"{x:.0f}"


def _ratio_cell(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def _ratio_text(learn: dict) -> str:
    ratio, ft = learn["ratio_finetuned_to_scratch"], learn["curves"]["fine-tuned"]
    if ratio is not None:
        return f"**LBM steps to the threshold, fine-tuned ÷ scratch: {ratio:.3f}.**"
    if ft["steps_to_threshold"] is None:
        return (f"**LBM steps to the threshold, fine-tuned ÷ scratch: none**: the fine-tuned curve did not "
                f"reach the threshold in its {ft['final_step']:.0f} LBM steps.")
    return "**LBM steps to the threshold, fine-tuned ÷ scratch: none**: scratch was there at step 0."


def summary_section(doc: dict) -> list[str]:
    """Per controller (runs pooled): two headline metrics in each fidelity, mean over the directions."""
    pooled = doc["pooled"]
    names = list(dict.fromkeys(name for per in pooled.values() for name in per))
    cols = [(key, sim, digits) for key, _, digits in SUMMARY_ROWS for sim in pooled]
    header = " | ".join(f"{SIM_SHORT[sim]}: {label}" for _, label, _ in SUMMARY_ROWS for sim in pooled)
    lines = ["## Summary", "",
             "Mean over the directions of the per-direction means (the runs of a role pooled): steady-state "
             "direction error and displacement along the goal, as in Table III.", "",
             f"| Controller | {header} |", "|---|" + "---:|" * len(cols)]
    for name in names:
        cells = [f"{np.mean([a[key]['mean'] for a in pooled[sim][name].values()]):.{digits}f}"
                 if name in pooled[sim] else "–" for key, sim, digits in cols]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    learn = doc["learning"]
    if learn is not None and "ratio_finetuned_to_scratch" in learn:
        lines += ["", _ratio_text(learn) + " (section Learning in the LBM)"]
    return lines + [""]


def runs_section(doc: dict) -> list[str]:
    lines = ["## What was compared", "",
             "| Role | Name in the tables | Run folder | Seed | Trained in | Training env steps "
             "| Fine-tuned from |", "|---|---|---|---:|---|---:|---|"]
    for run in doc["runs"]:
        init = run.get("init") or "–"
        if run.get("init") and not run["init_among_pretrained"]:
            init += " (not one of the --pretrained runs)"
        lines.append(f"| {run['role']} | {run['name']} | `{run['folder']}` | {run['seed']} | {run['sim']} | "
                     f"{run['total_steps']} | {init} |")
    lines += ["", "The baseline is the calibrated C-start of `models/baseline.yaml`, run in both fidelities; "
              "the pretrained policies run in MuJoCo and zero-shot (no LBM training) in the LBM; the "
              "fine-tuned and from-scratch policies run in the LBM."]
    return lines + [f"- {note}" for note in doc["omitted"]] + [""]


def settings_section(doc: dict) -> list[str]:
    p = doc["protocol"]
    lines = ["## Fidelity settings and protocol", ""]
    lines += [f"- {SIM_LABELS[sim]}: {_options(f['options'])} ({f['source']})"
              for sim, f in doc["fidelities"].items()]
    directions = ", ".join(f"{d:g}°" for d in p["directions_deg"])
    lines += ["", f"Protocol (`evaluation.results.run_protocol`, as `evaluation.evaluate`): directions "
              f"{directions}, {p['trials']} trial(s) per direction, seed {p['seed']}, initial heading +x ± "
              f"{p['heading_jitter_deg']:g}°, 1 s episodes; metric definitions in {p['definitions']}.", ""]
    return lines


def tables_section(results: dict[str, list[TrialResult]], pooled: dict[str, list[TrialResult]] | None,
                   trials: int) -> list[str]:
    """Table III per fidelity (one row per run), then the same with each role's runs pooled if given."""
    lines = []  # table_markdown's "# title" becomes a "## title" section
    for sim, rs in results.items():
        title = f"Table III, {SIM_LABELS[sim]}, {trials} trial(s) per direction"
        lines.append("#" + table_markdown(rs, title))
    for sim, rs in (pooled or {}).items():
        title = f"Table III, {SIM_LABELS[sim]}, each role's runs pooled (mean ± SEM over all their trials)"
        lines.append("#" + table_markdown(rs, title))
    return lines


def gap_section(doc: dict) -> list[str]:
    cols = [direction_key(d) for d in doc["protocol"]["directions_deg"]] + ["all"]
    lines = ["## Zero-shot gap: LBM ÷ MuJoCo", "",
             "Each metric's mean over trials in the LBM divided by its mean in MuJoCo, for the same "
             "controller (the pretrained runs pooled); `all` pools every direction's trials. 1 = no gap; "
             "> 1 the LBM value is larger; < 0 the metric changed sign (e.g. the fish moved away from the "
             "goal in one fidelity); n/a where the MuJoCo mean is 0. The values are in the tables above.", "",
             "| Kinematic variable | Method | " + " | ".join(c if c == "all" else f"{c}°" for c in cols)
             + " |", "|---|---|" + "---:|" * len(cols)]
    for key, label, _ in TABLE_ROWS:
        for name, per_metric in doc["zero_shot_gap"].items():
            lines.append(f"| {label} | {name} | "
                         + " | ".join(_ratio_cell(per_metric[key].get(c)) for c in cols) + " |")
            label = ""
    return lines + [""]


def learning_section(doc: dict) -> list[str]:
    learn = doc["learning"]
    lines = ["## Learning in the LBM", ""]
    if learn is None:
        return lines + ["No --finetuned or --scratch runs: no learning curves.", ""]
    lines += ["Evaluation return (eval.csv: deterministic episodes towards the run's evaluation directions, "
              "mean over them) against LBM env steps (a fine-tuned run counts from 0), mean ± 1 std over the "
              "runs (seeds), up to the shortest run: `learning_curves.png`.", ""]
    if learn["threshold"] is None:
        lines += ["No --scratch runs: no threshold, no steps-to-90 % ratio.", ""]
    else:
        final = learn["curves"]["scratch"]["final_return"]
        lines += [f"Threshold: {learn['threshold']:.3f} = final − {THRESHOLD_FRACTION:g}·|final| of the "
                  f"from-scratch mean curve (final return {final:.3f}): 90 % of it for a positive return, "
                  "within 10 % of it for a negative one. Steps to reach it: the first crossing of the mean "
                  "curve, linear between the two evaluations around it.", ""]
    lines += ["| Curve | Runs | Evaluations per run | Final LBM step | Final return "
              "| LBM steps to the threshold |",
              "|---|---:|---:|---:|---:|---:|"]
    for label, c in learn["curves"].items():
        reach = _steps(c["steps_to_threshold"]) if learn["threshold"] is not None else "–"
        if c["by_first_evaluation"] and c["steps_to_threshold"] > 0:
            reach += " (already at the first evaluation: at most this)"
        evaluations = " / ".join(str(n) for n in c["evaluations_per_run"])
        lines.append(f"| {label} | {len(c['runs'])} | {evaluations} | {c['final_step']:.0f} | "
                     f"{c['final_return']:.3f} | {reach} |")
    lines.append("")
    if "ratio_finetuned_to_scratch" in learn:
        budget = learn["equal_budget"]
        lines += [_ratio_text(learn), "",
                  f"At equal LBM budget ({budget['steps']:.0f} steps), mean evaluation return: fine-tuned "
                  f"{budget['fine-tuned']:.3f}, scratch {budget['scratch']:.3f}.", ""]
    return lines


def report_markdown(doc: dict, results: dict[str, list[TrialResult]],
                    pooled: dict[str, list[TrialResult]] | None, figures: list[tuple[str, str]]) -> str:
    """report.md from the metrics document, the per-run results per fidelity (and pooled ones, shown when
    a role has several runs) and the (file, caption) list of the figures."""
    lines = ["# Fidelity comparison: baseline, pretrained, fine-tuned and from-scratch policies", "",
             f"Written {doc['written_utc']} by `{doc['command']}`. Numbers: `metrics.json`.", ""]
    lines += summary_section(doc) + runs_section(doc) + settings_section(doc)
    lines += tables_section(results, pooled, doc["protocol"]["trials"])
    lines += gap_section(doc) + learning_section(doc)
    lines += ["## Figures", ""] + [f"- `{name}`: {caption}" for name, caption in figures]
    return "\n".join(lines) + "\n"
