"""Envs stepped in worker processes, in lockstep, as an SB3 VecEnv: local processes or Ray actors.

    python -m transfer.finetune --init RUN --workers 4                          # 4 local processes
    python -m transfer.finetune --init RUN --workers 16 --ray-address auto      # 16 actors on a Ray cluster

N envs, one per worker, env i seeded seed + i; SB3's own loop (SAC's warm-up, buffer, checkpoints) sends
each step's actions to all and takes the results back in env order, so a run depends on N, not on timing.
Without an address the workers are local processes (SB3's SubprocVecEnv, started with "spawn"); with one
they are Ray actors ("local": a Ray instance this process starts; "auto" or HOST:PORT: a running cluster,
`ray start --head` on its head node, this package installed on every node). Each worker runs Taichi on
`threads` CPU threads (default: this machine's cores / N; Ray's num_cpus reserves cores for an actor but
does not confine its threads) and torch on one, and builds its env after `import training` (the env
registry is per process).

Evaluations (one deterministic episode per escape direction, `training.runs`) are spread over the same
workers: direction k on worker k mod N, in a second env that each worker builds at its first evaluation
with the run's fidelity options less domain randomization, seeded as a single process's evaluation env,
so the numbers equal that env's.

A worker that dies, whose env raises (an LBM divergence: the error's message is kept), or that does not
answer within `timeout_s` stops the run with WorkerError: the last checkpoint is intact and `--resume
RUN_DIR` continues it, with the same N (the replay buffer holds N transitions per row).
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass

import gymnasium
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv

from training.runs import (
    EVAL_SEED_OFFSET,
    RunError,
    direction_episode,
    escape_directions,
    summarize_directions,
    write_config,
)

ENV_ID = "FishFastStart-v0"
TIMEOUT_S = 1800.0  # a first LBM step compiles its kernels: minutes without the offline cache


class WorkerError(RunError):
    """A worker died or stopped answering; the message names it and how to continue the run."""


@dataclass(frozen=True)
class Hosting:
    """Where a run's envs step: in worker processes (local, or Ray actors at `ray_address`), each with
    `threads` Taichi CPU threads; a worker silent for `timeout_s` seconds stops the run."""

    ray_address: str | None = None
    threads: int = 1
    timeout_s: float = TIMEOUT_S

    def config(self) -> dict:
        """The config.yaml section (the Ray version too, when on Ray)."""
        out = {"ray_address": self.ray_address, "threads": self.threads, "timeout_s": self.timeout_s}
        if self.ray_address is not None:
            out["ray"] = _ray().__version__
        return out

    @classmethod
    def from_config(cls, section: dict) -> Hosting:
        return cls(section.get("ray_address"), int(section["threads"]), float(section["timeout_s"]))


def default_threads(workers: int) -> int:
    """This machine's cores (those this process may use) shared among `workers`, at least one each."""
    return max(1, len(os.sched_getaffinity(0)) // workers)


def add_worker_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workers", type=int, metavar="N",
                        help="step N envs in N worker processes (sets --n-envs; default: in this process, "
                             "or one process per env for the LBM)")
    parser.add_argument("--ray-address", metavar="local|auto|HOST:PORT",
                        help="run the workers as Ray actors: a Ray instance started here (local), the "
                             "running cluster (auto), or the one at HOST:PORT (needs pip install "
                             "-e '.[cluster]')")
    parser.add_argument("--worker-threads", type=int, metavar="T",
                        help="Taichi CPU threads per worker (default: cores / workers)")
    parser.add_argument("--worker-timeout", type=float, metavar="S", default=TIMEOUT_S,
                        help=f"stop the run when a worker is silent this long (default {TIMEOUT_S:g} s)")


def check_worker_args(parser: argparse.ArgumentParser, ns: argparse.Namespace) -> None:
    """Refuse inconsistent worker flags (argparse error, exit code 2)."""
    if ns.workers is not None and ns.workers <= 0:
        parser.error("--workers must be positive")
    if ns.workers is not None and ns.n_envs is not None and ns.workers != ns.n_envs:
        parser.error(f"--workers {ns.workers} and --n-envs {ns.n_envs} disagree: each worker steps one env "
                     "(give one of them)")
    if ns.worker_threads is not None and ns.worker_threads <= 0:
        parser.error("--worker-threads must be positive")
    if ns.worker_timeout <= 0:
        parser.error("--worker-timeout must be positive")
    if ns.workers is None and (ns.ray_address is not None or ns.worker_threads is not None):
        parser.error("--ray-address and --worker-threads need --workers N")


NO_WORKER_FLAGS = argparse.Namespace(workers=None, ray_address=None, worker_threads=None,
                                     worker_timeout=TIMEOUT_S)  # what add_worker_args parses from nothing


def hosting(sim: str, n_envs: int, ns: argparse.Namespace) -> Hosting | None:
    """The run's hosting from the flags: workers when --workers is given, and for several LBM envs (one
    Taichi runtime each) without it; None: the envs step in this process."""
    if ns.workers is None and not (sim == "lbm" and n_envs > 1):
        return None
    threads = ns.worker_threads or default_threads(n_envs)
    return Hosting(ns.ray_address, threads, float(ns.worker_timeout))


def resume_hosting(run_dir, config: dict, ns: argparse.Namespace) -> dict:
    """The config of a run to resume with the worker flags given now: N must stay the run's (its replay
    buffer holds N transitions per row); where the workers run may change (saved in config.yaml)."""
    n_envs = int(config["n_envs"])
    if ns.workers is not None and ns.workers != n_envs:
        raise RunError(f"{run_dir} steps {n_envs} envs (its replay buffer holds {n_envs} transitions per "
                       f"row), so it cannot resume with --workers {ns.workers}: give --workers {n_envs} "
                       "or leave --workers out")
    if ns.workers is not None:
        config["workers"] = hosting(config["env"]["sim"], n_envs, ns).config()
        write_config(run_dir, config)
        print(f"resuming with {n_envs} workers "
              f"{'on Ray at ' + ns.ray_address if ns.ray_address else 'in local processes'} "
              "(saved in config.yaml)")
    return config


def nominal(options: dict) -> dict:
    """The fidelity options of evaluations: the run's less domain randomization."""
    return {k: v for k, v in options.items() if k != "randomize"}


class WorkerEnv(gymnasium.Wrapper):
    """A run's training env (Monitor-wrapped, action space seeded, as SB3's make_vec_env builds it) that
    also runs evaluation episodes in a nominal env of its own, built at the first `evaluate`."""

    def __init__(self, options: dict, seed: int, eval_seed: int):
        env = Monitor(gymnasium.make(ENV_ID, **options))
        env.action_space.seed(seed)
        super().__init__(env)
        self._options, self._eval_seed, self._eval_env = options, eval_seed, None

    def evaluate(self, policy, escapes: list[float]) -> list[tuple[float, float, float]]:
        """`direction_episode` of the deterministic `policy` towards each escape direction (rad)."""
        if self._eval_env is None:
            self._eval_env = gymnasium.make(ENV_ID, **nominal(self._options))
            self._eval_env.reset(seed=self._eval_seed)
        return [direction_episode(policy, self._eval_env, escape) for escape in escapes]

    def close(self) -> None:
        if self._eval_env is not None:
            self._eval_env.close()
        super().close()


@dataclass(frozen=True)
class EnvFactory:
    """Builds env `rank` of a run inside its worker (picklable): the process's threads first."""

    options: dict
    seed: int
    rank: int
    threads: int

    def __call__(self) -> WorkerEnv:
        import torch

        torch.set_num_threads(1)
        if self.options.get("sim") == "lbm":
            from fidelity.lbm import runtime

            runtime.set_default_threads(self.threads)
        import training  # noqa: F401  (registers the env in this process)

        return WorkerEnv(self.options, self.seed + self.rank, eval_seed=self.seed + EVAL_SEED_OFFSET)


def make_workers(options: dict, n_envs: int, seed: int, host: Hosting) -> VecEnv:
    """The run's N envs in workers (module doc), seeded seed + i at their first reset."""
    fns = [EnvFactory(dict(options), seed, rank, host.threads) for rank in range(n_envs)]
    venv = LocalWorkers(fns, host.timeout_s) if host.ray_address is None else \
        RayWorkers(fns, host.ray_address, host.threads, host.timeout_s)
    venv.seed(seed)
    return venv


def evaluate_on_workers(venv, policy, n_directions: int) -> dict:
    """`training.runs.evaluate_policy_on_directions` with direction k run on worker k mod N."""
    escapes = escape_directions(n_directions)
    shares = [list(range(w, n_directions, venv.num_envs)) for w in range(venv.num_envs)]
    answers = venv.evaluate_each(policy, [[escapes[k] for k in share] for share in shares])
    results = [None] * n_directions
    for share, answer in zip(shares, answers, strict=True):
        for k, result in zip(share, answer, strict=True):
            results[k] = result
    return summarize_directions(results)


def _unpack_steps(results) -> tuple:
    """The workers' step results as SB3's DummyVecEnv returns them (float32 rewards, as in-process)."""
    obs, rewards, dones, infos, reset_infos = zip(*results, strict=True)
    return np.stack(obs), np.array(rewards, np.float32), np.array(dones), infos, reset_infos


class LocalWorkers(SubprocVecEnv):
    """SB3's SubprocVecEnv ("spawn") that stops with WorkerError when a worker dies or stays silent
    `timeout_s` seconds, instead of waiting for ever."""

    def __init__(self, env_fns: list[EnvFactory], timeout_s: float):
        self.timeout_s, self._failed = float(timeout_s), False
        try:
            super().__init__(env_fns, start_method="spawn")
        except (EOFError, ConnectionError) as err:
            raise WorkerError("worker 0 died while building its env (its Python error is printed above)") \
                from err

    def step_async(self, actions: np.ndarray) -> None:
        for i, action in enumerate(actions):
            self._send(i, ("step", action), "step")
        self.waiting = True

    def step_wait(self):
        results = [self._receive(i, "step") for i in range(self.num_envs)]
        self.waiting = False
        obs, rewards, dones, infos, self.reset_infos = _unpack_steps(results)
        return obs, rewards, dones, infos

    def reset(self):
        for i in range(self.num_envs):
            self._send(i, ("reset", (self._seeds[i], self._options[i])), "reset")
        obs, self.reset_infos = zip(*[self._receive(i, "reset") for i in range(self.num_envs)], strict=True)
        self._reset_seeds()
        self._reset_options()
        return np.stack(obs)

    def evaluate_each(self, policy, escapes: list[list[float]]) -> list:
        busy = [i for i, share in enumerate(escapes) if share]
        for i in busy:
            self._send(i, ("env_method", ("evaluate", (policy, escapes[i]), {})), "evaluation")
        return [self._receive(i, "evaluation") if escapes[i] else [] for i in range(self.num_envs)]

    def close(self) -> None:
        if self.closed:
            return
        if self._failed or any(not p.is_alive() for p in self.processes):  # no orderly goodbye
            for p in self.processes:
                p.terminate()
                p.join(timeout=5.0)
                if p.is_alive():  # a stopped or hung process ignores SIGTERM
                    p.kill()
                    p.join()
            for remote in self.remotes:
                remote.close()
            self.closed = True
            return
        super().close()

    def _send(self, i: int, message: tuple, what: str) -> None:
        try:
            self.remotes[i].send(message)
        except ConnectionError:
            self._fail(i, what)

    def _receive(self, i: int, what: str):
        try:
            if self.remotes[i].poll(self.timeout_s):
                return self.remotes[i].recv()
        except (EOFError, ConnectionError):
            pass
        self._fail(i, what)

    def _fail(self, i: int, what: str):
        process = self.processes[i]
        process.join(timeout=1.0)
        self.waiting, self._failed = False, True
        if process.exitcode is None:
            raise WorkerError(f"worker {i} (pid {process.pid}) gave no answer to the {what} within "
                              f"{self.timeout_s:g} s (--worker-timeout)")
        raise WorkerError(f"worker {i} (pid {process.pid}) died during the {what} (exit code "
                          f"{process.exitcode}; a Python error in it is printed above)")


def _ray():
    try:
        import ray
    except ImportError as err:
        raise RunError("--ray-address needs Ray: pip install -e '.[cluster]'") from err
    return ray


class EnvActor:
    """A worker on Ray: one env from its factory, stepped as SB3's SubprocVecEnv workers step theirs."""

    def __init__(self, factory: EnvFactory):
        self.env = factory()

    def spaces(self):
        return self.env.observation_space, self.env.action_space

    def reset(self, seed, options):
        return self.env.reset(seed=seed, **({"options": options} if options else {}))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        done, reset_info = terminated or truncated, {}
        info["TimeLimit.truncated"] = truncated and not terminated
        if done:  # SB3's VecEnv convention: the last observation in the info, the next episode begun
            info["terminal_observation"] = obs
            obs, reset_info = self.env.reset()
        return obs, reward, done, info, reset_info

    def evaluate(self, policy, escapes):
        return self.env.evaluate(policy, escapes)

    def call(self, method: str, args, kwargs):
        return self.env.get_wrapper_attr(method)(*args, **kwargs)

    def get_attr(self, name: str):
        return self.env.get_wrapper_attr(name)

    def set_attr(self, name: str, value) -> None:
        setattr(self.env, name, value)

    def is_wrapped(self, wrapper_class) -> bool:
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper_class)


class RayWorkers(VecEnv):
    """The envs as Ray actors (module doc), each reserving `threads` CPUs of the cluster."""

    def __init__(self, env_fns: list[EnvFactory], address: str, threads: int, timeout_s: float):
        ray = _ray()
        if not ray.is_initialized():
            ray.init(address=None if address == "local" else address, include_dashboard=False,
                     log_to_driver=True)
        cpus = ray.cluster_resources().get("CPU", 0.0)
        if cpus < len(env_fns) * threads:
            raise RunError(f"the Ray cluster has {cpus:g} CPUs, and {len(env_fns)} workers x {threads} "
                           "threads need more (each actor reserves its threads): lower --workers or "
                           "--worker-threads, or add nodes")
        self.timeout_s = float(timeout_s)
        actor = ray.remote(num_cpus=threads)(EnvActor)
        self.actors = [actor.remote(fn) for fn in env_fns]
        observation_space, action_space = self._get([self.actors[0].spaces.remote()], "start")[0]
        super().__init__(len(env_fns), observation_space, action_space)
        self._pending = []

    def reset(self):
        refs = [a.reset.remote(self._seeds[i], self._options[i]) for i, a in enumerate(self.actors)]
        obs, self.reset_infos = zip(*self._get(refs, "reset"), strict=True)
        self._reset_seeds()
        self._reset_options()
        return np.stack(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [a.step.remote(action) for a, action in zip(self.actors, actions, strict=True)]

    def step_wait(self):
        obs, rewards, dones, infos, self.reset_infos = _unpack_steps(self._get(self._pending, "step"))
        self._pending = []
        return obs, rewards, dones, infos

    def evaluate_each(self, policy, escapes: list[list[float]]) -> list:
        refs = [a.evaluate.remote(policy, share) for a, share in zip(self.actors, escapes, strict=True)]
        return self._get(refs, "evaluation")

    def close(self) -> None:
        ray = _ray()
        for a in self.actors:
            ray.kill(a)
        self.actors = []

    def get_attr(self, attr_name: str, indices=None) -> list:
        return self._get([self.actors[i].get_attr.remote(attr_name) for i in self._get_indices(indices)],
                         "attribute query")

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        self._get([self.actors[i].set_attr.remote(attr_name, value) for i in self._get_indices(indices)],
                  "attribute update")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return self._get([self.actors[i].call.remote(method_name, method_args, method_kwargs)
                          for i in self._get_indices(indices)], f"call of {method_name}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return self._get([self.actors[i].is_wrapped.remote(wrapper_class)
                          for i in self._get_indices(indices)], "wrapper query")

    def _get(self, refs: list, what: str) -> list:
        ray = _ray()
        try:
            return ray.get(refs, timeout=self.timeout_s)
        except ray.exceptions.GetTimeoutError as err:
            raise WorkerError(f"a Ray worker gave no answer to the {what} within {self.timeout_s:g} s "
                              "(--worker-timeout; on a cluster: fewer free CPUs than workers x threads?)"
                              ) from err
        except ray.exceptions.RayActorError as err:
            raise WorkerError(f"a Ray worker died during the {what}: {err}") from err
        except ray.exceptions.RayTaskError as err:  # an error in the env, e.g. the LBM's divergence
            raise WorkerError(f"a Ray worker failed during the {what}: "
                              f"{type(err.cause).__name__}: {err.cause}") from err
