"""The run configuration, every run folder's config.yaml, as typed records: what each key is, checked once.

training/hparams.yaml holds the presets' values; `--config FILE` and the CLI flags override them
(`training.pretrain.preset_config`); `RunConfig.from_dict` checks the result (every key known, every
value of its type) before anything is written, and reads the config.yaml of runs written before a field
existed with the behaviour they were run with (the defaults below).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field

from training.runs import RunError
from training.task import RewardWeights


@dataclass(frozen=True)
class SACSettings:
    """stable-baselines3 SAC's keyword arguments (the paper's Table I in the `paper` preset)."""

    gamma: float  # discount per control step
    buffer_size: int  # replay buffer capacity, transitions
    batch_size: int  # transitions per gradient step
    learning_rate: float  # Adam's, for actor, critics and temperature
    tau: float  # target critics' Polyak factor
    train_freq: int  # vectorized env steps between updates (one vectorized step = n_envs env steps)
    gradient_steps: int  # gradient steps per update
    target_entropy: float  # of the tuned temperature, nats
    ent_coef: str | float  # "auto" (tuned), "auto_VALUE" (tuned from VALUE) or a fixed temperature
    learning_starts: int  # env steps of uniform random actions before the first update


@dataclass(frozen=True)
class FinetuneOptions:
    """transfer.finetune's options and the provenance of the pretrained policy it starts from."""

    init: str  # the pretrained model.zip
    init_sha256: str
    init_run: str | None  # its run folder, if it has one
    init_steps: int  # env steps it was trained for
    init_env: dict | None  # the fidelity it was trained in
    init_preset: str | None
    init_seed: int | None
    buffer: str | float  # keep | drop | the fraction of its replay buffer carried over
    critic_warmup: int  # env steps of critic-only updates
    learning_rate: float
    ent_coef: str | float  # keep | VALUE | auto:VALUE
    anchor_weight: float = 0.0  # runs before the anchor (2026-12-24) ran without it
    anchor_steps: int = 0


@dataclass(frozen=True)
class RunConfig:
    """One training run (training.pretrain or transfer.finetune): config.yaml's top level."""

    preset: str  # the hparams.yaml preset it started from
    seed: int
    device: str  # torch device
    env: dict  # the fidelity options (fidelity.cli), "sim" included, as built (body pinned)
    total_steps: int  # env steps to train for
    n_envs: int  # envs stepped together
    net_arch: list[int]  # hidden layers of actor and critics
    torch_threads: int
    sac: SACSettings
    eval_every: int  # env steps between deterministic evaluations (eval.csv)
    eval_directions: int  # escape directions per evaluation, evenly spaced over [-180, 180) deg
    checkpoint_every: int  # env steps between checkpoints (model + replay buffer)
    reward: RewardWeights = field(default_factory=RewardWeights)  # runs before it had the paper's weights
    workers: dict | None = None  # training.workers.Hosting.config(); None: the envs step in-process
    finetune: FinetuneOptions | None = None
    versions: dict = field(default_factory=dict)  # training.versions at the start

    @classmethod
    def from_dict(cls, data: dict, where: str = "config") -> RunConfig:
        """Check and type `data` (config.yaml's mapping); RunError names a missing, unknown or mistyped
        key."""
        data = dict(data)
        if "workers" not in data:  # a run from before training.workers
            data["workers"] = _legacy_hosting(data)
        return _build(cls, data, where)

    def to_dict(self) -> dict:
        """config.yaml's mapping (a pretraining run has no `finetune` section)."""
        out = dataclasses.asdict(self)
        if self.finetune is None:
            del out["finetune"]
        return out

    @property
    def sim(self) -> str:
        return self.env["sim"]


def _legacy_hosting(data: dict) -> dict | None:
    from training.workers import NO_WORKER_FLAGS, hosting

    env, n_envs = data.get("env"), data.get("n_envs")
    if not isinstance(env, dict) or not isinstance(n_envs, int):
        return None  # _build reports the key
    host = hosting(env.get("sim", ""), n_envs, NO_WORKER_FLAGS)
    return host and host.config()


def _build(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise RunError(f"{where} must be a mapping of keys to values, not {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise RunError(f"unknown {where} key(s) {unknown}; known keys: {known}")
    values = {}
    for f in dataclasses.fields(cls):
        key = f"{where}.{f.name}"
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise RunError(f"{key} is missing")
            continue
        values[f.name] = _typed(hints[f.name], data[f.name], key)
    return cls(**values)


def _typed(hint, value, key: str):
    """`value` as type `hint` (ints accepted for floats), or RunError."""
    options = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    for option in options:
        if dataclasses.is_dataclass(option) and isinstance(value, dict):
            return _build(option, value, key)
        if option is type(None) and value is None:
            return None
        if option is float and isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        origin = typing.get_origin(option) or option
        if origin in (int, str, dict) and isinstance(value, origin) and not isinstance(value, bool):
            return value
        if origin is list and isinstance(value, list | tuple) and all(isinstance(v, int) for v in value):
            return list(value)
    names = " or ".join(getattr(o, "__name__", str(o)) for o in options)
    raise RunError(f"{key} must be {names}, not {value!r}")
