"""Figures of the evaluation (matplotlib, Agg backend): Fig. 4-style time series and snapshots, Fig. 5 bars.

The baseline is drawn in yellow and other controllers in blues/greens, as in the paper.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from evaluation.metrics import direction_error_deg, displacement_bl, forward_speed_bl_s  # noqa: E402
from evaluation.results import TrialResult, by_controller_direction  # noqa: E402
from fidelity.body import BODY_LENGTH  # noqa: E402

BASELINE_COLOR = "#e0a800"
OTHER_COLORS = ("#1f6fb4", "#2ca02c", "#17becf", "#9467bd", "#8c564b")
SNAPSHOT_DT = 0.16  # s, the paper's snapshot interval


def colors(names: list[str]) -> dict[str, str]:
    """The default baseline yellow; the others (SAC policies, `baseline:FILE`) from `OTHER_COLORS`."""
    others = iter(OTHER_COLORS * 4)
    return {n: BASELINE_COLOR if n == "baseline" else next(others) for n in names}


def timeseries(results: list[TrialResult], direction: float, path: Path,
               body_length: float = BODY_LENGTH) -> None:
    """Fig. 4 bottom: direction error, forward speed and displacement vs time at `direction`, mean ± std.

    A dotted vertical line marks each controller's mean Stage I end (trials that switched)."""
    grouped = by_controller_direction(results)
    col = colors(list(grouped))
    series = (("direction error [deg]", lambda t: direction_error_deg(t)),
              ("forward speed [BL/s]", lambda t: forward_speed_bl_s(t, body_length)),
              ("displacement along goal [BL]", lambda t: displacement_bl(t, body_length)))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
    for name, per_dir in grouped.items():
        trials = per_dir.get(direction, [])
        if not trials:
            continue
        time = trials[0].episode.trajectory.time
        switch = [r.metrics["stage1_duration_s"] for r in trials if r.metrics["stage1_completed"]]
        for ax, (label, fn) in zip(axes, series, strict=True):
            y = np.array([fn(r.episode.trajectory) for r in trials])
            mean, std = y.mean(axis=0), y.std(axis=0)
            ax.plot(time, mean, color=col[name], lw=2, label=f"{name} (n={len(trials)})")
            ax.fill_between(time, mean - std, mean + std, color=col[name], alpha=0.25, lw=0)
            if switch:
                ax.axvline(float(np.mean(switch)), color=col[name], ls=":", lw=1.2)
            ax.set_xlabel("time [s]")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Fast-start towards {direction:g}°: mean ± 1 std over trials (dotted: mean end of Stage I)")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def direction_bars(results: list[TrialResult], path: Path) -> None:
    """Fig. 5: bars per direction (mean ± SEM): direction error, max forward speed, displacement."""
    grouped = by_controller_direction(results)
    col = colors(list(grouped))
    directions = sorted({r.spec.direction_deg for r in results})
    keys = (("direction_error_deg", "steady-state direction error [deg]"),
            ("max_forward_speed_bl_s", "max forward speed [BL/s]"),
            ("displacement_bl", "displacement along goal [BL]"))
    width = 0.8 / len(grouped)
    x = np.arange(len(directions))
    fig, axes = plt.subplots(3, 1, figsize=(max(8.0, 0.45 * len(directions) * len(grouped) + 3), 8.5),
                             sharex=True, constrained_layout=True)
    for k, (name, per_dir) in enumerate(grouped.items()):
        for ax, (key, label) in zip(axes, keys, strict=True):
            vals = [np.array([r.metrics[key] for r in per_dir.get(d, [])]) for d in directions]
            mean = [v.mean() if v.size else np.nan for v in vals]
            sem = [v.std(ddof=1) / math.sqrt(v.size) if v.size > 1 else 0.0 for v in vals]
            ax.bar(x + (k - (len(grouped) - 1) / 2) * width, mean, width, yerr=sem, capsize=2,
                   color=col[name], label=name, edgecolor="k", lw=0.4)
            ax.set_ylabel(label)
            ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xticks(x, [f"{d:g}°" for d in directions], rotation=45 if len(directions) > 12 else 0)
    axes[-1].set_xlabel("target direction (counter-clockwise from the initial heading)")
    n = max(len(rs) for per_dir in grouped.values() for rs in per_dir.values())
    fig.suptitle(f"All directions: mean over up to {n} trials, error bars = SEM")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def snapshots(results: list[TrialResult], direction: float, path: Path, body_length: float = BODY_LENGTH,
              dt: float = SNAPSHOT_DT) -> None:
    """Fig. 4 top: body midline every `dt` s of trial 0 at `direction`, one row per controller.

    Red dot = head (nose), blue triangle = tail tip, grey dashed = initial heading, green arrow = target
    direction from the start position, black bar = 1 BL; every panel has the same world-frame limits.
    """
    grouped = {n: per_dir[direction][0] for n, per_dir in by_controller_direction(results).items()
               if direction in per_dir}
    col = colors(list(grouped))
    first = next(iter(grouped.values())).episode.trajectory
    idx = [int(np.argmin(np.abs(first.time - t))) for t in np.arange(0.0, first.time[-1] + 1e-9, dt)]
    pts = np.concatenate([r.episode.trajectory.midline[idx].reshape(-1, 2) for r in grouped.values()])
    start = first.com_pos[0]
    span = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 1.2 * body_length) / 2 + 0.03
    centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
    fig, axes = plt.subplots(len(grouped), len(idx), figsize=(1.9 * len(idx), 2.1 * len(grouped) + 0.5),
                             squeeze=False, constrained_layout=True)
    for row, (name, res) in enumerate(grouped.items()):
        traj = res.episode.trajectory
        for c, i in enumerate(idx):
            ax = axes[row, c]
            line = traj.midline[i]
            h0 = traj.heading[0]
            ax.plot([start[0], start[0] + body_length * math.cos(h0)],
                    [start[1], start[1] + body_length * math.sin(h0)], color="0.5", ls="--", lw=0.8)
            ax.annotate("", xy=start + 0.8 * body_length * traj.target_unit, xytext=start,
                        arrowprops={"arrowstyle": "->", "color": "tab:green", "lw": 1.5})
            ax.plot(line[:, 0], line[:, 1], color=col[name], lw=6, solid_capstyle="round")
            ax.plot(*line[0], "o", color="red", ms=4)
            ax.plot(*line[-1], "v", color="blue", ms=4)
            ax.plot(*traj.com_pos[: i + 1].T, color="k", lw=0.6)
            ax.set_xlim(centre[0] - span, centre[0] + span)
            ax.set_ylim(centre[1] - span, centre[1] + span)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            stage = "Stage I" if traj.stage[i] == 1 else "Stage II"
            ax.set_title(f"{traj.time[i]:.2f} s", fontsize=9)
            ax.set_xlabel(stage, fontsize=8)
            if c == 0:
                ax.set_ylabel(name, fontsize=9)
                x0, y0 = centre[0] - span + 0.02, centre[1] - span + 0.02
                ax.plot([x0, x0 + body_length], [y0, y0], color="k", lw=2)
                ax.text(x0 + body_length / 2, y0 + 0.01, "1 BL", ha="center", va="bottom", fontsize=7)
    fig.suptitle(f"Snapshots every {dt:g} s towards {direction:g}° (trial 0; red = head, blue = tail, "
                 "green = target, dashed = initial heading, black = CoM path)", fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)
