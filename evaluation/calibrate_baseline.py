"""Calibrate the baseline C-start in the MuJoCo fidelity: tune its parameters for accurate turns.

    python -m evaluation.calibrate_baseline [--fluid-model inertia] [--directions 15:165:15] [--trials 2]
        [--seed 1] [--maxiter 20] [--out models/baseline.yaml] [--record docs/baseline_calibration.md]

Objective (deg), over `--trials` trials per direction: the mean over directions of the steady-state
direction error (evaluation.metrics: velocity direction, mean over the last 0.2 s) plus half the worst
direction's; plus `--no-turn-penalty` times the fraction of trials whose head never reached the target
direction (Stage I is meant to end by heading feedback, as in the paper's baseline); minus
`--displacement-credit` times the mean displacement along the goal (BL) (so that a controller that
points the right way but does not move is not preferred). The trials use the evaluation protocol's
±2° heading jitter with a calibration seed of their own, so `evaluation.evaluate` (default seed 0) does not
score the tuned trials.
Optimizer: scipy's differential evolution (seeded, deterministic) over the box `BOUNDS`.
Writes the parameters and the calibration record to --out (YAML) and a Markdown record to --record.
"""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml
from scipy.optimize import differential_evolution

import training  # noqa: F401 - registers FishFastStart-v0
from evaluation.protocol import PAPER_DIRECTIONS, parse_directions
from evaluation.results import run_protocol, summary, table_markdown
from models.baseline import PARAMS_YAML, BaselineController, BaselineParams

# (field, index within a pair or None, low, high)
PROG = "python -m evaluation.calibrate_baseline"

BOUNDS = (
    ("bend_amp", 0, 0.0, 1.0), ("bend_amp", 1, 0.0, 1.0),
    ("bend_shape", 0, 0.0, 4.0), ("bend_shape", 1, 0.0, 4.0),
    ("switch_lead", 0, 0.0, 1.0), ("switch_lead", 1, 0.0, 1.0),
    ("stage1_max_s", None, 0.1, 0.8),
    # the flip stays a real contralateral flip: at least 30 % of the range for at least 3 control steps
    ("flip_amp", None, 0.3, 1.0), ("flip_shape", None, 0.0, 4.0), ("flip_s", None, 0.06, 0.4),
    ("hold_gain", None, 0.0, 5.0), ("hold_max", None, 0.0, 1.0),
)


def params_from_vector(x: np.ndarray) -> BaselineParams:
    """Map an optimizer vector (order of `BOUNDS`) to parameters."""
    values: dict = {}
    for (name, idx, _, _), v in zip(BOUNDS, x, strict=True):
        if idx is None:
            values[name] = float(v)
        else:
            values.setdefault(name, [0.0, 0.0])[idx] = float(v)
    return BaselineParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def objective(results, no_turn_penalty: float, displacement_credit: float) -> float:
    """Calibration cost in degrees (see the module docstring); the weights are deg and deg per BL."""
    s = summary(results)["baseline"]
    no_turn = np.mean([not r.metrics["stage1_completed"] for r in results])
    displacement = np.mean([r.metrics["displacement_bl"] for r in results])
    error = s["mean"] + 0.5 * s["worst"]
    return error + no_turn_penalty * no_turn - displacement_credit * displacement


def calibrate(env: gym.Env, directions: list[float], trials: int, seed: int, maxiter: int, popsize: int,
              weights: tuple[float, float]):
    """Differential evolution over `BOUNDS`; returns (best params, their results, optimizer result)."""

    def evaluate(params: BaselineParams):
        controller = BaselineController.for_env(env, params)
        return run_protocol(env, controller, "baseline", directions, trials, seed)

    def cost(x: np.ndarray) -> float:
        return objective(evaluate(params_from_vector(x)), *weights)

    opt = differential_evolution(cost, [(lo, hi) for _, _, lo, hi in BOUNDS], seed=seed, maxiter=maxiter,
                                 popsize=popsize, polish=False, tol=1e-6)
    best = params_from_vector(opt.x)
    return best, evaluate(best), opt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--fluid-model", default="inertia", choices=("inertia", "ellipsoid"))
    ap.add_argument("--directions", default=PAPER_DIRECTIONS, help="A:B:STEP or comma list, deg")
    ap.add_argument("--trials", type=int, default=2, help="trials per direction in the objective")
    ap.add_argument("--seed", type=int, default=1, help="calibration seed (evaluation uses its own)")
    ap.add_argument("--maxiter", type=int, default=20, help="differential-evolution generations")
    ap.add_argument("--popsize", type=int, default=8, help="population = popsize x 12 parameters")
    ap.add_argument("--no-turn-penalty", type=float, default=60.0,
                    help="deg added per unit fraction of trials whose head never reached the target")
    ap.add_argument("--displacement-credit", type=float, default=20.0,
                    help="deg subtracted per BL of mean displacement along the goal")
    ap.add_argument("--out", type=Path, default=PARAMS_YAML, help="YAML written with params + record")
    ap.add_argument("--record", type=Path, default=Path("docs/baseline_calibration.md"))
    args = ap.parse_args(argv)
    try:
        directions = parse_directions(args.directions)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.trials < 1 or args.maxiter < 1:
        print("error: --trials and --maxiter must be >= 1", file=sys.stderr)
        return 2
    env = gym.make("FishFastStart-v0", sim="mujoco", fluid_model=args.fluid_model)
    weights = (args.no_turn_penalty, args.displacement_credit)
    best, results, opt = calibrate(env, directions, args.trials, args.seed, args.maxiter, args.popsize,
                                   weights)
    s = summary(results)["baseline"]
    per_dir = {f"{d:g}": v for d, v in _per_direction(results).items()}
    record = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join([PROG, *(sys.argv[1:] if argv is None else argv)]),
        "sim": "mujoco", "fluid_model": args.fluid_model, "directions_deg": directions,
        "trials": args.trials, "seed": args.seed,
        "optimizer": f"differential_evolution(maxiter={args.maxiter}, popsize={args.popsize}, "
                     f"seed={args.seed}), {opt.nfev} evaluations",
        "no_turn_penalty_deg": args.no_turn_penalty,
        "displacement_credit_deg_per_bl": args.displacement_credit,
        "objective_deg": float(opt.fun), "mean_direction_error_deg": s["mean"],
        "worst_direction_error_deg": s["worst"], "worst_direction_deg": s["worst_direction"],
        "direction_error_deg": per_dir,
    }
    header = f"# Baseline C-start parameters written by {PROG} (rerun, do not edit)\n"
    body = yaml.safe_dump({"params": best.to_dict(), "calibration": record}, sort_keys=False)
    args.out.write_text(header + body)
    args.record.parent.mkdir(parents=True, exist_ok=True)
    args.record.write_text(_record_markdown(record, best, results))
    print(f"mean direction error {s['mean']:.1f} deg, worst {s['worst']:.1f} deg at "
          f"{s['worst_direction']:g} deg; wrote {args.out} and {args.record}")
    return 0


def _per_direction(results) -> dict[float, float]:
    out: dict[float, list[float]] = {}
    for r in results:
        out.setdefault(r.spec.direction_deg, []).append(r.metrics["direction_error_deg"])
    return {d: float(np.mean(v)) for d, v in out.items()}


def _record_markdown(record: dict, params: BaselineParams, results) -> str:
    lines = ["# Baseline calibration record", "",
             f"Written by `{record['command']}` on {record['date']} (MuJoCo fidelity, fluid model "
             f"`{record['fluid_model']}`, {record['trials']} trials per direction, seed {record['seed']}, "
             f"{record['optimizer']}).", "",
             f"Steady-state direction error over {len(record['directions_deg'])} directions: "
             f"**mean {record['mean_direction_error_deg']:.1f}°, "
             f"worst {record['worst_direction_error_deg']:.1f}° "
             f"(at {record['worst_direction_deg']:g}°)**.", "",
             "Parameters (models/baseline.yaml):", "", "```yaml",
             yaml.safe_dump(params.to_dict(), sort_keys=False).strip(), "```", ""]
    table = table_markdown(results, "Table III rows of the calibrated baseline (calibration trials)")
    return "\n".join(lines) + "\n" + table.replace("# ", "## ", 1)


if __name__ == "__main__":
    raise SystemExit(main())
