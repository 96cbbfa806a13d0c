"""Calibrate the MuJoCo fidelity to the LBM: record LBM rollouts, fit MuJoCo's fluid model, write its config.

    python -m transfer.calibrate --out runs/calibrate/NAME [--resolution refined] [--lattice D3Q19|D2Q9]
        [--lbm KEY=VALUE ...] [--directions 30,90,150] [--random 4] [--hold-steps 5] [--max-steps 50]
        [--seed 0] [--policy MODEL.zip ...] [--max-iterations 40] [--overwrite]

Records in the LBM (default preset "refined") the baseline C-start towards each of --directions (deg) and
--random rollouts of uniform random actions held --hold-steps control steps each (seeded by --seed), each
--max-steps control steps long, and each --policy (a SAC model.zip, deterministic) towards each of
--directions; within each kind the 2nd, 4th, ... rollouts are held out of the fit. Then
fits MuJoCo's ellipsoid model (five coefficients per link group and an added-inertia factor per group) so
that the recorded actions, replayed open loop in MuJoCo from the same start, give the LBM's heading and
centre-of-mass trajectory (transfer.fluid_fit; docs/calibration.md). Writes into --out:
    rollouts/<name>.npz   each LBM rollout: actions and states (transfer.recordings)
    fluid.yaml            the fitted fluid config, with provenance and the errors before and after; use it
                          with --fluid-config FILE (training.pretrain, evaluation.evaluate, ...)
    report.md             trajectory errors per set and per rollout, the fitted parameters
A rerun of the same command reuses the recordings it finds (resume after an interruption). A folder that
already holds fluid.yaml or report.md needs --overwrite (refit; the matching recordings are still reused,
those recorded with other settings are recorded again). Bad input exits with status 2 before anything is
written.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import mujoco
import numpy as np
import scipy

from evaluation.cli import UsageError, fail, make_env
from evaluation.evaluate import glue_negative_directions
from evaluation.protocol import ProtocolError, parse_directions
from fidelity import fluid_config
from fidelity.cli import add_fidelity_args, fidelity_options
from fidelity.fluid_config import COEF_NAMES, GROUPS, FluidConfig
from models.baseline import BaselineParams
from models.controller import ControllerError, load_sac
from training.task import TaskConfig
from transfer import fluid_fit, recordings
from transfer.recordings import Recording, RolloutSpec

OUTPUTS = ("rollouts", "fluid.yaml", "report.md")
MUJOCO_DEFAULT = "MuJoCo inertia model (the env's default)"
ELLIPSOID_DEFAULT = "MuJoCo ellipsoid model, default coefficients"
CALIBRATED = "calibrated"


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m transfer.calibrate", description=__doc__.split("\n\n")[0])
    add_fidelity_args(ap, default_sim="lbm")
    ap.add_argument("--directions", default="30,90,150",
                    help="escape directions of the baseline rollouts, deg: A:B:STEP or a comma list "
                         "(default 30,90,150)")
    ap.add_argument("--random", type=int, default=4, help="random-action rollouts (default 4)")
    ap.add_argument("--hold-steps", type=int, default=5,
                    help="control steps each random action is held (default 5, i.e. 0.1 s)")
    ap.add_argument("--max-steps", type=int, default=TaskConfig().max_steps,
                    help=f"control steps per rollout (default {TaskConfig().max_steps}, the whole episode)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random actions (default 0)")
    ap.add_argument("--policy", type=Path, action="append", default=[], metavar="MODEL.zip",
                    help="also record this SAC policy towards each direction (repeatable; fit and held out "
                         "alternately, as the other kinds)")
    ap.add_argument("--max-iterations", type=int, default=40,
                    help="optimizer iterations, each 19 MuJoCo replays of the fit set (default 40)")
    ap.add_argument("--out", type=Path, required=True, help="output folder, e.g. runs/calibrate/refined")
    ap.add_argument("--overwrite", action="store_true",
                    help="refit in a folder that holds a calibration; re-record mismatching recordings")
    return ap.parse_args(glue_negative_directions(argv))


def lbm_options(args: argparse.Namespace) -> tuple[dict, dict]:
    """(the LBM options given, with the default preset; the resolved LBMConfig as a JSON-ready dict)."""
    if args.sim != "lbm":
        raise UsageError(f"--sim {args.sim}: the calibration records in the LBM; drop --sim or pass "
                         "--sim lbm")
    mujoco_flags = [flag for flag, value in (("--fluid-model", args.fluid_model),
                                             ("--fluid-config", args.fluid_config),
                                             ("--randomize", args.randomize)) if value is not None]
    if mujoco_flags:
        raise UsageError(f"{', '.join(mujoco_flags)} configure the MuJoCo fidelity, which the calibration "
                         "fits from MuJoCo's defaults; drop them (LBM options: --resolution, --lattice, "
                         "--lbm)")
    options = {"resolution": "refined", **fidelity_options(args)}
    from fidelity.lbm.physics import make_config  # imports Taichi, initializes nothing

    try:
        config = make_config(**options)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"LBM options {options}: {exc}") from exc
    return options, jsonable(asdict(config))


def jsonable(value):
    """Tuples -> lists, recursively (what YAML and JSON give back)."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return value


def check_numbers(args: argparse.Namespace) -> list[float]:
    try:
        directions = parse_directions(args.directions)
    except ProtocolError as exc:
        raise UsageError(str(exc)) from exc
    episode = TaskConfig().max_steps
    checks = ((args.random >= 0, f"--random {args.random}: give 0 or more random-action rollouts"),
              (args.hold_steps >= 1, f"--hold-steps {args.hold_steps}: give at least 1"),
              (1 <= args.max_steps <= episode,
               f"--max-steps {args.max_steps}: give 1 to {episode} (one episode)"),
              (args.max_iterations >= 1, f"--max-iterations {args.max_iterations}: give at least 1"))
    for ok, message in checks:
        if not ok:
            raise UsageError(message)
    return directions


def check_policies(paths: list[Path], env) -> None:
    """Each --policy loads as a SAC model with the env's spaces (the LBM env has the MuJoCo env's)."""
    for path in paths:
        try:
            load_sac(path, env)
        except ControllerError as exc:
            raise UsageError(f"--policy {path}: {exc}") from exc


def check_out(out: Path, overwrite: bool) -> None:
    """A new folder, or one of this command's own (resume), refit only with --overwrite; creates nothing."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory; choose a directory path")
    if not out.is_dir():
        return
    foreign = sorted(p.name for p in out.iterdir() if p.name not in OUTPUTS)
    if foreign:
        raise UsageError(f"--out {out} holds {foreign}, which this command does not write; choose a new "
                         "folder or one written by python -m transfer.calibrate")
    done = [name for name in OUTPUTS[1:] if (out / name).exists()]
    if done and not overwrite:
        raise UsageError(f"--out {out} already holds {done}; pass --overwrite to refit there (recordings "
                         "that match are reused) or choose a new folder")


def existing_recordings(out: Path, specs: list[RolloutSpec], metas: dict[str, dict],
                        overwrite: bool) -> dict[str, Recording]:
    """The recordings in out/rollouts that match their request; a mismatch is an error unless `overwrite`."""
    found = {}
    for spec in specs:
        path = out / "rollouts" / f"{spec.name}.npz"
        if not path.exists():
            continue
        try:
            rec = recordings.load(path)
            problem = recordings.differences(rec.meta, metas[spec.name])
        except ValueError as exc:
            rec, problem = None, [str(exc)]
        if not problem:
            found[spec.name] = rec
        elif not overwrite:
            raise UsageError(f"{path} was recorded with other settings (differs in {problem}); rerun with "
                             "the options it was made with, pass --overwrite to record it again, or choose a "
                             "new --out")
    return found


def record_missing(env, out: Path, missing: list[RolloutSpec], metas: dict[str, dict],
                   found: dict[str, Recording]) -> dict[str, Recording]:
    """Record the `missing` specs in the LBM `env`, save each; returns all recordings by name."""
    (out / "rollouts").mkdir(parents=True, exist_ok=True)
    for k, spec in enumerate(missing, start=1):
        t0 = time.perf_counter()
        rec = recordings.record(env, spec, metas[spec.name])
        recordings.save(out / "rollouts" / f"{spec.name}.npz", rec)
        found[spec.name] = rec
        print(f"recorded {spec.name} ({len(rec.actions)} steps, {time.perf_counter() - t0:.0f} s wall) "
              f"[{k}/{len(missing)}]", flush=True)
    env.close()
    return found


def errors_by_model(recs: list[Recording], fitted: FluidConfig, envs: dict) -> dict:
    """Trajectory errors of `recs` under MuJoCo's defaults (both models) and the fitted config."""
    return {MUJOCO_DEFAULT: fluid_fit.trajectory_errors(envs["inertia"], recs),
            ELLIPSOID_DEFAULT: fluid_fit.trajectory_errors(envs["ellipsoid"], recs, fluid_fit.start_config()),
            CALIBRATED: fluid_fit.trajectory_errors(envs["ellipsoid"], recs, fitted)}


def rounded(value, digits: int = 6):
    """Floats to `digits` significant digits, recursively (the YAML's error figures)."""
    if isinstance(value, dict):
        return {k: rounded(v, digits) for k, v in value.items()}
    if isinstance(value, float):
        return float(f"{value:.{digits}g}")
    return value


def provenance(argv: list[str], options: dict, lbm: dict, sets: dict[str, list[RolloutSpec]],
               errors: dict, result: fluid_fit.FitResult) -> dict:
    def describe(spec: RolloutSpec) -> dict:
        info = {"name": spec.name, "kind": spec.kind,
                "escape_direction_deg": round(math.degrees(spec.escape_direction), 9),
                "heading_deg": round(math.degrees(spec.heading), 9), "steps": spec.max_steps}
        if spec.kind == "policy":
            info["policy"] = spec.policy
        return info | ({"seed": spec.seed, "hold_steps": spec.hold_steps} if spec.kind == "random" else {})

    return {
        "created_by": "python -m transfer.calibrate " + " ".join(a for a in argv if a != "--overwrite"),
        "lbm": {"options": jsonable(options), "config": lbm},
        "rollouts": {name: [describe(s) for s in specs] for name, specs in sets.items()},
        "objective": "mean over every sample of (|X_mujoco - X_lbm| / 0.32 m)^2 + "
                     "wrap(psi_mujoco - psi_lbm)^2 (X centre of mass, psi heading in rad), recorded actions "
                     "replayed open loop",
        "optimizer": result.optimizer | {"objective_start": result.objective_start,
                                         "objective_end": result.objective},
        "errors": rounded({name: {model: e["all"] for model, e in by_model.items()}
                           for name, by_model in errors.items()}),
        "versions": {"mujoco": mujoco.__version__, "numpy": np.__version__, "scipy": scipy.__version__},
    }


def report(argv: list[str], out: Path, options: dict, sets: dict[str, list[RolloutSpec]], errors: dict,
           result: fluid_fit.FitResult) -> str:
    """report.md: the errors per set and per rollout, the fitted parameters and the optimizer's summary."""
    lines = ["# MuJoCo fluid calibration against the LBM", "",
             f"`python -m transfer.calibrate {' '.join(argv)}`", "",
             f"LBM options: `{jsonable(options)}`. Rollouts: {len(sets['fit'])} fitted, "
             f"{len(sets['held_out'])} held out; errors are those of the recorded actions replayed open loop "
             "in MuJoCo from the same start (docs/calibration.md).", ""]
    policies = sorted({(s.name.split("_")[0], s.policy) for group in sets.values() for s in group
                       if s.kind == "policy"})
    if policies:
        named = ", ".join(f"{name} = `{path}`" for name, path in policies)
        lines += [f"Policies recorded: {named}.", ""]
    lines += ["## Trajectory error", "",
              "| set | MuJoCo model | RMS CoM error [BL] | RMS heading error [deg] | objective |",
              "|---|---|---:|---:|---:|"]
    for name, by_model in errors.items():
        for model, e in by_model.items():
            a = e["all"]
            if a:
                lines.append(f"| {name} | {model} | {a['rms_com_bl']:.4f} | {a['rms_heading_deg']:.2f} | "
                             f"{a['objective']:.5f} |")
    if not sets["held_out"]:
        lines += ["", "No rollout was held out (each kind needs two or more rollouts for that)."]
    lines += ["", "## Per rollout", "",
              "RMS CoM error [BL] / RMS heading error [deg] / final CoM error [BL] / final heading error "
              "[deg].", "",
              f"| rollout | set | kind | direction [deg] | steps | {MUJOCO_DEFAULT} | {ELLIPSOID_DEFAULT} | "
              f"{CALIBRATED} |", "|---|---|---|---:|---:|---|---|---|"]
    for name, specs in sets.items():
        for spec in specs:
            cells = []
            for e in errors[name].values():
                r = e["per_rollout"][spec.name]
                cells.append(f"{r['rms_com_bl']:.3f} / {r['rms_heading_deg']:.1f} / "
                             f"{r['final_com_bl']:.3f} / {r['final_heading_deg']:.1f}")
            direction = f"{math.degrees(spec.escape_direction):g}" if spec.kind != "random" else "-"
            lines.append(f"| {spec.name} | {name} | {spec.kind} | {direction} | {spec.max_steps} | "
                         + " | ".join(cells) + " |")
    lines += ["", "## Fitted parameters", "",
              "| group | " + " | ".join(COEF_NAMES) + " | added inertia |", "|---|" + "---:|" * 6]
    default = fluid_fit.start_config().groups["head"]
    lines.append("| (MuJoCo defaults) | " + " | ".join(f"{c:g}" for c in default.fluidcoef) + " | 0 |")
    for group, params in result.config.groups.items():
        lines.append(f"| {group} ({', '.join(GROUPS[group])}) | "
                     + " | ".join(f"{c:.4g}" for c in params.fluidcoef) + f" | {params.added_inertia:.4g} |")
    opt = result.optimizer
    lines += ["", f"Optimizer: {opt['method']}, {opt['nfev']} iterations ({opt['njev']} Jacobians), status "
              f"{opt['status']}: {opt['message']} Objective {result.objective_start:.5f} -> "
              f"{result.objective:.5f} on the fit set; {opt['diverged_replays']} replays of trial parameters "
              "diverged in MuJoCo (penalized).", "",
              f"Use it: `python -m training.pretrain --fluid-config {out}/fluid.yaml --randomize`.", ""]
    return "\n".join(lines)


def write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    try:
        options, lbm = lbm_options(args)
        directions = check_numbers(args)
        check_out(args.out, args.overwrite)
        envs = {model: make_env("mujoco", {"fluid_model": model}) for model in ("inertia", "ellipsoid")}
        check_policies(args.policy, envs["inertia"])
        specs = recordings.plan(directions, args.random, args.seed, args.hold_steps, args.max_steps,
                                args.policy)
        control_dt = envs["ellipsoid"].unwrapped.physics.control_dt  # s, the recordings' sample spacing
        baseline = BaselineParams.from_yaml().to_dict()
        metas = {s.name: recordings.expected_meta(s, lbm, control_dt, baseline) for s in specs}
        found = existing_recordings(args.out, specs, metas, args.overwrite)
        missing = [spec for spec in specs if spec.name not in found]
        lbm_env = make_env("lbm", options) if missing else None  # some LBM options are checked only here
    except UsageError as exc:
        return fail(exc)
    if missing:
        found = record_missing(lbm_env, args.out, missing, metas, found)
    fit_specs, held_specs = recordings.split(specs)
    sets = {"fit": fit_specs, "held_out": held_specs}
    recs = {name: [found[s.name] for s in group] for name, group in sets.items()}
    t0 = time.perf_counter()
    result = fluid_fit.fit(envs["ellipsoid"], recs["fit"], args.max_iterations)
    print(f"fit: objective {result.objective_start:.5f} -> {result.objective:.5f} "
          f"({result.optimizer['nfev']} iterations, {time.perf_counter() - t0:.0f} s; "
          f"{result.optimizer['diverged_replays']} trial replays diverged)", flush=True)
    errors = {name: errors_by_model(group, result.config, envs) for name, group in recs.items()}
    header = ("MuJoCo fluid config fitted to LBM rollouts by python -m transfer.calibrate "
              "(docs/calibration.md).\nUse: --fluid-config FILE, or gymnasium.make('FishFastStart-v0', "
              "fluid_config=FILE).")
    doc = provenance(argv, options, lbm, sets, errors, result)
    write_text(args.out / "fluid.yaml", fluid_config.to_yaml(result.config, doc, header))
    write_text(args.out / "report.md",
               report(argv, args.out, options, sets, errors, result))
    for name, by_model in errors.items():
        for model in (ELLIPSOID_DEFAULT, CALIBRATED):
            a = by_model[model]["all"]
            if a:
                print(f"{name}: {model}: RMS CoM error {a['rms_com_bl']:.4f} BL, heading "
                      f"{a['rms_heading_deg']:.2f} deg", flush=True)
    print(f"wrote {args.out}/fluid.yaml, report.md, rollouts/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
