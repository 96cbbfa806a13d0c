"""Robustness of the coupled LBM fish: many 1 s episodes of uniformly random actions, counting divergences.

    python bench/lbm_robustness.py                         # 100 episodes at "cpu" and 20 at "fine" (3-D)
    python bench/lbm_robustness.py --preset refined --preset refined2   # 100 and 20 episodes
    python bench/lbm_robustness.py --preset cpu --episodes 10 --lattice D2Q9
    python bench/lbm_robustness.py --preset refined --lbm body=sharp --lbm coupling_intervals=0
    python bench/lbm_robustness.py --json                  # last line: {"cpu": {"episodes": ..., ...}, ...}

Episode k resets with seed k (random heading and target) and draws its actions from a generator seeded
with k, so a failure can be replayed. A divergence (LBMDivergenceError, a non-finite state, the fish
leaving the window) is counted, printed with its message, and the run goes on. Also reports the largest
joint speed and skin lattice speed seen (the Mach check of the coupling warns above its limit).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import gymnasium
import numpy as np

import training  # noqa: F401  (registers the env)
from fidelity.cli import lbm_option
from fidelity.lbm.physics import RESOLUTIONS

DEFAULT_EPISODES = {"cpu": 100, "fine": 20, "gpu": 20, "refined": 100, "refined2": 20, "refined3": 5}


def run(preset: str, lattice: str, episodes: int, **options) -> dict:
    env = gymnasium.make("FishFastStart-v0", sim="lbm", resolution=preset, lattice=lattice, **options)
    failures, max_joint_speed, mach_warnings = [], 0.0, 0
    start = time.perf_counter()
    for k in range(episodes):
        rng = np.random.default_rng(k)
        env.reset(seed=k)
        done = False
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", RuntimeWarning)
                while not done:
                    obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 5).astype(np.float32))
                    if not np.all(np.isfinite(obs)):
                        raise RuntimeError(f"non-finite observation {obs}")
                    max_joint_speed = max(max_joint_speed, float(np.abs(env.unwrapped.state.joint_vel).max()))
                    done = terminated or truncated
            mach_warnings += sum("lattice Mach" in str(w.message) for w in caught)
        except Exception as err:  # noqa: BLE001 - every failure counts and is reported
            failures.append({"episode": k, "error": f"{type(err).__name__}: {err}"})
            print(f"  episode {k}: {type(err).__name__}: {err}", flush=True)
        if (k + 1) % 10 == 0:
            print(f"  {preset}: {k + 1}/{episodes} episodes, {len(failures)} failures, "
                  f"{time.perf_counter() - start:.0f} s", flush=True)
    env.close()
    return {"episodes": episodes, "failures": len(failures), "failed": failures, "lattice": lattice,
            "options": options,
            "max_joint_speed_deg_s": float(np.degrees(max_joint_speed)),
            "episodes_with_mach_warning": mach_warnings, "wall_s": time.perf_counter() - start}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", action="append", choices=sorted(RESOLUTIONS),
                        help="preset (repeatable; default: cpu and fine)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes per preset (default: cpu and refined 100, fine, gpu and refined2 20, "
                             "refined3 5)")
    parser.add_argument("--lattice", default="D3Q19", choices=("D3Q19", "D2Q9"))
    parser.add_argument("--lbm", action="append", default=[], metavar="KEY=VALUE", type=lbm_option,
                        help="any LBMConfig field, e.g. --lbm body=sharp (repeatable)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    args = parser.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: need at least 1")
    results = {}
    for preset in args.preset or ["cpu", "fine"]:
        n = args.episodes or DEFAULT_EPISODES[preset]
        r = results[preset] = run(preset, args.lattice, n, **dict(args.lbm))
        print(f"{preset} {args.lattice}: {r['failures']} divergences in {n} random-action episodes "
              f"({r['wall_s']:.0f} s); max joint speed {r['max_joint_speed_deg_s']:.0f} deg/s", flush=True)
    if args.json:
        print(json.dumps(results))
    return 1 if any(r["failures"] for r in results.values()) else 0


if __name__ == "__main__":
    raise SystemExit(main())
