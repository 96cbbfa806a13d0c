"""Figures of the `transfer.compare` report: LBM learning curves with the threshold, zero-shot gap bars.

Colours as in `evaluation.figures`: baseline yellow, then pretrained, fine-tuned, scratch in its order.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from evaluation.figures import colors, plt  # pyplot on the Agg backend
from evaluation.results import TABLE_ROWS
from transfer.compare_report import LearningCurve

COLORS = colors(["baseline", "pretrained", "fine-tuned", "scratch"])


def learning_curves(curves: dict[str, LearningCurve], learning: dict, path: Path) -> None:
    """Mean evaluation return ± 1 std over runs against LBM steps, each run thin; the threshold dashed and
    a dot where each mean curve first reaches it."""
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    for label, c in curves.items():
        col = COLORS[label]
        for run in c.runs:
            ax.plot(run.steps, run.returns, color=col, lw=0.7, alpha=0.5)
        ax.plot(c.steps, c.mean, color=col, lw=2, label=f"{label} ({len(c.runs)} run(s))")
        ax.fill_between(c.steps, c.mean - c.spread, c.mean + c.spread, color=col, alpha=0.2, lw=0)
        reached = learning["curves"][label]["steps_to_threshold"]
        if reached is not None:
            ax.plot(reached, learning["threshold"], "o", color=col, ms=7, mec="k")
    if learning["threshold"] is not None:
        ax.axhline(learning["threshold"], color="k", ls="--", lw=1, label="threshold (scratch final − 10 %)")
    ax.set_xlabel("LBM env steps")
    ax.set_ylabel("evaluation return (mean over directions)")
    ax.set_title("Learning in the LBM: mean ± 1 std over runs", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def gap_bars(gap: dict, path: Path) -> None:
    """Per metric, LBM ÷ MuJoCo over all directions, one bar per controller; a dashed line at 1."""
    x = np.arange(len(TABLE_ROWS))
    width = 0.8 / len(gap)
    fig, ax = plt.subplots(figsize=(10, 4.2), constrained_layout=True)
    for k, (name, per_metric) in enumerate(gap.items()):
        values = [per_metric[key]["all"] for key, _, _ in TABLE_ROWS]
        ax.bar(x + (k - (len(gap) - 1) / 2) * width, [np.nan if v is None else v for v in values], width,
               color=COLORS.get(name), edgecolor="k", lw=0.4, label=name)
    ax.axhline(1.0, color="k", ls="--", lw=1)
    ax.set_xticks(x, [textwrap.fill(label, 18) for _, label, _ in TABLE_ROWS], fontsize=8)
    ax.set_ylabel("LBM ÷ MuJoCo")
    ax.set_title("Zero-shot gap: each metric's LBM mean over its MuJoCo mean, all directions (1 = no gap)",
                 fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
