"""The paper's Fig. 6: the flow round one C-start, a policy beside the baseline, in the LBM.

    python -m evaluation.flow_figure --controller runs/<run>/model.zip [--reference baseline] [--direction 45]
        [--resolution refined] [--lattice D3Q19|D2Q9] [--lbm KEY=VALUE] [--field vorticity|speed]
        [--vmax 30] [--camera top] [--width 480] [--height 360] [--seed 0] [--out runs/fig6.png]
        [--overwrite]

One episode per controller towards --direction (trial 0 of the protocol: the same ±2° start for both),
rendered as the shaded fish over the LBM field of its swimming plane (camera "top:vorticity"): colour bar in
1/s or m/s, a one-body-length scale bar, the time, stage and goal on every panel, the centre of mass trail
and the goal arrow. Three snapshots per controller: the end of Stage I (the control step at which the head
crosses the goal), the end of Stage II (the episode's last step) and the stroke midway between; one colour
scale (--vmax) for all six panels so that they compare. A controller whose head never crosses the goal has
no Stage II: its panels are at a third, two thirds and the end of the episode, and say
so. Rows: --controller, then --reference. Writes a PNG (and refuses an existing one unless --overwrite).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from evaluation.cli import UsageError, check_out_file, fail, make_env
from evaluation.render import render_episode
from fidelity.cli import add_fidelity_args, fidelity_options
from fidelity.lbm.render import FIELD_KINDS
from models.controller import ControllerError
from models.load import load_controller

COLUMNS = ("Stage I end", "the stroke, midway", "Stage II end")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m evaluation.flow_figure",
                                 description=__doc__.split("\n\n")[0])
    add_fidelity_args(ap, default_sim="lbm")
    ap.add_argument("--controller", required=True, help="the policy: a SAC model.zip path (or 'baseline')")
    ap.add_argument("--reference", default="baseline", help="the second row (default: the baseline C-start)")
    ap.add_argument("--direction", type=float, default=45.0, help="goal, deg counter-clockwise (default 45)")
    ap.add_argument("--field", default="vorticity", choices=FIELD_KINDS, help="the field behind the fish")
    ap.add_argument("--vmax", type=float, default=None, help="colour limit, 1/s or m/s (default the env's)")
    ap.add_argument("--camera", default="top", choices=("top", "angled"), help="MuJoCo camera (default top)")
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--seed", type=int, default=0, help="seed of the ±2° heading deviation (default 0)")
    ap.add_argument("--out", type=Path, default=Path("runs/fig6.png"), help="PNG (default runs/fig6.png)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    return ap.parse_args(argv)


def snapshot_steps(n_steps: int, switch: int | None) -> tuple[list[int], bool]:
    """Control steps of the three panels of an episode of `n_steps` whose Stage II began at `switch`
    (None: never), and whether they are the stages' (False: thirds of the episode)."""
    if switch is None or switch >= n_steps:
        return [n_steps // 3, 2 * n_steps // 3, n_steps], False
    return [switch, (switch + n_steps) // 2, n_steps], True


def panels(env, controller, args) -> tuple[list[np.ndarray], list[str]]:
    """The three frames of one controller's episode and their titles."""
    frames, episode = render_episode(env, controller, args.direction, args.seed, args.width, args.height,
                                     f"{args.camera}:{args.field}", None, vmax=args.vmax)
    steps, staged = snapshot_steps(len(frames) - 1, episode.stage_switch_step)
    titles = list(COLUMNS) if staged else ["no Stage II: 1/3 of the episode", "2/3", "the end"]
    return [frames[k] for k in steps], titles


def write_figure(rows: list[tuple[str, list[np.ndarray], list[str]]], out: Path) -> None:
    """A grid of panels: one row per controller (its name on the left), one column per snapshot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    height, width = rows[0][1][0].shape[:2]
    fig, axes = plt.subplots(len(rows), 3, figsize=(3 * width / 100, len(rows) * height / 100 + 0.6),
                             dpi=100, squeeze=False)
    for r, (name, frames, titles) in enumerate(rows):
        for c, (frame, title) in enumerate(zip(frames, titles, strict=True)):
            ax = axes[r, c]
            ax.imshow(frame)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(title, fontsize=9)
            if c == 0:
                ax.set_ylabel(name, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.stem + ".partial.png")
    fig.savefig(partial)
    plt.close(fig)
    partial.replace(out)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.sim != "lbm":
            raise UsageError(f"--sim {args.sim}: the figure shows the LBM's flow; use --sim lbm (default)")
        if args.width < 16 or args.height < 16:
            raise UsageError(f"--width {args.width} --height {args.height}: need at least 16 px")
        if args.vmax is not None and not args.vmax > 0:
            raise UsageError(f"--vmax {args.vmax:g}: give a positive colour limit")
        if args.out.suffix.lower() != ".png":
            raise UsageError(f"--out {args.out}: the figure is written as PNG; give a name ending in .png")
        check_out_file(args.out, args.overwrite)
        env = make_env(args.sim, fidelity_options(args))
        controllers = [(spec, load_controller(spec, env)) for spec in (args.controller, args.reference)]
    except (UsageError, ControllerError) as exc:
        return fail(exc)
    rows = [(Path(spec).parent.name if spec.endswith(".zip") else spec, *panels(env, controller, args))
            for spec, controller in controllers]
    env.close()
    write_figure(rows, args.out)
    print(f"wrote {args.out}: {' / '.join(name for name, *_ in rows)} towards {args.direction:g} deg, "
          f"{args.field}, {fidelity_options(args) or 'the LBM defaults'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
