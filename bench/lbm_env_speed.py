"""Wall time per physical second of the coupled LBM fish env, per resolution preset, with a breakdown.

    python bench/lbm_env_speed.py                    # presets cpu and fine, 3-D (D3Q19)
    python bench/lbm_env_speed.py --preset cpu --lattice D2Q9
    python bench/lbm_env_speed.py --preset gpu       # on a CUDA machine (Taichi arch "auto")
    python bench/lbm_env_speed.py --json             # last line: {"cpu": {"wall_per_physical_s": ...}, ...}

Each preset: build the env, run one warm-up control step (JIT compile, offline cache), reset, then time one
1 s episode (50 control steps) of seeded uniformly random actions. The breakdown (wall s per physical s)
comes from the fidelity's own clocks: "lbm" (stream/collide steps), "ib" (marker update, immersed
boundary forcing, force readout), "mujoco" (mj_step1/mj_step2), "python" (surface pose, window, wrenches
and the rest of the coupling); "env" is what the env and task add on top. On a GPU, kernel launches are
asynchronous, so there the split between lbm and ib is indicative only.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium
import numpy as np

import training  # noqa: F401  (registers the env)
from fidelity.lbm.physics import RESOLUTIONS


def measure(preset: str, lattice: str, seed: int = 0) -> dict:
    env = gymnasium.make("FishFastStart-v0", sim="lbm", resolution=preset, lattice=lattice)
    physics = env.unwrapped.physics
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env.step(rng.uniform(-1, 1, 5).astype(np.float32))  # compile
    env.reset(seed=seed)
    physics.timing = dict.fromkeys(physics.timing, 0.0)
    start = time.perf_counter()
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 5).astype(np.float32))
        steps, done = steps + 1, terminated or truncated
    wall = time.perf_counter() - start
    physical = physics.state().time
    parts = {k: v / physical for k, v in physics.timing.items()}
    parts["env"] = wall / physical - sum(parts.values())
    cells = int(np.prod(physics.solver.shape))
    out = {"wall_per_physical_s": wall / physical, "breakdown_s_per_s": parts, "lattice": lattice,
           "dx_m": physics.units.dx, "cells": cells, "grid": list(physics.solver.shape),
           "markers": physics.ib.n, "lbm_substeps": physics.substeps, "control_steps": steps,
           "lbm_mlups": cells * physics.substeps * round(physical / physics.physics_dt)
           / max(physics.timing["lbm"], 1e-12) / 1e6}
    env.close()
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", action="append", choices=sorted(RESOLUTIONS),
                        help="preset to run (repeatable; default: cpu and fine)")
    parser.add_argument("--lattice", default="D3Q19", choices=("D3Q19", "D2Q9"))
    parser.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    args = parser.parse_args(argv)
    results = {}
    for preset in args.preset or ["cpu", "fine"]:
        r = results[preset] = measure(preset, args.lattice)
        parts = ", ".join(f"{k} {v:.3f}" for k, v in r["breakdown_s_per_s"].items())
        print(f"{preset:5s} {args.lattice} dx={r['dx_m']:g} m grid {r['grid']} ({r['cells']:,} cells, "
              f"{r['markers']} markers, {r['lbm_substeps']} LBM steps per 4 ms): "
              f"{r['wall_per_physical_s']:.3f} s wall per physical s  [{parts}]  "
              f"LBM {r['lbm_mlups']:.0f} MLUPS",
              flush=True)
    print(f"load average {os.getloadavg()[0]:.2f} (2-core machine: > 0.5 means other work shared the cores)")
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
