"""Control steps per second of the MuJoCo env, single thread, random actions.

    python bench/env_speed.py                 # inertia and ellipsoid fluid models
    python bench/env_speed.py --json          # last line: {"steps_per_s": <inertia>, ...}

Times `env.step` on the unwrapped env (the task, the servo and 5 MuJoCo substeps per control step),
episodes of 50 steps including their resets, over --repeats runs; prints the median.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

from training.env import FishFastStartEnv


def measure(fluid_model: str, steps: int) -> float:
    env = FishFastStartEnv(sim="mujoco", fluid_model=fluid_model)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, 5)).astype(np.float32)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for action in actions:
        _, _, terminated, _, _ = env.step(action)
        if terminated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    results = {}
    for model in ("inertia", "ellipsoid"):
        runs = [measure(model, args.steps) for _ in range(args.repeats)]
        results[model] = statistics.median(runs)
        print(f"{model:9s} {results[model]:9.0f} control steps/s (median of {args.repeats}; "
              f"min {min(runs):.0f}, max {max(runs):.0f}; load {os.getloadavg()[0]:.2f})", flush=True)
    if args.json:
        print(json.dumps({"steps_per_s": results["inertia"], "ellipsoid_steps_per_s": results["ellipsoid"]}))


if __name__ == "__main__":
    main()
