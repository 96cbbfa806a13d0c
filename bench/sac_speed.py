"""Pretraining throughput: env steps per second of SAC learning (after the warm-up), per preset.

    python bench/sac_speed.py                       # fast and paper presets, 2 torch threads
    python bench/sac_speed.py --preset fast --threads 1 --steps 4000 --json

Measures the wall time of `model.learn` over --steps env steps once the replay buffer holds the
preset's `learning_starts` samples (so gradient updates run in every measured step). With --json the
last line is one JSON object: {"env_steps_per_s": <first preset>, "<preset>": {...}, ...}.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from training.pretrain import load_presets, make_envs


def measure(preset: str, steps: int, threads: int, seed: int = 0) -> dict:
    import torch
    from stable_baselines3 import SAC

    cfg = {**load_presets()[preset], "env": {"sim": "mujoco"}}
    torch.set_num_threads(threads)
    envs = make_envs(cfg, seed)
    venv = envs.venv
    model = SAC("MlpPolicy", venv, policy_kwargs={"net_arch": cfg["net_arch"]}, seed=seed, device="cpu",
                **cfg["sac"])
    model.learn(total_timesteps=cfg["sac"]["learning_starts"] + 8 * cfg["n_envs"])  # fill the buffer
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    envs.close()
    updates = steps / cfg["n_envs"] * cfg["sac"]["gradient_steps"] / cfg["sac"]["train_freq"]
    return {"env_steps_per_s": steps / wall, "updates_per_s": updates / wall, "n_envs": cfg["n_envs"],
            "gradient_steps": cfg["sac"]["gradient_steps"], "batch_size": cfg["sac"]["batch_size"],
            "torch_threads": threads, "hours_per_1e6_steps": 1e6 / (steps / wall) / 3600}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", action="append", help="preset(s) to time (default: fast, paper)")
    p.add_argument("--steps", type=int, default=3000, help="measured env steps per preset")
    p.add_argument("--threads", type=int, default=2, help="torch threads")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    presets = args.preset or ["fast", "paper"]
    results = {}
    for name in presets:
        results[name] = measure(name, args.steps, args.threads)
        r = results[name]
        print(f"{name:6s} {r['env_steps_per_s']:8.1f} env steps/s  {r['updates_per_s']:7.1f} updates/s  "
              f"({r['hours_per_1e6_steps']:.2f} h per 1e6 steps; load {os.getloadavg()[0]:.2f})", flush=True)
    if args.json:
        print(json.dumps({"env_steps_per_s": results[presets[0]]["env_steps_per_s"], **results}))


if __name__ == "__main__":
    main()
