"""docs/results.md from the evaluations `make results` runs: every number on the page comes from them.

    python -m transfer.results_page --arm plain=docs/results/protocol_plain \\
        --arm "calibrated + randomized=docs/results/protocol_calib_rand" \\
        [--finer LABEL=DIR ...] [--circle LABEL=DIR ...] [--bang-bang LABEL=DIR ...]
        [--flow docs/figures/results_fig6_45deg.png] [--out docs/results.md]

Inputs: per arm a `transfer.compare` folder (--arm: the protocol in both fidelities), optionally the same
controllers in a finer LBM (--finer: a `evaluation.evaluate --sim lbm` folder, the resolution error bar), a
full-circle evaluation (--circle: `evaluation.evaluate`), and per fidelity a `evaluation.bang_bang` folder
(--bang-bang). The page: what ran, the summary per arm and fidelity (means over the directions) and what
it says, ours ÷ baseline beside the paper's Table III ratios, the directions where the fine-tuned policy
beats the baseline in the LBM, the resolution error bar, the full circle, the paper's headline numbers
beside ours, the bang-bang reference, the compute, and the figures (paths relative to the page). Pooled
means of the compare reports (`pooled` in their metrics.json); definitions in docs/evaluation.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from evaluation.cli import UsageError, fail
from evaluation.results import TABLE_ROWS

# the paper's Table III (ours / Su et al.'s baseline) at its seven directions: means of 5 trials
TABLE3_DIRECTIONS = (30, 45, 60, 90, 120, 135, 150)
PAPER_TABLE3 = {
    "max_angular_velocity_deg_s": (
        (707.5, 765.1, 691.0, 665.1, 771.5, 525.3, 681.2),
        (684.1, 690.7, 699.1, 518.7, 489.0, 467.9, 433.6),
    ),
    "max_accel_goal_bl_s2": (
        (26.3, 30.1, 33.5, 27.4, 22.7, 20.6, 17.4),
        (22.6, 20.8, 21.3, 12.6, 7.6, 5.3, 8.5),
    ),
    "stage1_duration_s": (
        (0.140, 0.180, 0.224, 0.240, 0.280, 0.328, 0.336),
        (0.140, 0.180, 0.200, 0.240, 0.300, 0.332, 0.396),
    ),
    "stage1_max_speed_bl_s": ((1.4, 1.5, 1.7, 1.6, 1.5, 1.6, 1.3), (0.5, 0.7, 0.7, 0.7, 0.4, 0.3, 0.3)),
}


def _rows(*keys: str) -> tuple[tuple[str, str, int], ...]:
    """(key, label, digits) of evaluation.results.TABLE_ROWS for these metric keys, in this order."""
    rows = {row[0]: row for row in TABLE_ROWS}
    return tuple(rows[key] for key in keys)


SUMMARY = _rows(
    "direction_error_deg",
    "mean_velocity_direction_error_deg",
    "displacement_bl",
    "max_forward_speed_bl_s",
    "stage1_max_speed_bl_s",
    "max_accel_goal_bl_s2",
)
RATIOS = _rows(
    "max_angular_velocity_deg_s", "max_accel_goal_bl_s2", "stage1_duration_s", "stage1_max_speed_bl_s"
)
RESOLUTION_KEYS = _rows("direction_error_deg", "displacement_bl", "max_forward_speed_bl_s")
# (fidelity, controller) rows of an arm, in page order
ROWS = (
    ("mujoco", "baseline"),
    ("mujoco", "pretrained"),
    ("lbm", "baseline"),
    ("lbm", "pretrained"),
    ("lbm", "fine-tuned"),
)
ROW_LABELS = {
    ("mujoco", "baseline"): "MuJoCo, baseline",
    ("mujoco", "pretrained"): "MuJoCo, pretrained",
    ("lbm", "baseline"): "LBM, baseline",
    ("lbm", "pretrained"): "LBM, pretrained (zero-shot)",
    ("lbm", "fine-tuned"): "LBM, fine-tuned",
}


def read_labelled(spec: str, flag: str, name: str, tool: str) -> tuple[str, Path, dict]:
    """`LABEL=DIR` of a `tool` output folder -> (label, folder, its JSON file `name`)."""
    label, sep, folder = spec.partition("=")
    path = Path(folder) / name
    if not sep or not label or not path.is_file():
        raise UsageError(
            f"{flag} {spec!r}: use LABEL=DIR, DIR a {tool} output folder with its {name} (run "
            f"python -m {tool} ... --out DIR first)"
        )
    return label, Path(folder), json.loads(path.read_text())


@dataclass(frozen=True)
class Arm:
    """One arm's `transfer.compare` output folder and its metrics.json."""

    label: str
    folder: Path
    doc: dict

    @classmethod
    def read(cls, spec: str) -> Arm:
        label, folder, doc = read_labelled(spec, "--arm", "metrics.json", "transfer.compare")
        path = folder / "metrics.json"
        if "pooled" not in doc or "protocol" not in doc:
            raise UsageError(f"{path} is not a transfer.compare metrics.json (no pooled / protocol)")
        return cls(label, folder, doc)

    def has(self, sim: str, controller: str) -> bool:
        return controller in self.doc["pooled"].get(sim, {})

    def values(self, sim: str, controller: str, key: str, directions=None) -> np.ndarray:
        """Per-direction means of one metric (all directions of the protocol unless given)."""
        per_dir = self.doc["pooled"][sim][controller]
        names = [f"{d:g}" for d in directions] if directions is not None else list(per_dir)
        return np.array([per_dir[name][key]["mean"] for name in names])

    def ratio(self, sim: str, controller: str, key: str) -> float:
        """Mean over the paper's directions of ours ÷ baseline (per-direction means), as the paper's."""
        ours = self.values(sim, controller, key, TABLE3_DIRECTIONS)
        return float(np.mean(ours / self.values(sim, "baseline", key, TABLE3_DIRECTIONS)))


def evaluation_wall_s(arms: list[Arm]) -> float:
    """Wall time of the arms' comparisons (both fidelities)."""
    return sum(sum(a.doc.get("wall_s", {}).values()) for a in arms)


def paper_ratio(key: str) -> float:
    ours, baseline = (np.array(v) for v in PAPER_TABLE3[key])
    return float(np.mean(ours / baseline))


def header(arms: list[Arm], command: str, out: Path) -> list[str]:
    protocol = arms[0].doc["protocol"]
    dirs = protocol["directions_deg"]
    lbm = arms[0].doc["fidelities"]["lbm"]["options"]
    wall = evaluation_wall_s(arms)
    lines = [
        "# Results: the paper's experiments in both fidelities",
        "",
        f"Written by `{command}` from the `transfer.compare` runs below (`make results` runs them from the "
        "shipped policies in `policies/`, no training). Protocol: directions "
        f"{dirs[0]:g}°–{dirs[-1]:g}° ({len(dirs)}), {protocol['trials']} trials each, "
        f"seed {protocol['seed']}, "
        f"start heading +x ± {protocol['heading_jitter_deg']:g}°, {protocol['steady_window_s']:g} s steady "
        f"window; LBM options `{json.dumps(lbm)}`; evaluation wall time {wall / 60:.0f} min in all. "
        "Definitions: docs/evaluation.md; full per-direction tables in each arm's report.md. Rerun by the "
        "code that wrote them, every number here comes back bit for bit; how far a later change of the LBM "
        "code at fp32 round-off moves the LBM rows: docs/evaluation.md, Reproducibility.",
        "",
    ]
    for arm in arms:
        runs = ", ".join(f"{r['role']} `{r['folder']}`" for r in arm.doc["runs"])
        report = arm.folder / "report.md"
        lines.append(f"- **{arm.label}**: [{report}]({_relative(report, out)}) ({runs})")
    return [*lines, ""]


def summary_table(arms: list[Arm]) -> list[str]:
    lines = [
        "## Summary",
        "",
        "Means over the directions of the per-direction means (runs pooled).",
        "",
        "| arm | fidelity, controller | " + " | ".join(label for _, label, _ in SUMMARY) + " |",
        "|---|---|" + "---:|" * len(SUMMARY),
    ]
    for arm in arms:
        for sim, ctl in ROWS:
            if arm.has(sim, ctl):
                cells = [f"{np.mean(arm.values(sim, ctl, key)):.{digits}f}" for key, _, digits in SUMMARY]
                lines.append(f"| {arm.label} | {ROW_LABELS[sim, ctl]} | " + " | ".join(cells) + " |")
    return [*lines, "", *readings(arms), ""]


def readings(arms: list[Arm]) -> list[str]:
    """What the summary says, per arm: the fidelity gap zero-shot and what fine-tuning changed."""

    def mean(arm, sim, ctl, key):
        return np.mean(arm.values(sim, ctl, key))

    lines = []
    for arm in arms:
        if not (arm.has("mujoco", "pretrained") and arm.has("lbm", "pretrained")):
            continue
        text = (
            f"{arm.label}: moved into the LBM zero-shot, the pretrained policy's displacement goes "
            f"{mean(arm, 'mujoco', 'pretrained', 'displacement_bl'):.2f} → "
            f"{mean(arm, 'lbm', 'pretrained', 'displacement_bl'):.2f} BL and its direction error "
            f"{mean(arm, 'mujoco', 'pretrained', 'direction_error_deg'):.1f} → "
            f"{mean(arm, 'lbm', 'pretrained', 'direction_error_deg'):.1f}°"
        )
        if arm.has("lbm", "fine-tuned"):
            text += (
                f"; fine-tuning in the LBM takes them to "
                f"{mean(arm, 'lbm', 'fine-tuned', 'displacement_bl'):.2f} BL and "
                f"{mean(arm, 'lbm', 'fine-tuned', 'direction_error_deg'):.1f}°"
            )
        lines.append(
            f"- {text} (the baseline in the LBM: {mean(arm, 'lbm', 'baseline', 'displacement_bl'):.2f} BL, "
            f"{mean(arm, 'lbm', 'baseline', 'direction_error_deg'):.1f}°)."
        )
    return lines


def ratio_table(arms: list[Arm]) -> list[str]:
    dirs = ", ".join(f"{d}°" for d in TABLE3_DIRECTIONS)
    title = ["## Ours ÷ baseline, beside the paper's Table III", ""]
    missing = [d for d in TABLE3_DIRECTIONS if d not in arms[0].doc["protocol"]["directions_deg"]]
    if missing:
        return [
            *title,
            f"Not computed: the protocol lacks the paper's directions {missing} (run the "
            "comparisons with --directions 15:165:15).",
            "",
        ]
    cols = [(arm, sim, ctl) for arm in arms for sim, ctl in ROWS if ctl != "baseline" and arm.has(sim, ctl)]
    lines = [
        *title,
        f"Mean over the paper's directions ({dirs}) of policy ÷ baseline, each in its own fidelity.",
        "",
        "| metric | paper (CFD) | " + " | ".join(f"{a.label}: {ROW_LABELS[s, c]}" for a, s, c in cols) + " |",
        "|---|---:|" + "---:|" * len(cols),
    ]
    for key, label, _ in RATIOS:
        cells = [f"{a.ratio(s, c, key):.2f}" for a, s, c in cols]
        lines.append(f"| {label} | {paper_ratio(key):.2f} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def wins_table(arms: list[Arm]) -> list[str]:
    arms = [a for a in arms if a.has("lbm", "fine-tuned")]
    if not arms:
        return []
    dirs = arms[0].doc["protocol"]["directions_deg"]
    lines = [
        "## Fine-tuned against the baseline in the LBM, per direction",
        "",
        "Direction error [deg] and displacement along the goal [BL], fine-tuned / baseline; **bold**: the "
        "fine-tuned policy is better.",
        "",
        "| direction | "
        + " | ".join(f"{a.label}: direction error | {a.label}: displacement" for a in arms)
        + " |",
        "|---:|" + "---:|" * (2 * len(arms)),
    ]
    for i, d in enumerate(dirs):
        cells = []
        for arm in arms:
            for key, better in (("direction_error_deg", np.less), ("displacement_bl", np.greater)):
                ft, base = arm.values("lbm", "fine-tuned", key)[i], arm.values("lbm", "baseline", key)[i]
                text = f"{ft:.2f} / {base:.2f}" if key == "displacement_bl" else f"{ft:.1f} / {base:.1f}"
                cells.append(f"**{text}**" if better(ft, base) else text)
        lines.append(f"| {d:g}° | " + " | ".join(cells) + " |")
    counts = ", ".join(
        f"{a.label}: direction error in {_wins(a, 'direction_error_deg', np.less)}, "
        f"displacement in {_wins(a, 'displacement_bl', np.greater)} of {len(dirs)} directions"
        for a in arms
    )
    return [*lines, "", f"Fine-tuned better than the baseline: {counts}.", ""]


def _wins(arm: Arm, key: str, better) -> int:
    return int(np.sum(better(arm.values("lbm", "fine-tuned", key), arm.values("lbm", "baseline", key))))


def _span(arm: Arm, sim: str, ctl: str, key: str) -> str:
    v = arm.values(sim, ctl, key)
    return f"{v.min():.2f}–{v.max():.2f}"


def _at(arm: Arm, sim: str, ctl: str, key: str, direction: float) -> str:
    return f"{arm.values(sim, ctl, key, [direction])[0]:.1f}"


@dataclass(frozen=True)
class Finer:
    """An arm's controllers evaluated in a finer LBM (a `evaluation.evaluate` folder): the resolution error
    bar of its LBM rows."""

    label: str
    doc: dict

    @classmethod
    def read(cls, spec: str) -> Finer:
        label, folder, doc = read_labelled(spec, "--finer", "metrics.json", "evaluation.evaluate")
        if doc.get("protocol", {}).get("sim") != "lbm":
            raise UsageError(
                f"--finer {spec!r}: {folder} is not an LBM evaluation (evaluation.evaluate --sim lbm)"
            )
        return cls(label, doc)

    def roles(self, arm: Arm) -> dict[str, str]:
        """{its controller name: the arm's row label}: the baseline, and each of the arm's runs by folder."""
        # a compare run's `role` is its rows' label (pretrained, fine-tuned, scratch)
        folders = {
            Path(r["folder"]).resolve(): r["role"] for r in arm.doc["runs"] if arm.has("lbm", r["role"])
        }
        out = {}
        for name, spec in self.doc["protocol"]["controllers"].items():
            if spec == "baseline":
                out[name] = "baseline"
            elif Path(spec).parent.resolve() in folders:
                out[name] = folders[Path(spec).parent.resolve()]
        return out


def resolution_table(arms: list[Arm], finer: list[Finer]) -> list[str]:
    """The arms' LBM numbers beside the same controllers' in a finer LBM (the resolution error bar)."""
    if not finer:
        return []
    by_label = {a.label: a for a in arms}
    coarse = json.dumps(arms[0].doc["fidelities"]["lbm"]["options"])
    lines = [
        "## Resolution error bar",
        "",
        f"The LBM rows above (`{coarse}`, mean of the trials) against the same controllers in a finer LBM "
        "(`evaluation.evaluate`, its options and trials below); change = finer − coarse.",
        "",
        "| arm | controller | direction | " + " | ".join(label for _, label, _ in RESOLUTION_KEYS) + " |",
        "|---|---|---:|" + "---:|" * len(RESOLUTION_KEYS),
    ]
    for f in finer:
        arm = by_label[f.label]
        for name, role in f.roles(arm).items():
            for direction, entry in f.doc["controllers"][name].items():
                cells = []
                for key, _, digits in RESOLUTION_KEYS:
                    fine = entry["aggregate"][key]["mean"]
                    base = arm.values("lbm", role, key, [float(direction)])[0]
                    cells.append(f"{base:.{digits}f} → {fine:.{digits}f} ({fine - base:+.{digits}f})")
                lines.append(f"| {arm.label} | {role} | {float(direction):g}° | " + " | ".join(cells) + " |")
        p = f.doc["protocol"]
        lines.append(
            f"| {arm.label} | finer LBM: `{json.dumps(p['fidelity'])}`, {p['trials']} trial(s), "
            f"{p.get('wall_s', 0) / 60:.0f} min | | | | |"
        )
    return [*lines, ""]


def circle_table(circles: list[tuple[str, Path, dict]], page: Path) -> list[str]:
    """The full-circle evaluations (MuJoCo): per controller the mean and worst steady-state direction error
    and the mean displacement over every direction."""
    if not circles:
        return []
    lines = [
        "## The full circle",
        "",
        "Every direction of the circle (`evaluation.evaluate --directions -180:180:15`), each arm's policy "
        "in the MuJoCo model it was trained in, beside the baseline there.",
        "",
        "| arm | controller | directions | direction error, mean [deg] | worst [deg] | "
        "mean-velocity direction error [deg] | displacement [BL] |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    figures = []
    for label, folder, doc in circles:
        for name, per_dir in doc["controllers"].items():
            means = {
                key: np.array([e["aggregate"][key]["mean"] for e in per_dir.values()])
                for key in ("direction_error_deg", "mean_velocity_direction_error_deg", "displacement_bl")
            }
            err = means["direction_error_deg"]
            lines.append(
                f"| {label} | {name} | {len(err)} | {err.mean():.1f} | {err.max():.1f} | "
                f"{means['mean_velocity_direction_error_deg'].mean():.1f} | "
                f"{means['displacement_bl'].mean():.2f} |"
            )
        if (folder / "fig5_directions.png").is_file():
            figures.append(f"![{label}: the full circle]({_relative(folder / 'fig5_directions.png', page)})")
    return [*lines, "", *figures, ""]


BANG_BANG_KEYS = (
    ("max_speed_bl_s", "max CoM speed [BL/s]"),
    ("max_forward_speed_bl_s", "max forward speed [BL/s]"),
    ("max_accel_bl_s2", "max CoM acceleration [BL/s²]"),
    ("max_yaw_rate_deg_s", "max yaw rate [deg/s]"),
)


def bang_bang_table(strokes: list[tuple[str, dict]]) -> list[str]:
    """evaluation.bang_bang's best strokes per fidelity: what the servo's fastest open-loop stroke reaches."""
    if not strokes:
        return []
    lines = [
        "## A bang-bang reference",
        "",
        "Every joint to +60° from rest, then to −60° from a switch time on, the servo slewing at its 300°/s "
        "(`evaluation.bang_bang`, switch times swept): the best of the sweep per quantity (its switch time). "
        "The policies' Stage I max speed cannot exceed the CoM speed, their acceleration along the goal "
        "not the CoM acceleration; a reference for this family of strokes, not a bound over every policy.",
        "",
        "| fidelity | " + " | ".join(label for _, label in BANG_BANG_KEYS) + " |",
        "|---|" + "---:|" * len(BANG_BANG_KEYS),
    ]
    for label, doc in strokes:
        cells = [
            f"{doc['best'][k]['value']:.2f} ({doc['best'][k]['switch_s']:g} s)" for k, _ in BANG_BANG_KEYS
        ]
        lines.append(f"| {label} (`{json.dumps(doc['fidelity'])}`) | " + " | ".join(cells) + " |")
    return [*lines, ""]


def against_paper(arms: list[Arm]) -> list[str]:
    """The paper's headline numbers beside ours, per arm (the range over the protocol's directions)."""
    ours, theirs = PAPER_TABLE3["stage1_max_speed_bl_s"]
    acc_ours, acc_theirs = (v[TABLE3_DIRECTIONS.index(60)] for v in PAPER_TABLE3["max_accel_goal_bl_s2"])
    lines = [
        "## Against the paper",
        "",
        "The paper's policy, trained in its CFD: Stage I max speed "
        f"{min(ours):.1f}–{max(ours):.1f} BL/s (its baseline {min(theirs):.1f}–{max(theirs):.1f}), "
        f"max acceleration along the goal {acc_ours:.1f} BL/s² at 60° (baseline {acc_theirs:.1f}), peak "
        "forward speed ≈ 1.5 BL/s, direction error within ≈ 20° at every direction (its text). Here "
        "(ranges over the directions):",
        "",
    ]
    has_60 = 60.0 in arms[0].doc["protocol"]["directions_deg"]
    for arm in arms:
        for sim, ctl in ROWS:
            if not arm.has(sim, ctl):
                continue
            accel = (
                f", max acc. along goal at 60° {_at(arm, sim, ctl, 'max_accel_goal_bl_s2', 60.0)} BL/s²"
                if has_60
                else ""
            )
            errors = arm.values(sim, ctl, "direction_error_deg")
            lines.append(
                f"- {arm.label}, {ROW_LABELS[sim, ctl]}: Stage I max speed "
                f"{_span(arm, sim, ctl, 'stage1_max_speed_bl_s')} BL/s, peak forward speed "
                f"{_span(arm, sim, ctl, 'max_forward_speed_bl_s')} BL/s{accel}, direction error "
                f"{errors.min():.1f}–{errors.max():.1f}° (mean-velocity direction error "
                f"{np.mean(arm.values(sim, ctl, 'mean_velocity_direction_error_deg')):.1f}° mean)"
            )
        lines.append("")
    return [
        *lines,
        "Why ours are slower: MuJoCo's inertia fluid model has no added-mass reaction, the push a "
        "C-start swims on; the LBM at the shipped policies' resolution is not converged, and its C-start "
        "swims further at every refinement measured (docs/validation.md, docs/lbm.md), so a converged "
        "fluid would likely give more; the servo (Eq. 7, ±300°/s) caps the bend rate in both.",
        "",
    ]


def compute(arms: list[Arm]) -> list[str]:
    """Training compute of the compared runs that are shipped policies (their provenance.yaml)."""
    lines = ["## Compute", "", "| run | env steps | wall time [min] |", "|---|---:|---:|"]
    seen = set()
    for arm in arms:
        for run in arm.doc["runs"]:
            record = Path(run["folder"]) / "provenance.yaml"
            if run["folder"] in seen or not record.is_file():
                continue
            seen.add(run["folder"])
            prov = yaml.safe_load(record.read_text())
            lines.append(f"| `{run['folder']}` | {prov['env_steps']:,} | {prov['wall_time_s'] / 60:.0f} |")
    wall = evaluation_wall_s(arms)
    return [*lines, "", f"Evaluating them here (the protocol in both fidelities): {wall / 60:.0f} min.", ""]


def figures(arms: list[Arm], flow: Path | None, page: Path) -> list[str]:
    lines = ["## Figures", ""]
    for arm in arms:
        for name, caption in (
            ("fig5_directions_lbm.png", "Fig. 5, LBM: per direction"),
            ("fig5_directions_mujoco.png", "Fig. 5, MuJoCo: per direction"),
            ("fig4_timeseries_lbm.png", "Fig. 4, LBM: 60° time series"),
            ("fig4_timeseries_mujoco.png", "Fig. 4, MuJoCo: 60° time series"),
            ("learning_curves.png", "learning in the LBM"),
        ):
            if (arm.folder / name).is_file():
                lines.append(f"![{arm.label}: {caption}]({_relative(arm.folder / name, page)})")
        lines.append("")
    if flow is not None:
        lines += [f"![Fig. 6: the flow round a C-start towards 45°]({_relative(flow, page)})", ""]
    return lines


def _relative(path: Path, page: Path) -> str:
    return Path(os.path.relpath(path.resolve(), page.resolve().parent)).as_posix()


def page(
    arms: list[Arm],
    flow: Path | None,
    out: Path,
    command: str,
    finer: list[Finer] = (),
    circles: list[tuple[str, Path, dict]] = (),
    strokes: list[tuple[str, dict]] = (),
) -> str:
    return "\n".join(
        [
            *header(arms, command, out),
            *summary_table(arms),
            *ratio_table(arms),
            *wins_table(arms),
            *resolution_table(arms, list(finer)),
            *circle_table(list(circles), out),
            *against_paper(arms),
            *bang_bang_table(list(strokes)),
            *compute(arms),
            *figures(arms, flow, out),
        ]
    )


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(
        prog="python -m transfer.results_page",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--arm",
        action="append",
        required=True,
        metavar="LABEL=DIR",
        help="an arm's label and its transfer.compare output folder (repeat per arm)",
    )
    ap.add_argument(
        "--finer",
        action="append",
        default=[],
        metavar="LABEL=DIR",
        help="an arm's controllers in a finer LBM (a evaluation.evaluate folder; repeat per arm)",
    )
    ap.add_argument(
        "--circle",
        action="append",
        default=[],
        metavar="LABEL=DIR",
        help="a full-circle evaluation (a evaluation.evaluate folder; repeat per arm)",
    )
    ap.add_argument(
        "--bang-bang",
        action="append",
        default=[],
        metavar="LABEL=DIR",
        help="a evaluation.bang_bang output folder (repeat per fidelity)",
    )
    ap.add_argument("--flow", type=Path, help="the flow figure (evaluation.flow_figure) to show")
    ap.add_argument(
        "--out", type=Path, default=Path("docs/results.md"), help="the page (default docs/results.md)"
    )
    args = ap.parse_args(argv)
    try:
        arms = [Arm.read(spec) for spec in args.arm]
        finer = [Finer.read(spec) for spec in args.finer]
        circles = [
            read_labelled(spec, "--circle", "metrics.json", "evaluation.evaluate") for spec in args.circle
        ]
        strokes = [
            (label, doc)
            for label, _, doc in (
                read_labelled(spec, "--bang-bang", "bang_bang.json", "evaluation.bang_bang")
                for spec in args.bang_bang
            )
        ]
        unknown = {f.label for f in finer} - {a.label for a in arms}
        if unknown:
            raise UsageError(f"--finer {sorted(unknown)}: no --arm of that label")
        if len({json.dumps(a.doc["protocol"], sort_keys=True) for a in arms}) > 1:
            raise UsageError("the arms ran different protocols (directions, trials or seed); run them alike")
        if args.flow is not None and not args.flow.is_file():
            raise UsageError(f"--flow {args.flow}: no such figure; run python -m evaluation.flow_figure "
                             "first")
    except UsageError as exc:
        return fail(exc)
    command = shlex.join(["python", "-m", "transfer.results_page", *argv])
    args.out.write_text(page(arms, args.flow, args.out, command, finer, circles, strokes))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
