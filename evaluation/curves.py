"""Fig. 3-style learning curve from one or more training runs (each run folder = one seed).

    python -m evaluation.curves RUN_DIR [RUN_DIR ...] [--window 50] [--out runs/learning_curve.png]
        [--label NAME] [--overwrite]

Reads each run's episodes.csv (written during training by `training.runs.EpisodeLogCallback`: env
steps at the end of each episode, its return). The x axis is env steps; the return is smoothed with a
trailing mean over `--window` episodes (fewer at the start). Several runs: each smoothed curve is
interpolated onto a common step grid (up to the shortest run) and the plot shows the mean ± 1 std across
runs. One run: the band is ± 1 std of the returns inside the smoothing window.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluation.cli import UsageError, check_out_file, fail
from training.runs import read_csv

EPISODES_CSV = "episodes.csv"


@dataclass(frozen=True)
class RunLog:
    """Episodes of one run in step order: env steps at each episode end, and the returns."""

    name: str
    steps: np.ndarray
    returns: np.ndarray


def load_run(folder: Path) -> RunLog:
    """The training episodes of one run folder (its episodes.csv, written by `training.runs`)."""
    path = folder / EPISODES_CSV
    if not path.is_file():
        raise UsageError(f"no {EPISODES_CSV} in {folder}; pass the folder of a training run "
                         "(python -m training.pretrain writes it)")
    rows = read_csv(path)
    if not rows or not {"timesteps", "return"} <= set(rows[0]):
        raise UsageError(f"{path} has no episodes or lacks the columns timesteps, return")
    steps = np.array([float(r["timesteps"]) for r in rows])
    order = np.argsort(steps, kind="stable")
    return RunLog(folder.name, steps[order], np.array([float(r["return"]) for r in rows])[order])


def trailing_stats(x: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std (ddof=0) of x[max(0, i - window + 1) : i + 1] for every i."""
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - window)
    n = i - lo
    mean = (c1[i] - c1[lo]) / n
    var = np.maximum((c2[i] - c2[lo]) / n - mean**2, 0.0)
    return mean, np.sqrt(var)


def curve(runs: list[RunLog], window: int, points: int = 300) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps, mean, std) of the smoothed return: across runs if several, within the window if one."""
    if len(runs) == 1:
        mean, std = trailing_stats(runs[0].returns, window)
        return runs[0].steps.astype(float), mean, std
    grid = np.linspace(max(r.steps[0] for r in runs), min(r.steps[-1] for r in runs), points)
    smoothed = np.array([np.interp(grid, r.steps, trailing_stats(r.returns, window)[0]) for r in runs])
    return grid, smoothed.mean(axis=0), smoothed.std(axis=0)


def plot(runs: list[RunLog], window: int, path: Path, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, mean, std = curve(runs, window)
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    ax.plot(steps, mean, color="#1f6fb4", lw=1.8, label=label)
    ax.fill_between(steps, mean - std, mean + std, color="#1f6fb4", alpha=0.25, lw=0)
    band = "±1 std across runs" if len(runs) > 1 else "±1 std within the window"
    ax.set_title(f"Training return, mean of {window} episodes, {band} ({len(runs)} run(s))", fontsize=10)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m evaluation.curves", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="training run folders (one per seed)")
    ap.add_argument("--window", type=int, default=50, help="smoothing window in episodes (default 50)")
    ap.add_argument("--out", type=Path, default=Path("runs/learning_curve.png"))
    ap.add_argument("--label", default="SAC", help="legend label (default SAC)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = ap.parse_args(argv)
    try:
        if args.window < 1:
            raise UsageError(f"--window {args.window}: need at least 1 episode")
        if args.out.suffix.lower() not in (".png", ".pdf", ".svg"):
            raise UsageError(f"--out {args.out}: give a .png, .pdf or .svg file name")
        check_out_file(args.out, args.overwrite)
        for run in args.runs:
            if not run.is_dir():
                raise UsageError(f"{run} is not a directory; pass the folder of a training run")
        runs = [load_run(run) for run in args.runs]
    except UsageError as exc:
        return fail(exc)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    plot(runs, args.window, args.out, args.label)
    print(f"wrote {args.out} from {len(runs)} run(s), {sum(len(r.returns) for r in runs)} episodes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
