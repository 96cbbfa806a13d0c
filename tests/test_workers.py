"""training.workers: envs in local worker processes and on Ray actors step in lockstep with the in-process
envs, evaluations spread over them equal one process's, a dead or silent worker stops the run with an
error naming --resume, and a fine-tune over Ray workers is reproducible and resumes (MuJoCo envs: the
hosting, not the fluid, is under test; a local Ray instance on loopback)."""

import argparse
import os
import signal
import time

import numpy as np
import pytest
import ray
import yaml
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env

from training.pretrain import main as pretrain
from training.runs import EVAL_SEED_OFFSET, evaluate_policy_on_directions, read_csv
from training.workers import (
    NO_WORKER_FLAGS,
    TIMEOUT_S,
    Hosting,
    WorkerError,
    add_worker_args,
    default_threads,
    evaluate_on_workers,
    hosting,
    make_workers,
)
from transfer.finetune import main as finetune

MUJOCO = {"sim": "mujoco"}
SEED = 3


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def in_process(n: int):
    """The envs as a run without workers steps them (training.pretrain.make_envs)."""
    return make_vec_env("FishFastStart-v0", n_envs=n, seed=SEED, env_kwargs=MUJOCO)


def lockstep(a, b, steps: int = 60) -> None:
    """The same actions into both VecEnvs give the same observations, rewards, ends and last
    observations (60 control steps: past the 50-step episode's end and its automatic reset)."""
    rng = np.random.default_rng(0)
    assert np.array_equal(a.reset(), b.reset())
    ended = 0
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (a.num_envs, 5)).astype(np.float32)
        obs_a, rew_a, done_a, info_a = a.step(actions)
        obs_b, rew_b, done_b, info_b = b.step(actions)
        assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)
        assert np.array_equal(done_a, done_b)
        for ia, ib in zip(info_a, info_b, strict=True):
            if "terminal_observation" in ia:
                ended += 1
                assert np.array_equal(ia["terminal_observation"], ib["terminal_observation"])
    assert ended == a.num_envs  # every env ended an episode and began the next


def test_local_workers_step_in_lockstep_evaluate_as_one_process_and_stop_on_a_dead_or_silent_one():
    import gymnasium

    reference, workers = in_process(2), make_workers(MUJOCO, 2, SEED, Hosting(threads=1, timeout_s=120))
    try:
        lockstep(reference, workers)
        model = SAC("MlpPolicy", reference, policy_kwargs={"net_arch": [16, 16]}, seed=0)
        single = gymnasium.make("FishFastStart-v0", **MUJOCO)
        single.reset(seed=SEED + EVAL_SEED_OFFSET)  # as the run's evaluation env (pretrain.make_envs)
        spread = evaluate_on_workers(workers, model.policy, 3)  # directions 0, 2 on worker 0; 1 on 1
        assert spread == evaluate_policy_on_directions(model, single, 3)

        workers.timeout_s = 2.0
        actions = np.zeros((2, 5), np.float32)
        os.kill(workers.processes[0].pid, signal.SIGSTOP)
        with pytest.raises(WorkerError, match=r"worker 0 .* no answer to the step within 2 s"):
            workers.step(actions)
        os.kill(workers.processes[1].pid, signal.SIGKILL)  # worker 0 stays stopped: close() must end it
        workers.processes[1].join()
        with pytest.raises(WorkerError, match=r"worker 1 .* died during the step \(exit code -9"):
            workers.step(actions)
    finally:
        workers.close()
        reference.close()
    assert not any(p.is_alive() for p in workers.processes)


def kill_and_wait(actor, deadline_s: float = 60.0) -> None:
    """Kill a Ray actor and return once it is dead: ray.kill only sends the signal, and a call made at
    once can still reach the live actor (CI saw one step succeed after the kill)."""
    ray.kill(actor)
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        try:
            ray.get(actor.spaces.remote(), timeout=deadline_s)
        except ray.exceptions.RayActorError:
            return
        time.sleep(0.1)
    raise AssertionError(f"the killed Ray actor still answered after {deadline_s:g} s")


def test_ray_actors_step_in_lockstep_and_a_killed_one_stops_with_a_clear_error(local_ray):
    reference = in_process(2)
    workers = make_workers(MUJOCO, 2, SEED, Hosting("local", threads=1, timeout_s=120))
    try:
        lockstep(reference, workers)
        kill_and_wait(workers.actors[1])
        with pytest.raises(WorkerError, match="a Ray worker died during the step"):
            workers.step(np.zeros((2, 5), np.float32))
    finally:
        workers.close()
        reference.close()


def test_a_fine_tune_on_ray_workers_is_reproducible_and_resumes(tmp_path, local_ray, capsys):
    small = tmp_path / "small.yaml"
    small.write_text(yaml.safe_dump({"n_envs": 1, "net_arch": [32, 32], "eval_every": 50,
                                     "eval_directions": 2, "checkpoint_every": 50, "torch_threads": 1,
                                     "sac": {"buffer_size": 1000, "learning_starts": 50, "batch_size": 16}}))
    assert pretrain(["--total-steps", "100", "--config", str(small), "--out", str(tmp_path / "pre")]) == 0
    runs = [tmp_path / "a", tmp_path / "b"]
    for run in runs:
        assert finetune(["--init", str(tmp_path / "pre"), "--sim", "mujoco", "--config", str(small),
                         "--total-steps", "100", "--workers", "2", "--ray-address", "local",
                         "--out", str(run)]) == 0
    cfg = yaml.safe_load((runs[0] / "config.yaml").read_text())
    assert cfg["n_envs"] == 2 and cfg["workers"]["ray_address"] == "local"
    assert cfg["workers"]["ray"] == ray.__version__ and cfg["workers"]["threads"] == 1
    tables = [[{k: v for k, v in row.items() if k != "wall_s"} for row in read_csv(run / "eval.csv")]
              for run in runs]
    assert [int(row["timesteps"]) for row in tables[0]] == [0, 50, 100] and tables[0] == tables[1]
    assert read_csv(runs[0] / "episodes.csv") == read_csv(runs[1] / "episodes.csv")
    weights = [SAC.load(run / "model.zip").actor.state_dict() for run in runs]
    assert all(np.array_equal(weights[0][k], weights[1][k]) for k in weights[0])

    capsys.readouterr()
    assert finetune(["--resume", str(runs[0]), "--total-steps", "150", "--workers", "3"]) == 2
    refusal = capsys.readouterr().err
    assert "steps 2 envs" in refusal and "give --workers 2" in refusal
    resume = ["--resume", str(runs[0]), "--total-steps", "150", "--workers", "2", "--ray-address", "local"]
    assert finetune([*resume, "--worker-threads", "2"]) == 2  # the local instance has 2 CPUs, not 4
    assert "the Ray cluster has 2 CPUs, and 2 workers x 2 threads need more" in capsys.readouterr().err
    assert finetune(resume) == 0
    assert "resuming with 2 workers on Ray at local" in capsys.readouterr().out
    assert SAC.load(runs[0] / "model.zip").num_timesteps == 150
    assert [int(row["timesteps"]) for row in read_csv(runs[0] / "eval.csv")] == [0, 50, 100, 150]


@pytest.mark.parametrize("argv, message", [
    (["--workers", "2", "--n-envs", "3"], "--workers 2 and --n-envs 3 disagree"),
    (["--ray-address", "auto"], "--ray-address and --worker-threads need --workers N"),
    (["--workers", "0"], "--workers must be positive"),
])
def test_worker_flags_that_do_not_fit_are_refused(argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        pretrain([*argv, "--total-steps", "10"])
    assert stop.value.code == 2 and message in capsys.readouterr().err


def test_several_lbm_envs_step_in_worker_processes_that_share_the_cores():
    parser = argparse.ArgumentParser()
    add_worker_args(parser)
    flags = parser.parse_args([])
    assert flags == NO_WORKER_FLAGS  # what a run from before the worker flags is resumed with
    assert hosting("mujoco", 8, flags) is None  # MuJoCo steps in this process
    assert hosting("lbm", 1, flags) is None
    cores = len(os.sched_getaffinity(0))
    assert hosting("lbm", 2, flags) == Hosting(None, max(1, cores // 2), TIMEOUT_S)
    assert default_threads(cores * 4) == 1


@pytest.mark.slow  # two Taichi runtimes compiling the LBM env from a cold cache: minutes
def test_an_lbm_fine_tune_on_two_ray_workers_runs_and_resumes(tmp_path, local_ray):
    """On the default D2Q9 grid (0.02 m): on tests/test_finetune.py's 0.04 m grid the run's random-action
    timing episode (training.pretrain.estimate_wall_time) drove the second env to divergence."""
    small = tmp_path / "small.yaml"
    small.write_text(yaml.safe_dump({"n_envs": 1, "net_arch": [32, 32], "eval_every": 40,
                                     "eval_directions": 2, "checkpoint_every": 20, "torch_threads": 1,
                                     "sac": {"buffer_size": 1000, "learning_starts": 20, "batch_size": 16}}))
    assert pretrain(["--total-steps", "40", "--config", str(small), "--out", str(tmp_path / "pre")]) == 0
    on_ray, out = ["--workers", "2", "--ray-address", "local"], tmp_path / "ft"
    assert finetune(["--init", str(tmp_path / "pre"), "--sim", "lbm", "--lattice", "D2Q9", "--config",
                     str(small), "--total-steps", "40", *on_ray, "--out", str(out)]) == 0
    assert finetune(["--resume", str(out), "--total-steps", "60", *on_ray]) == 0
    assert SAC.load(out / "model.zip").num_timesteps == 60
    assert [int(row["timesteps"]) for row in read_csv(out / "eval.csv")] == [0, 40, 60]
