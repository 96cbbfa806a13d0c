"""Pretrain the SAC fast-start policy (paper Table I) in a fidelity, usually the cheap MuJoCo one.

    python -m training.pretrain --sim mujoco                       # fast preset, 1e6 env steps
    python -m training.pretrain --preset paper --total-steps 200000 --seed 1
    python -m training.pretrain --resume runs/pretrain/<run>       # continue a killed run

Presets and every SAC setting live in training/hparams.yaml; `--config FILE` overrides any of its keys
(same structure), the flags below override those. The run folder layout is described in
`training.runs`; `tensorboard --logdir runs/` shows the curves while it trains.
"""

from __future__ import annotations

import argparse
import copy
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from fidelity import SIMS
from training.runs import (
    CheckpointCallback,
    EpisodeLogCallback,
    EvalCallback,
    RunError,
    latest_checkpoint,
    read_config,
    rewind_logs,
    save_model,
    write_config,
)

HPARAMS = Path(__file__).with_name("hparams.yaml")


def load_presets() -> dict:
    return yaml.safe_load(HPARAMS.read_text())


def deep_update(base: dict, overrides: dict, where: str = "") -> dict:
    """Recursively merge `overrides` into a copy of `base`; unknown keys are an error."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if key not in out:
            raise RunError(f"unknown config key {where + key!r}; known keys: {sorted(out)}")
        if isinstance(out[key], dict) and isinstance(value, dict):
            out[key] = deep_update(out[key], value, where=f"{where}{key}.")
        else:
            out[key] = value
    return out


@dataclass
class Args:
    """Command-line arguments of `training.pretrain` (see --help)."""

    sim: str
    preset: str
    total_steps: int | None
    seed: int
    out: Path | None
    n_envs: int | None
    config: Path | None
    resume: Path | None
    fluid_model: str | None
    device: str


def parse_args(argv: list[str] | None, prog: str = "python -m training.pretrain") -> Args:
    presets = sorted(load_presets())
    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sim", choices=SIMS, default="mujoco", help="fidelity to train in (default mujoco)")
    p.add_argument("--preset", choices=presets, default="fast", help="hyperparameter preset (default fast)")
    p.add_argument("--total-steps", type=int, help="env steps in total (default: the preset's, 1e6)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", type=Path,
                   help="new run folder (default runs/pretrain/<time>_<sim>_<preset>_s<seed>)")
    p.add_argument("--n-envs", type=int, help="parallel envs (default: the preset's)")
    p.add_argument("--config", type=Path, help="YAML file overriding preset keys")
    p.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue a run from its last checkpoint")
    p.add_argument("--fluid-model", choices=("inertia", "ellipsoid"), help="MuJoCo fluid model (mujoco sim)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    ns = p.parse_args(argv)
    if ns.total_steps is not None and ns.total_steps <= 0:
        p.error("--total-steps must be positive")
    if ns.n_envs is not None and ns.n_envs <= 0:
        p.error("--n-envs must be positive")
    if ns.resume is not None and (ns.out is not None or ns.config is not None):
        p.error("--resume continues a run with its own config.yaml; do not combine it with --out/--config")
    return Args(**vars(ns))


def resolve_config(args: Args) -> dict:
    """The full run configuration: preset, then --config file, then flags."""
    cfg = load_presets()[args.preset]
    if args.config is not None:
        if not args.config.is_file():
            raise RunError(f"--config {args.config}: no such file")
        cfg = deep_update(cfg, yaml.safe_load(args.config.read_text()) or {})
    if args.total_steps is not None:
        cfg["total_steps"] = args.total_steps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    env_options = {"sim": args.sim}
    if args.fluid_model is not None:
        env_options["fluid_model"] = args.fluid_model
    return {"preset": args.preset, "seed": args.seed, "device": args.device, "env": env_options, **cfg,
            "versions": _versions()}


def _versions() -> dict:
    import gymnasium
    import mujoco
    import stable_baselines3
    import torch

    versions = {"python": platform.python_version(), "mujoco": mujoco.__version__, "torch": torch.__version__,
                "stable_baselines3": stable_baselines3.__version__, "gymnasium": gymnasium.__version__}
    return {name: str(version) for name, version in versions.items()}


def make_envs(cfg: dict, seed: int):
    """Training VecEnv (each env in a Monitor, for episode stats) and a single evaluation env."""
    import gymnasium
    from stable_baselines3.common.env_util import make_vec_env

    import training  # noqa: F401  (registers the env)

    options = dict(cfg["env"])
    venv = make_vec_env("FishFastStart-v0", n_envs=cfg["n_envs"], seed=seed, env_kwargs=options)
    eval_env = gymnasium.make("FishFastStart-v0", **options)
    eval_env.reset(seed=seed + 10_000)
    return venv, eval_env


def check_fidelity(env_options: dict) -> None:
    """Build the fidelity once: an unavailable or misconfigured one fails before any file is written."""
    from fidelity import make_physics

    options = dict(env_options)
    try:
        make_physics(options.pop("sim"), **options).close()
    except (TypeError, ValueError) as err:
        raise RunError(f"cannot build the {env_options['sim']} fidelity: {err}") from err


def default_out(cfg: dict) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs/pretrain") / f"{stamp}_{cfg['env']['sim']}_{cfg['preset']}_s{cfg['seed']}"


def train(run_dir: Path, cfg: dict, resume: bool) -> Path:
    """Train (or continue) the run in `run_dir` to cfg['total_steps']; returns the final model path."""
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(int(cfg["torch_threads"]))
    start_steps = 0
    if resume:
        model_path, buffer_path, start_steps = latest_checkpoint(run_dir)
        discarded = rewind_logs(run_dir, start_steps)
        if discarded is not None:
            print(f"logs cut back to the checkpoint at {start_steps} env steps; "
                  f"what the stopped process logged after it is kept in {discarded}")
    remaining = int(cfg["total_steps"]) - start_steps
    venv, eval_env = make_envs(cfg, seed=int(cfg["seed"]) + start_steps)
    if resume:
        model = SAC.load(model_path, env=venv, device=cfg["device"])
        model.load_replay_buffer(buffer_path)
        print(f"resuming {run_dir} at {start_steps} env steps ({max(remaining, 0)} to go)")
    else:
        model = SAC("MlpPolicy", venv, policy_kwargs={"net_arch": list(cfg["net_arch"])},
                    tensorboard_log=str(run_dir / "tb"), seed=int(cfg["seed"]), device=cfg["device"],
                    verbose=0, **cfg["sac"])
    checkpoint = CheckpointCallback(run_dir, int(cfg["checkpoint_every"]))
    evaluation = EvalCallback(run_dir, eval_env, int(cfg["eval_every"]), int(cfg["eval_directions"]))
    if remaining > 0:
        model.learn(total_timesteps=remaining, reset_num_timesteps=not resume, tb_log_name="sac",
                    callback=[EpisodeLogCallback(run_dir), evaluation, checkpoint], progress_bar=True)
        checkpoint.save()
    print(f"evaluation at {model.num_timesteps} env steps: {evaluation.evaluate(model)}")
    final = run_dir / "model.zip"
    save_model(model, final)
    venv.close()
    eval_env.close()
    return final


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.resume is not None:
            run_dir = args.resume
            if not run_dir.is_dir():
                raise RunError(f"--resume {run_dir}: no such run folder")
            cfg = read_config(run_dir)
            latest_checkpoint(run_dir)  # fail before touching anything
            if args.total_steps is not None and args.total_steps != cfg["total_steps"]:
                cfg["total_steps"] = args.total_steps
                write_config(run_dir, cfg)
            final = train(run_dir, cfg, resume=True)
        else:
            cfg = resolve_config(args)
            check_fidelity(cfg["env"])
            run_dir = args.out or default_out(cfg)
            if run_dir.exists() and any(run_dir.iterdir()):
                raise RunError(f"--out {run_dir} exists and is not empty; choose a new folder, "
                               f"or continue it with --resume {run_dir}")
            run_dir.mkdir(parents=True, exist_ok=True)
            write_config(run_dir, cfg)
            final = train(run_dir, cfg, resume=False)
    except RunError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"saved {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
