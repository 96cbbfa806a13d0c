"""The paper's evaluation protocol (Sec. III): Table III, Figs. 4-5, for one or more controllers.

    python -m evaluation.evaluate [--sim mujoco|lbm] [--fluid-model inertia|ellipsoid]
        [--controller baseline baseline:PARAMS.yaml PATH.zip ...]
        [--directions 15:165:15 | 30,90,150 | -180:180:15] [--trials 5] [--seed 0] [--out DIR] [--overwrite]

Each trial starts at rest, straight, head along +x with a uniform ±2° deviation, and runs the env's 1 s
towards the given direction (deg, counter-clockwise from +x). Writes into --out (default
runs/eval/<UTC time>; a non-empty --out is refused unless --overwrite):
    metrics.json                 protocol, per controller and direction: every trial and the aggregate
    table.md                     Table III layout, mean ± SEM, every direction
    fig4_timeseries.png          direction error, forward speed, displacement vs time at 60° (mean ± std)
    fig4_snapshots.png           body midlines every 0.16 s, head/tail markers, target arrow (trial 0)
    fig5_directions.png          per-direction bars with SEM: direction error, max forward speed, displacement
All input is checked (controllers loaded, spaces compared, directions parsed) before anything is written.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

from evaluation.cli import UsageError, check_out_dir, fail, make_env
from evaluation.metrics import STEADY_WINDOW_S
from evaluation.protocol import HEADING_JITTER_DEG, PAPER_DIRECTIONS, ProtocolError, parse_directions
from evaluation.results import run_protocol, summary, table_markdown, write_metrics_json
from fidelity.body import BODY_LENGTH
from fidelity.cli import add_fidelity_args, fidelity_options, pin_body
from models.controller import ControllerError
from models.load import load_controller

FIG4_DIRECTION = 60.0  # deg, the paper's Fig. 4 case


def glue_negative_directions(argv: list[str]) -> list[str]:
    """`--directions -180:180:15` -> `--directions=-180:180:15` (argparse would take it for an option)."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1] == "--directions" and arg.startswith("-"):
            out[-1] = f"--directions={arg}"
        else:
            out.append(arg)
    return out


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m evaluation.evaluate", description=__doc__.split("\n\n")[0])
    add_fidelity_args(ap)
    ap.add_argument("--controller", nargs="+", action="extend", default=None, metavar="SPEC",
                    help="'baseline', 'baseline:PARAMS.yaml' (other calibration) or the path of a SAC "
                         "model.zip; several are compared side by side (default: baseline)")
    ap.add_argument("--directions", default=PAPER_DIRECTIONS,
                    help="target directions in deg: A:B:STEP (inclusive) or a comma list (default 15:165:15)")
    ap.add_argument("--trials", type=int, default=5, help="trials per direction (default 5)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the heading deviations (default 0)")
    ap.add_argument("--out", type=Path, default=None, help="output directory (default runs/eval/<UTC time>)")
    ap.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out")
    return ap.parse_args(glue_negative_directions(sys.argv[1:] if argv is None else list(argv)))


def fig4_direction(directions: list[float]) -> float:
    """60° if evaluated, else the evaluated direction closest to it."""
    return min(directions, key=lambda d: (abs(d - FIG4_DIRECTION), -d))


def unique_names(names: list[str]) -> list[str]:
    """Controller names, disambiguated with #2, #3 ... when two controllers have the same name."""
    out: list[str] = []
    for name in names:
        candidate, k = name, 2
        while candidate in out:
            candidate, k = f"{name}#{k}", k + 1
        out.append(candidate)
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        directions = parse_directions(args.directions)
        if args.trials < 1:
            raise UsageError(f"--trials {args.trials}: need at least 1 trial per direction")
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%d-%H%M%S")
        out = args.out or Path("runs/eval") / stamp
        check_out_dir(out, args.overwrite)
        specs = args.controller or ["baseline"]
        env = make_env(args.sim, fidelity_options(args))
        controllers = [load_controller(spec, env) for spec in specs]
    except (UsageError, ProtocolError, ControllerError) as exc:
        return fail(exc)
    names = unique_names([c.name for c in controllers])

    results, started = [], time.perf_counter()
    for name, controller in zip(names, controllers, strict=True):
        results += run_protocol(env, controller, name, directions, args.trials, args.seed)
        print(f"{name}: {len(directions)} directions x {args.trials} trials done", flush=True)
    protocol = {
        "sim": args.sim, "fidelity_options": fidelity_options(args) or "env defaults",
        "fidelity": pin_body({"sim": args.sim, **fidelity_options(args)}, env.unwrapped.physics),  # as built
        "directions_deg": directions,
        "trials": args.trials, "seed": args.seed, "heading_jitter_deg": HEADING_JITTER_DEG,
        "steady_window_s": STEADY_WINDOW_S, "body_length_m": BODY_LENGTH,
        "control_dt_s": env.unwrapped.physics.control_dt, "controllers": dict(zip(names, specs, strict=True)),
        "definitions": "docs/evaluation.md", "wall_s": time.perf_counter() - started,
    }
    env.close()

    from evaluation import figures  # matplotlib only once there is something to plot

    out.mkdir(parents=True, exist_ok=True)
    write_metrics_json(out / "metrics.json", results, protocol)
    title = f"Table III layout: {args.sim} fidelity, {args.trials} trials per direction, seed {args.seed}"
    (out / "table.md").write_text(table_markdown(results, title))
    d4 = fig4_direction(directions)
    figures.timeseries(results, d4, out / "fig4_timeseries.png")
    figures.snapshots(results, d4, out / "fig4_snapshots.png", BODY_LENGTH)
    figures.direction_bars(results, out / "fig5_directions.png")
    for name, s in summary(results).items():
        print(f"{name}: steady-state direction error mean {s['mean']:.1f} deg, "
              f"worst {s['worst']:.1f} deg at {s['worst_direction']:g} deg")
    print(f"wrote {out}/metrics.json, table.md, fig4_timeseries.png, fig4_snapshots.png, fig5_directions.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
