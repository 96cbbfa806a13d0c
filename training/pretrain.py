"""Pretrain the SAC fast-start policy (paper Table I) in a fidelity, usually the cheap MuJoCo one.

    python -m training.pretrain --sim mujoco                       # fast preset, 1e6 env steps
    python -m training.pretrain --preset paper --total-steps 200000 --seed 1
    python -m training.pretrain --resume runs/pretrain/<run>       # continue a killed run
    python -m training.pretrain --sim lbm --preset lbm --resolution refined --n-envs 2   # LBM from scratch

Presets and every SAC setting live in training/hparams.yaml; `--config FILE` overrides any of its keys
(same structure), the flags below override those. The run folder layout is described in
`training.runs`; `tensorboard --logdir runs/` shows the curves while it trains. Fidelity options
(`fidelity.cli`): --fluid-model/--fluid-config/--randomize for MuJoCo, --resolution/--lattice/--lbm KEY=VALUE
for the LBM. Several LBM envs run in worker processes, one Taichi runtime each, and `--workers N
[--ray-address ADDR]` puts N envs in local processes or on Ray actors (`training.workers`).
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import yaml

from fidelity.cli import add_fidelity_args, fidelity_options, pin_body, run_env
from training.config import RunConfig
from training.runs import (
    EVAL_SEED_OFFSET,
    CheckpointCallback,
    EpisodeLogCallback,
    EvalCallback,
    RunError,
    evaluate_policy_on_directions,
    latest_checkpoint,
    resume_config,
    rewind_logs,
    save_model,
    start_run,
)
from training.task import RewardWeights, TaskConfig
from training.versions import versions
from training.workers import (
    Hosting,
    WorkerError,
    add_worker_args,
    check_worker_args,
    evaluate_on_workers,
    hosting,
    make_workers,
    nominal,
    resume_hosting,
)

HPARAMS = Path(__file__).with_name("hparams.yaml")


def load_presets() -> dict:
    """hparams.yaml's presets, each with the paper's reward weights (training.task.RewardWeights)."""
    return {name: {**preset, "reward": asdict(RewardWeights())}
            for name, preset in yaml.safe_load(HPARAMS.read_text()).items()}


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
    fidelity: dict
    preset: str
    total_steps: int | None
    seed: int
    out: Path | None
    n_envs: int | None
    config: Path | None
    resume: Path | None
    device: str
    hosting: argparse.Namespace  # the worker flags (training.workers)


def parse_args(argv: list[str] | None, prog: str = "python -m training.pretrain") -> Args:
    presets = sorted(load_presets())
    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_fidelity_args(p)
    p.add_argument("--preset", choices=presets, default="fast", help="hyperparameter preset (default fast)")
    p.add_argument("--total-steps", type=int, help="env steps in total (default: the preset's, 1e6)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", type=Path,
                   help="new run folder (default runs/pretrain/<time>_<sim>_<preset>_s<seed>)")
    p.add_argument("--n-envs", type=int, help="parallel envs (default: the preset's)")
    add_worker_args(p)
    p.add_argument("--config", type=Path, help="YAML file overriding preset keys")
    p.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue a run from its last checkpoint")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    ns = p.parse_args(argv)
    if ns.total_steps is not None and ns.total_steps <= 0:
        p.error("--total-steps must be positive")
    if ns.n_envs is not None and ns.n_envs <= 0:
        p.error("--n-envs must be positive")
    check_worker_args(p, ns)
    fidelity = fidelity_options(ns)
    if ns.resume is not None and (ns.out is not None or ns.config is not None or fidelity):
        p.error("--resume continues a run with its own config.yaml; do not combine it with --out, --config "
                "or fidelity options")
    return Args(sim=ns.sim, fidelity=fidelity, preset=ns.preset, total_steps=ns.total_steps, seed=ns.seed,
                out=ns.out, n_envs=ns.workers or ns.n_envs, config=ns.config, resume=ns.resume,
                device=ns.device, hosting=ns)


def preset_config(preset: str, config: Path | None, total_steps: int | None,
                  n_envs: int | None) -> tuple[dict, dict]:
    """The preset's settings, then the --config file's, then the flags; and the file's overrides alone."""
    cfg, overrides = load_presets()[preset], {}
    if config is not None:
        if not config.is_file():
            raise RunError(f"--config {config}: no such file")
        overrides = yaml.safe_load(config.read_text()) or {}
        cfg = deep_update(cfg, overrides)
    for key, value in (("total_steps", total_steps), ("n_envs", n_envs)):
        if value is not None:
            cfg[key] = value
    return cfg, overrides


def resolve_config(args: Args) -> RunConfig:
    """The full run configuration: preset, then --config file, then flags."""
    cfg, _ = preset_config(args.preset, args.config, args.total_steps, args.n_envs)
    host = hosting(args.sim, int(cfg["n_envs"]), args.hosting)
    return RunConfig.from_dict({"preset": args.preset, "seed": args.seed, "device": args.device,
                                "env": {"sim": args.sim, **args.fidelity}, **cfg,
                                "workers": host and host.config(), "versions": versions()})


class RunEnvs:
    """A run's training VecEnv and its evaluation episodes: in a nominal env of their own in this process
    (`eval_env`), or spread over the workers (eval_env None)."""

    def __init__(self, venv, n_directions: int, eval_env=None):
        self.venv, self.n_directions, self.eval_env = venv, n_directions, eval_env

    @property
    def parallel_episodes(self) -> int:
        """Evaluation episodes that run at once."""
        return 1 if self.eval_env is not None else self.venv.num_envs

    def evaluate(self, model, n_directions: int | None = None) -> dict:
        """`evaluate_policy_on_directions`'s figures for `model` (n_directions: the run's)."""
        n = n_directions or self.n_directions
        if self.eval_env is None:
            return evaluate_on_workers(self.venv, model.policy, n)
        return evaluate_policy_on_directions(model, self.eval_env, n)

    def close(self) -> None:
        self.venv.close()
        if self.eval_env is not None:
            self.eval_env.close()


def make_envs(cfg: RunConfig, seed: int) -> RunEnvs:
    """The run's envs, env i seeded seed + i (each in a Monitor, for episode stats), evaluations seeded
    seed + 10,000.

    MuJoCo envs step in this process (DummyVecEnv: microseconds per step), evaluations in a nominal env (no
    domain randomization). With `workers` in the config (--workers, or several LBM envs) each env steps in
    a worker process, and the evaluation episodes are spread over them (`training.workers`).
    """
    import gymnasium
    from stable_baselines3.common.env_util import make_vec_env

    import training  # noqa: F401  (registers the env)

    options, n_envs = {**run_env(cfg.env), "task": TaskConfig(weights=cfg.reward)}, cfg.n_envs
    if cfg.workers is not None:
        host = Hosting.from_config(cfg.workers)
        return RunEnvs(make_workers(options, n_envs, seed, host), cfg.eval_directions)
    venv = make_vec_env("FishFastStart-v0", n_envs=n_envs, seed=seed, env_kwargs=options)
    eval_env = gymnasium.make("FishFastStart-v0", **nominal(options))
    eval_env.reset(seed=seed + EVAL_SEED_OFFSET)
    return RunEnvs(venv, cfg.eval_directions, eval_env)


def check_fidelity(env_options: dict) -> dict:
    """Build the fidelity once: an unavailable or misconfigured one fails before any file is written.
    Returns `env_options` as the run records them (`fidelity.cli.pin_body`)."""
    from fidelity import make_physics

    options = dict(env_options)
    try:
        physics = make_physics(options.pop("sim"), **options)
    except (TypeError, ValueError) as err:
        raise RunError(f"cannot build the {env_options['sim']} fidelity: {err}") from err
    physics.close()
    return pin_body(env_options, physics)


def default_out(cfg: RunConfig) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs/pretrain") / f"{stamp}_{cfg.sim}_{cfg.preset}_s{cfg.seed}"


def new_sac(cfg: RunConfig, venv, run_dir: Path):
    """A fresh SAC with the run's settings (Table I / the preset), logging to run_dir/tb."""
    from stable_baselines3 import SAC

    return SAC("MlpPolicy", venv, policy_kwargs={"net_arch": list(cfg.net_arch)},
               tensorboard_log=str(run_dir / "tb"), seed=cfg.seed, device=cfg.device, verbose=0,
               **asdict(cfg.sac))


def estimate_wall_time(model, envs: RunEnvs, cfg: RunConfig, remaining: int) -> str:
    """Time one episode of the training envs (stepped together, random actions, after a first step, which
    compiles the LBM kernels) and one round of evaluation episodes (as many as run at once); extrapolate
    to `remaining` env steps and their evaluations (gradient updates not included)."""
    venv = envs.venv

    def random_actions():
        return [venv.action_space.sample() for _ in range(venv.num_envs)]

    venv.reset()
    venv.step(random_actions())
    t0 = time.perf_counter()
    steps, done = 0, False
    while not done:  # until the first env ends its episode
        steps += 1
        done = any(venv.step(random_actions())[2])
    step_s = (time.perf_counter() - t0) / steps  # one step of all envs together
    if envs.eval_env is not None:  # its first step compiles
        envs.eval_env.reset()
        envs.eval_env.step(envs.eval_env.action_space.sample())
    t0 = time.perf_counter()
    envs.evaluate(model, envs.parallel_episodes)
    round_s = time.perf_counter() - t0
    evals = remaining // cfg.eval_every + 1
    rounds = -(-cfg.eval_directions // envs.parallel_episodes)
    total = remaining / venv.num_envs * step_s + evals * rounds * round_s
    return (f"one control step of {venv.num_envs} env(s) together {1e3 * step_s:.0f} ms, "
            f"{envs.parallel_episodes} evaluation episode(s) together {round_s:.1f} s: {remaining} env steps "
            f"and {evals} evaluations of {cfg.eval_directions} episodes take about {_duration(total)}, "
            "plus the gradient updates")


def _duration(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds > 5400 else f"{seconds / 60:.0f} min"


def train(run_dir: Path, cfg: RunConfig, resume: bool, new_model=new_sac, algorithm=None) -> Path:
    """Train (or continue) the run in `run_dir` to `cfg.total_steps`; returns the final model path.

    `new_model(cfg, venv, run_dir)` builds the model of a new run (default: a fresh SAC); a resumed
    run loads its checkpoint with `algorithm.load` (default SAC).
    """
    import torch
    from stable_baselines3 import SAC

    algorithm = algorithm or SAC
    torch.set_num_threads(cfg.torch_threads)
    start_steps = 0
    if resume:
        model_path, buffer_path, start_steps = latest_checkpoint(run_dir)
        discarded = rewind_logs(run_dir, start_steps)
        if discarded is not None:
            print(f"logs cut back to the checkpoint at {start_steps} env steps; "
                  f"what the stopped process logged after it is kept in {discarded}")
    remaining = cfg.total_steps - start_steps
    envs = make_envs(cfg, seed=cfg.seed + start_steps)
    venv = envs.venv
    if resume:
        model = algorithm.load(model_path, env=venv, device=cfg.device)
        model.load_replay_buffer(buffer_path)
        print(f"resuming {run_dir} at {start_steps} env steps ({max(remaining, 0)} to go)")
    else:
        model = new_model(cfg, venv, run_dir)
    checkpoint = CheckpointCallback(run_dir, cfg.checkpoint_every)
    evaluation = EvalCallback(run_dir, envs.evaluate, cfg.eval_every)
    if not resume:  # the untrained (or pretrained) policy: the learning curve's first point, at step 0
        evaluation.evaluate(model)
    if remaining > 0:
        if cfg.sim != "mujoco":
            print(f"timing: {estimate_wall_time(model, envs, cfg, remaining)}", flush=True)
        try:
            model.learn(total_timesteps=remaining, reset_num_timesteps=not resume, tb_log_name="sac",
                        callback=[EpisodeLogCallback(run_dir), evaluation, checkpoint], progress_bar=True)
        except WorkerError as err:
            envs.close()
            raise WorkerError(f"{err}. The run's last checkpoint is kept: continue it with --resume "
                              f"{run_dir}") from err
        checkpoint.save()
    print(f"evaluation at {model.num_timesteps} env steps: {evaluation.evaluate(model)}")
    final = run_dir / "model.zip"
    save_model(model, final)
    envs.close()
    return final


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.resume is not None:
            run_dir = args.resume
            config = resume_hosting(run_dir, resume_config(run_dir, args.total_steps), args.hosting)
            final = train(run_dir, RunConfig.from_dict(config, f"{run_dir}/config.yaml"), resume=True)
        else:
            cfg = resolve_config(args)
            cfg = replace(cfg, env=check_fidelity(cfg.env))
            run_dir = args.out or default_out(cfg)
            start_run(run_dir, cfg.to_dict())
            final = train(run_dir, cfg, resume=False)
    except RunError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"saved {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
