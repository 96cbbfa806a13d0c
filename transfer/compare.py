"""Compare the fidelities: the paper's protocol for the baseline and for pretrained, fine-tuned and
from-scratch SAC runs, in MuJoCo and in the LBM, written as one report.

    python -m transfer.compare --pretrained RUN [RUN ...] --finetuned RUN [RUN ...] --scratch RUN [RUN ...]
        [--directions 60,150] [--trials 2] [--seed 0] [--lbm KEY=VALUE ...] [--out DIR] [--overwrite]

The baseline runs in both fidelities, each --pretrained run (trained in MuJoCo) in MuJoCo and zero-shot in
the LBM, each --finetuned and --scratch run (trained in the LBM) in the LBM; several runs per role are
seeds. Each fidelity's options come from the runs' config.yaml (`env`): MuJoCo's from the pretrained runs,
the LBM's from the fine-tuned and scratch runs (those of a fidelity must agree; `randomize` is left out:
the protocol runs the nominal model), the env's defaults where no run gives them (`--lbm` sets the LBM's
then). Writes into --out (default runs/compare/<UTC time>; a non-empty one only with --overwrite):
    report.md     what was compared, fidelity settings, Table III per fidelity, zero-shot gap, steps to 90 %
    metrics.json  the same numbers, every trial, the learning curves
    learning_curves.png, gap.png, fig4_timeseries_<sim>.png, fig5_directions_<sim>.png
Every input (run folders, models and their spaces, options, --out) is checked before anything is
simulated or written. Definitions: transfer.compare_report, docs/transfer.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluation.cli import UsageError, check_out_dir, fail, make_env
from evaluation.curves import RunLog
from evaluation.evaluate import fig4_direction, glue_negative_directions, unique_names
from evaluation.metrics import STEADY_WINDOW_S
from evaluation.protocol import HEADING_JITTER_DEG, ProtocolError, parse_directions
from evaluation.results import metrics_document, run_protocol, summary
from fidelity.body import BODY_LENGTH
from fidelity.cli import lbm_option, run_env
from models.controller import Controller, ControllerError, load_sac
from models.load import load_controller
from training.runs import RunError, read_config, read_csv
from transfer.compare_report import (
    SIM_LABELS,
    learning_curve,
    learning_summary,
    report_markdown,
    zero_shot_gap,
)

# role (the option's name) -> (fidelity it is trained in, label in the tables)
ROLES = {"pretrained": ("mujoco", "pretrained"), "finetuned": ("lbm", "fine-tuned"),
         "scratch": ("lbm", "scratch")}
TRAINING_ONLY_OPTIONS = ("randomize",)  # env options that shape training, not the fidelity evaluated
OMITTED = {
    "pretrained": "No --pretrained runs: no pretrained rows in MuJoCo, no zero-shot rows in the LBM; the "
                  "zero-shot gap is the baseline's only.",
    "finetuned": "No --finetuned runs: no fine-tuned rows, no fine-tuned learning curve, no steps ratio.",
    "scratch": "No --scratch runs: no from-scratch rows, no threshold, so no LBM steps to 90 % and no ratio.",
}


@dataclass(frozen=True)
class Run:
    """A training run folder given as --pretrained, --finetuned or --scratch."""

    role: str
    folder: Path
    config: dict
    eval_log: RunLog | None  # eval.csv, for the runs trained in the LBM
    name: str = ""  # in the tables, e.g. "pretrained s0"

    @property
    def label(self) -> str:
        return ROLES[self.role][1]

    @property
    def init(self) -> str | None:
        """The pretrained model a fine-tuning run started from (config `finetune.init`)."""
        finetune = self.config.get("finetune")
        return str(finetune["init"]) if isinstance(finetune, dict) and finetune.get("init") else None

    @property
    def options(self) -> dict:
        """The fidelity options it was trained with, those that the evaluation uses."""
        env = run_env(self.config["env"])
        return {k: v for k, v in env.items() if k != "sim" and k not in TRAINING_ONLY_OPTIONS}


@dataclass(frozen=True)
class Job:
    """One controller to run through the protocol in one fidelity."""

    sim: str
    name: str
    controller: Controller
    zero_shot: bool = False  # a policy trained in the other fidelity


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m transfer.compare", description=__doc__.split("\n\n")[0])
    for role, (sim, label) in ROLES.items():
        ap.add_argument(f"--{role}", nargs="+", action="extend", type=Path, default=[], metavar="RUN",
                        help=f"{label} run folder(s) (trained in {sim}; several = seeds)")
    ap.add_argument("--directions", default="60,150",
                    help="target directions in deg: A:B:STEP (inclusive) or a comma list (default 60,150)")
    ap.add_argument("--trials", type=int, default=2, help="trials per direction (default 2)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the heading deviations (default 0)")
    ap.add_argument("--lbm", action="append", default=[], metavar="KEY=VALUE", type=lbm_option,
                    help="LBM option when no --finetuned/--scratch run gives them (e.g. resolution=fine)")
    ap.add_argument("--out", type=Path, default=None,
                    help="output directory (default runs/compare/<UTC time>)")
    ap.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out")
    return ap.parse_args(glue_negative_directions(argv))


def read_eval_log(folder: Path) -> RunLog:
    """Evaluation return (eval.csv `mean_return`) against env steps (`timesteps`) of one run."""
    rows = read_csv(folder / "eval.csv")
    if not rows or not {"timesteps", "mean_return"} <= set(rows[0]):
        raise UsageError(f"{folder}: no evaluation in eval.csv (columns timesteps, mean_return) yet; its "
                         "learning curve needs one: let the run reach its first evaluation")
    return RunLog(str(folder), np.array([float(r["timesteps"]) for r in rows]),
                  np.array([float(r["mean_return"]) for r in rows]))


def read_run(role: str, folder: Path) -> Run:
    """Check one run folder for its role: config.yaml, the fidelity it was trained in, model.zip, eval.csv."""
    flag, (sim, label) = f"--{role} {folder}", ROLES[role]
    if not folder.is_dir():
        raise UsageError(f"{flag}: no such folder; pass a run folder written by training.pretrain or "
                         "transfer.finetune")
    try:
        config = read_config(folder)
    except RunError as exc:
        raise UsageError(f"{flag}: {exc}") from exc
    if not isinstance(config, dict) or not isinstance(config.get("env"), dict):
        raise UsageError(f"{flag}: its config.yaml has no `env` mapping (sim and fidelity options); pass a "
                         "run folder written by training.pretrain or transfer.finetune")
    trained_in = config["env"].get("sim")
    if trained_in != sim:
        hint = ("pass runs trained in the LBM with --finetuned or --scratch" if role == "pretrained"
                else "pass runs trained in MuJoCo with --pretrained")
        raise UsageError(f"{flag}: it was trained in {trained_in!r} (config.yaml env.sim), but {label} runs "
                         f"are trained in {sim!r}; {hint}")
    run = Run(role, folder, config, None)
    if role == "finetuned" and run.init is None:
        raise UsageError(f"{flag}: its config.yaml has no finetune.init (the pretrained policy it started "
                         "from), so it is not a fine-tuning run; pass a run of transfer.finetune, or this "
                         "one with --scratch")
    if role == "scratch" and run.init is not None:
        raise UsageError(f"{flag}: it was fine-tuned from {run.init} (config.yaml finetune.init); pass it "
                         "with --finetuned")
    if not (folder / "model.zip").is_file():
        raise UsageError(f"{flag}: no model.zip, the run has not finished; let it finish (or --resume it)")
    return dataclasses.replace(run, eval_log=read_eval_log(folder) if sim == "lbm" else None)


def read_runs(args: argparse.Namespace) -> list[Run]:
    """Every run given, in role order, named "<label> s<seed>" (made unique with #2, #3 ...)."""
    given = [(role, folder) for role in ROLES for folder in getattr(args, role)]
    if not given:
        raise UsageError("no policy run given; pass at least one of --pretrained, --finetuned, --scratch RUN")
    seen: dict[Path, str] = {}
    for role, folder in given:
        if folder.resolve() in seen:
            raise UsageError(f"--{role} {folder}: given twice (also with --{seen[folder.resolve()]}); "
                             "pass each run once")
        seen[folder.resolve()] = role
    runs = [read_run(role, folder) for role, folder in given]
    names = unique_names([f"{r.label} s{r.config.get('seed', '?')}" for r in runs])
    return [dataclasses.replace(r, name=n) for r, n in zip(runs, names, strict=True)]


def common_options(runs: list[Run], sim: str) -> dict:
    """The options all `runs` (those trained in `sim`) were trained with; they must agree."""
    first = runs[0]
    for run in runs[1:]:
        if run.options != first.options:
            raise UsageError(
                f"the runs trained in {sim} disagree on its options: --{first.role} {first.folder} has "
                f"{first.options or 'the defaults'}, --{run.role} {run.folder} has "
                f"{run.options or 'the defaults'}; compare runs trained with the same {sim} settings")
    return first.options


def fidelity_settings(runs: list[Run], lbm: dict) -> dict[str, dict]:
    """Per fidelity the options to evaluate in and where they come from."""
    out = {}
    for sim in ("mujoco", "lbm"):
        mine = [r for r in runs if ROLES[r.role][0] == sim]
        if mine and sim == "lbm" and lbm:
            raise UsageError("--lbm sets the LBM options only when no --finetuned or --scratch run gives "
                             "them; drop it (the LBM runs' config.yaml sets them)")
        if mine:
            source = "from the config.yaml of " + ", ".join(f"`{r.folder}`" for r in mine)
            out[sim] = {"options": common_options(mine, sim), "source": source}
        elif sim == "lbm" and lbm:
            out[sim] = {"options": lbm, "source": "from --lbm"}
        else:
            out[sim] = {"options": {}, "source": "no run trained in it was given"}
    return out


def plan(runs: list[Run], envs: dict) -> list[Job]:
    """The baseline in each fidelity, pretrained runs in both, LBM runs in the LBM; models loaded and
    their spaces checked against each env."""
    jobs = []
    for sim, env in envs.items():
        jobs.append(Job(sim, "baseline", load_controller("baseline", env)))
        mine = [r for r in runs if sim == "lbm" or r.role == "pretrained"]
        jobs += [Job(sim, r.name, load_sac(r.folder / "model.zip", env), zero_shot=ROLES[r.role][0] != sim)
                 for r in mine]
    return jobs


def run_record(run: Run, pretrained: list[Run]) -> dict:
    """A run's line in metrics.json and in the report's table of what was compared."""
    record = {"role": run.label, "name": run.name, "folder": str(run.folder), "seed": run.config.get("seed"),
              "sim": run.config["env"]["sim"], "total_steps": run.config.get("total_steps"),
              "env": run.config["env"], "init": run.init}
    if run.init is not None:
        init = Path(run.init).resolve()
        record["init_among_pretrained"] = any(init in (p.folder.resolve(), (p.folder / "model.zip").resolve())
                                              for p in pretrained)
    return record


def pooled(results: list, runs: list[Run]) -> list:
    """The results with each run's controller name replaced by its role's label (seeds pooled)."""
    label = {r.name: r.label for r in runs}
    return [dataclasses.replace(r, controller=label.get(r.controller, r.controller)) for r in results]


def aggregates(results: list, protocol: dict) -> dict:
    """{controller: {direction: aggregate}} (metrics.json without the trials)."""
    doc = metrics_document(results, protocol)["controllers"]
    return {name: {d: v["aggregate"] for d, v in per_dir.items()} for name, per_dir in doc.items()}


def write_figures(out: Path, pooled_results: dict, gap: dict, curves: dict, learning: dict | None,
                  directions: list[float]) -> list[tuple[str, str]]:
    """Every figure of the report; returns (file name, caption) pairs."""
    from evaluation import figures  # matplotlib only once there is something to plot
    from transfer import compare_figures

    d4 = fig4_direction(directions)
    written = []
    if curves:
        compare_figures.learning_curves(curves, learning, out / "learning_curves.png")
        written.append(("learning_curves.png", "evaluation return against LBM env steps, mean ± 1 std over "
                        "seeds (thin: each run), dashed: the threshold, dots: where each curve reaches it"))
    compare_figures.gap_bars(gap, out / "gap.png")
    written.append(("gap.png", "zero-shot gap, LBM ÷ MuJoCo per metric over all directions (1 = no gap)"))
    for sim, rs in pooled_results.items():
        figures.timeseries(rs, d4, out / f"fig4_timeseries_{sim}.png")
        figures.direction_bars(rs, out / f"fig5_directions_{sim}.png")
        written += [(f"fig4_timeseries_{sim}.png", f"{SIM_LABELS[sim]}: direction error, forward speed "
                     f"and displacement against time at {d4:g}°, mean ± 1 std over trials (runs pooled)"),
                    (f"fig5_directions_{sim}.png", f"{SIM_LABELS[sim]}: per direction, bars of direction "
                     "error, max forward speed and displacement, mean ± SEM (runs pooled)")]
    return written


def evaluate_all(jobs: list[Job], envs: dict, directions: list[float], trials: int,
                 seed: int) -> tuple[dict, dict]:
    """({sim: the protocol's results of every job in that fidelity}, {sim: wall s}), printing which one
    runs."""
    results: dict[str, list] = {sim: [] for sim in envs}
    wall = dict.fromkeys(envs, 0.0)
    for i, job in enumerate(jobs, 1):
        print(f"[{i}/{len(jobs)}] {job.name} in {SIM_LABELS[job.sim]}{' (zero-shot)' * job.zero_shot}: "
              f"{len(directions)} direction(s) x {trials} trial(s)", flush=True)
        t0 = time.perf_counter()
        results[job.sim] += run_protocol(envs[job.sim], job.controller, job.name, directions, trials, seed)
        took = time.perf_counter() - t0
        wall[job.sim] += took
        print(f"    done in {took:.0f} s", flush=True)
    return results, wall


def write_outputs(out: Path, doc: dict, results: dict, runs: list[Run], pooled_results: dict,
                  curves: dict) -> list[tuple[str, str]]:
    """metrics.json, the figures, then report.md; returns the figures written."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    figs = write_figures(out, pooled_results, doc["zero_shot_gap"], curves, doc["learning"],
                         doc["protocol"]["directions_deg"])
    several = any(sum(r.role == role for r in runs) > 1 for role in ROLES)
    (out / "report.md").write_text(report_markdown(doc, results, pooled_results if several else None, figs))
    return figs


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    try:
        directions = parse_directions(args.directions)
        if args.trials < 1:
            raise UsageError(f"--trials {args.trials}: need at least 1 trial per direction")
        now = datetime.datetime.now(datetime.timezone.utc)
        out = args.out or Path("runs/compare") / now.strftime("%Y%m%d-%H%M%S")
        check_out_dir(out, args.overwrite)
        runs = read_runs(args)
        settings = fidelity_settings(runs, dict(args.lbm))
        envs = {sim: make_env(sim, s["options"]) for sim, s in settings.items()}
        jobs = plan(runs, envs)
    except (UsageError, ProtocolError, ControllerError) as exc:
        return fail(exc)

    results, wall = evaluate_all(jobs, envs, directions, args.trials, args.seed)
    protocol = {"directions_deg": directions, "trials": args.trials, "seed": args.seed,
                "heading_jitter_deg": HEADING_JITTER_DEG, "steady_window_s": STEADY_WINDOW_S,
                "body_length_m": BODY_LENGTH, "control_dt_s": envs["mujoco"].unwrapped.physics.control_dt,
                "definitions": "docs/evaluation.md"}
    for env in envs.values():
        env.close()
    pooled_results = {sim: pooled(rs, runs) for sim, rs in results.items()}
    curves = {ROLES[role][1]: learning_curve(ROLES[role][1], logs) for role in ("finetuned", "scratch")
              if (logs := [r.eval_log for r in runs if r.role == role])}
    pretrained = [r for r in runs if r.role == "pretrained"]
    doc = {"command": shlex.join(["python", "-m", "transfer.compare", *argv]),
           "written_utc": now.strftime("%Y-%m-%d %H:%M:%S UTC"),
           "runs": [run_record(r, pretrained) for r in runs],
           "omitted": [note for role, note in OMITTED.items() if not getattr(args, role)],
           "fidelities": settings, "protocol": protocol, "wall_s": wall,
           "evaluations": {sim: metrics_document(rs, protocol)["controllers"] for sim, rs in results.items()},
           "pooled": {sim: aggregates(rs, protocol) for sim, rs in pooled_results.items()},
           "zero_shot_gap": zero_shot_gap(pooled_results["mujoco"], pooled_results["lbm"]),
           "learning": learning_summary(curves) if curves else None}
    figs = write_outputs(out, doc, results, runs, pooled_results, curves)

    for sim, rs in pooled_results.items():
        for name, s in summary(rs).items():
            print(f"{SIM_LABELS[sim]}, {name}: steady-state direction error mean {s['mean']:.1f} deg")
    ratio = (doc["learning"] or {}).get("ratio_finetuned_to_scratch")
    if ratio is not None:
        print(f"LBM steps to the threshold, fine-tuned / scratch: {ratio:.3f}")
    print(f"wrote {out}/report.md, metrics.json and {len(figs)} figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
