"""Fine-tune a pretrained SAC policy in another fidelity, usually the LBM: the mission's second stage.

    python -m transfer.finetune --init runs/pretrain/<run> --sim lbm --resolution refined
    python -m transfer.finetune --init runs/pretrain/<run>/model.zip --buffer 0.1 --critic-warmup 2000
    python -m transfer.finetune --resume runs/finetune/<run>            # continue a killed run
    python -m transfer.finetune --init runs/pretrain/<run> --workers 8 --ray-address auto   # on Ray

The pretrained actor, critics, target critics and entropy temperature are loaded into the LBM env; the
run folder is that of training.pretrain (config.yaml with versions and the --init provenance, checkpoints
with the replay buffer, episodes.csv, eval.csv, TensorBoard, --resume). Env steps are counted from 0 in
the new fidelity, so the learning curve is against LBM steps (eval.csv's first row, at step 0, is the
zero-shot policy). SAC settings come from the preset (default `lbm`, training/hparams.yaml) and --config,
applied to the loaded model; its learning rate and temperature stay the pretrained ones unless
--learning-rate / --ent-coef say otherwise.

Transfer options:
  --buffer keep|drop|FRACTION   the pretraining run's replay buffer (its last checkpoint): all of it, none
                                (default), or a random fraction, ahead of the LBM transitions
  --critic-warmup STEPS         LBM env steps of critic-only updates (actor and temperature held) once
                                updates start; updates start at once with a carried buffer, after one
                                batch of LBM transitions without one. Exploration uses the pretrained
                                policy from the first step (no uniform-random warm-up actions).
  --ent-coef keep|VALUE|auto:VALUE   the pretrained, auto-tuned temperature (default); a fixed one; or
                                auto-tuning restarted from VALUE
  --anchor-weight W             pull the actor's actions towards the pretrained actor's (a behaviour-cloning
  --anchor-steps STEPS          term of weight W, default 1, falling linearly to 0 over STEPS env steps,
                                default 3000, once the actor starts; FinetuneSAC): keeps the first updates
                                from undoing the pretraining (the early dip, docs/transfer.md); 0: off
"""

from __future__ import annotations

import argparse
import hashlib
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fidelity.cli import add_fidelity_args, fidelity_options
from models.controller import ControllerError, check_spaces
from training.config import RunConfig
from training.env import action_space, observation_space
from training.pretrain import check_fidelity, load_presets, preset_config, train
from training.runs import RunError, latest_checkpoint, read_config, resume_config, start_run
from training.versions import versions
from training.workers import add_worker_args, check_worker_args, hosting, resume_hosting
from transfer import replay
from transfer.finetune_sac import FinetuneSAC


@dataclass(frozen=True)
class Init:
    """The pretrained policy to start from: its model.zip, and the run folder holding it (if any)."""

    model: Path
    run: Path | None

    @classmethod
    def find(cls, path: Path) -> Init:
        model = path / "model.zip" if path.is_dir() else path
        if not model.is_file() or model.suffix != ".zip":
            raise RunError(f"--init {path}: no model.zip there; give a finished pretraining run folder or "
                           "the path of a SAC model.zip (a checkpoint: RUN/checkpoints/<steps>/model.zip)")
        run = next((p for p in (model.parent, model.parent.parent.parent) if (p / "config.yaml").is_file()),
                   None)
        return cls(model, run)

    def buffer(self):
        """The replay buffer of the pretraining run's last checkpoint."""
        from stable_baselines3.common.save_util import load_from_pkl

        if self.run is None:
            raise RunError(f"--init {self.model} is not inside a run folder, so it has no replay buffer to "
                           "carry over; use --buffer drop or --init RUN_DIR")
        return load_from_pkl(latest_checkpoint(self.run)[1])


def parse_buffer(text: str) -> str | float:
    if text in ("keep", "drop"):
        return text
    try:
        fraction = float(text)
    except ValueError:
        fraction = math.nan
    if not 0.0 < fraction < 1.0:
        raise argparse.ArgumentTypeError(f"--buffer {text!r}: use keep, drop or a fraction in (0, 1)")
    return fraction


def parse_ent_coef(text: str) -> str | float:
    value = text.removeprefix("auto:")
    if text == "keep":
        return text
    try:
        if float(value) > 0:
            return text if text.startswith("auto:") else float(value)
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"--ent-coef {text!r}: use keep, a positive VALUE or auto:VALUE")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m transfer.finetune", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--init", type=Path, metavar="RUN_DIR|MODEL.zip", help="the pretrained policy")
    add_fidelity_args(p, default_sim="lbm")
    p.add_argument("--preset", choices=sorted(load_presets()), default="lbm",
                   help="SAC settings and budget (default lbm: 20,000 env steps)")
    p.add_argument("--config", type=Path, help="YAML file overriding preset keys")
    p.add_argument("--total-steps", type=int, help="env steps in the new fidelity (default: the preset's)")
    p.add_argument("--n-envs", type=int, help="parallel envs, one process each for the LBM")
    add_worker_args(p)
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--buffer", type=parse_buffer, default="drop", help="keep, drop (default) or FRACTION")
    p.add_argument("--critic-warmup", type=int, default=1000, metavar="STEPS",
                   help="critic-only updates for this many env steps (default 1000)")
    p.add_argument("--anchor-weight", type=float, default=1.0, metavar="W",
                   help="weight of the pull towards the pretrained actions once the actor starts (default 1; "
                        "0: none)")
    p.add_argument("--anchor-steps", type=int, default=3000, metavar="STEPS",
                   help="env steps over which the anchor's weight falls to 0 (default 3000)")
    p.add_argument("--learning-rate", type=float, help="learning rate (default: the pretrained one)")
    p.add_argument("--ent-coef", type=parse_ent_coef, default="keep",
                   help="keep (default), VALUE or auto:VALUE")
    p.add_argument("--out", type=Path, help="new run folder (default runs/finetune/<time>_<sim>_s<seed>)")
    p.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue a run from its last checkpoint")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    ns = p.parse_args(argv)
    for name in ("total_steps", "n_envs", "learning_rate"):
        if getattr(ns, name) is not None and getattr(ns, name) <= 0:
            p.error(f"--{name.replace('_', '-')} must be positive")
    for name in ("critic_warmup", "anchor_weight", "anchor_steps"):
        if getattr(ns, name) < 0:
            p.error(f"--{name.replace('_', '-')} must be >= 0")
    check_worker_args(p, ns)
    ns.n_envs = ns.workers or ns.n_envs
    if ns.resume is None and ns.init is None:
        p.error("give --init RUN_DIR|MODEL.zip (the pretrained policy), or --resume RUN_DIR")
    if ns.resume is not None and (ns.init is not None or ns.out is not None or ns.config is not None
                                  or fidelity_options(ns)):
        p.error("--resume continues a run with its own config.yaml; do not combine it with --init, --out, "
                "--config or fidelity options")
    return ns


def resolve_config(args: argparse.Namespace, init: Init, init_data: dict) -> RunConfig:
    """Preset, --config, flags, and the provenance of the pretrained policy."""
    cfg, overrides = preset_config(args.preset, args.config, args.total_steps, args.n_envs)
    if "net_arch" not in overrides:  # the pretrained networks, unless the config names others
        cfg["net_arch"] = list(init_data.get("policy_kwargs", {}).get("net_arch", []))
    init_cfg = read_config(init.run) if init.run is not None else {}
    if "reward" not in overrides and "reward" in init_cfg:  # the critic learned the pretrain's reward
        cfg["reward"] = init_cfg["reward"]
    provenance = {
        "init": str(init.model), "init_sha256": hashlib.sha256(init.model.read_bytes()).hexdigest(),
        "init_run": str(init.run) if init.run is not None else None,
        "init_steps": int(init_data["num_timesteps"]), "init_env": init_cfg.get("env"),
        "init_preset": init_cfg.get("preset"), "init_seed": init_cfg.get("seed"),
        "buffer": args.buffer, "critic_warmup": args.critic_warmup,
        "anchor_weight": args.anchor_weight, "anchor_steps": args.anchor_steps,
        "learning_rate": args.learning_rate or float(init_data["learning_rate"]), "ent_coef": args.ent_coef,
    }
    host = hosting(args.sim, int(cfg["n_envs"]), args)
    return RunConfig.from_dict({"preset": args.preset, "seed": args.seed, "device": args.device,
                                "env": {"sim": args.sim, **fidelity_options(args)}, **cfg,
                                "workers": host and host.config(), "finetune": provenance,
                                "versions": versions()})


def check_init(init: Init, init_data: dict, cfg: RunConfig) -> None:
    """Refuse a policy that does not fit: other spaces, or another network than --config names."""
    try:
        check_spaces(str(init.model), init_data["observation_space"], init_data["action_space"],
                     observation_space(), action_space())
    except ControllerError as err:
        raise RunError(str(err)) from err
    net = list(init_data.get("policy_kwargs", {}).get("net_arch", []))
    if net != cfg.net_arch:
        raise RunError(f"--init {init.model} has hidden layers {net}, but this run's config asks for "
                       f"{cfg.net_arch}; fine-tuning keeps the pretrained networks: set net_arch: "
                       f"{net} in --config, or pretrain with the network you want")


def read_init(init: Init) -> dict:
    """The saved attributes of the pretrained model (spaces, hyperparameters), without building it."""
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        data, _, _ = load_from_zip_file(init.model, device="cpu")
    except Exception as exc:  # not an SB3 archive
        raise RunError(f"cannot read --init {init.model} as a Stable-Baselines3 model: {exc}") from exc
    if data is None or data.get("policy_class") is None or "ent_coef" not in data:
        raise RunError(f"--init {init.model} is not a Stable-Baselines3 SAC model")
    return data


def carried_transitions(init: Init, choice: str | float, seed: int) -> dict | None:
    """The pretraining transitions to carry over (`--buffer`), checked against the spaces; None for drop."""
    if choice == "drop":
        return None
    buffer = init.buffer()
    if buffer.obs_shape != observation_space().shape or buffer.action_dim != action_space().shape[0]:
        raise RunError(f"the replay buffer of {init.run} holds observations {buffer.obs_shape} and actions "
                       f"({buffer.action_dim},), not this env's; use --buffer drop")
    try:
        data = replay.transitions(buffer)
    except ValueError as err:
        raise RunError(str(err)) from err
    return data if choice == "keep" else replay.subsample(data, float(choice), np.random.default_rng(seed))


def model_factory(init: Init, carried: dict | None):
    """`new_model(cfg, venv, run_dir)` for training.pretrain.train: the pretrained SAC, set up for the run."""

    def new_model(cfg: RunConfig, venv, run_dir: Path) -> FinetuneSAC:
        sac, options = cfg.sac, cfg.finetune
        n_carried = 0 if carried is None else len(carried["rewards"])
        starts = 0 if n_carried >= sac.batch_size else sac.batch_size
        settings = {key: getattr(sac, key) for key in ("batch_size", "gamma", "tau", "train_freq",
                                                        "gradient_steps", "target_entropy")}
        model = FinetuneSAC.from_pretrained(
            init.model, venv, device=cfg.device, seed=cfg.seed, tensorboard_log=str(run_dir / "tb"),
            settings=settings, buffer_size=sac.buffer_size + n_carried, learning_starts=starts,
            learning_rate=options.learning_rate, ent_coef=options.ent_coef,
            actor_starts=starts + options.critic_warmup, anchor_weight=options.anchor_weight,
            anchor_steps=options.anchor_steps)
        if carried is not None:
            print(f"carried {replay.fill(model.replay_buffer, carried)} pretraining transitions over")
        return model

    return new_model


def default_out(cfg: RunConfig) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    parts = (stamp, cfg.sim, cfg.env.get("resolution"), f"s{cfg.seed}")
    name = "_".join(str(part) for part in parts if part is not None)
    return Path("runs/finetune") / name


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.resume is not None:
            config = resume_hosting(args.resume, resume_config(args.resume, args.total_steps), args)
            final = train(args.resume, RunConfig.from_dict(config, f"{args.resume}/config.yaml"), resume=True,
                          algorithm=FinetuneSAC)
        else:
            init = Init.find(args.init)
            init_data = read_init(init)
            cfg = resolve_config(args, init, init_data)
            check_init(init, init_data, cfg)
            carried = carried_transitions(init, args.buffer, args.seed)
            cfg = replace(cfg, env=check_fidelity(cfg.env))
            run_dir = args.out or default_out(cfg)
            start_run(run_dir, cfg.to_dict())
            final = train(run_dir, cfg, resume=False, new_model=model_factory(init, carried),
                          algorithm=FinetuneSAC)
    except RunError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"saved {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
