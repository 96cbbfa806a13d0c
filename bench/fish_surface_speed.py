"""Cost of the fish's surface markers per physics step: microseconds per `FishSurface.pose()` and per
`FishSurface.link_wrenches()` call (the LBM coupling calls each once per 0.004 s physics step).

    python bench/fish_surface_speed.py                # 3-D and 2-D at spacings 0.02, 0.01, 0.005 m
    python bench/fish_surface_speed.py --json         # ... and one JSON object on the last line
    python bench/fish_surface_speed.py --repeats 21 --number 50

State: the fish bent (joints 30, -20, 40, 10, -50 deg) and moving (root and joint velocities), after
mj_forward; link_wrenches gets random marker forces (seed 0). Each case runs --repeats rounds of --number
calls; "us" is the median over rounds of the wall time per call, "cpu_us" the same with this thread's CPU
time (less sensitive to other processes on a shared machine). Single thread; the 1-minute load average
is printed because the numbers move with it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time

import mujoco
import numpy as np

from fidelity.lbm.fish_surface import FishSurface
from fidelity.mujoco_fluid import MujocoFishPhysics

SPACINGS = (0.02, 0.01, 0.005)  # m
JOINTS_DEG = (30.0, -20.0, 40.0, 10.0, -50.0)
QVEL = (0.3, -0.2, 2.0, 3.0, -3.0, 3.0, 3.0, -3.0)  # root x, y (m/s), yaw and joints (rad/s)


def moving_bent_fish() -> MujocoFishPhysics:
    """The benchmark state: bent, swimming and flapping, after mj_forward."""
    physics = MujocoFishPhysics()
    d = physics.data
    d.qpos[:] = 0.0
    d.qpos[3:8] = np.radians(JOINTS_DEG)
    d.qvel[:] = QVEL
    mujoco.mj_forward(physics.model, d)
    return physics


def time_calls(call, number: int, repeats: int) -> tuple[float, float]:
    """Median over `repeats` rounds of `number` calls: (wall, thread CPU) microseconds per call."""
    call()  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(number):
            call()
        wall.append((time.perf_counter() - w0) / number * 1e6)
        cpu.append((time.thread_time() - c0) / number * 1e6)
    return statistics.median(wall), statistics.median(cpu)


def measure(physics: MujocoFishPhysics, surface: FishSurface, number: int, repeats: int) -> dict:
    """Timings of one surface at the physics' state."""
    d = physics.data
    forces = np.random.default_rng(0).normal(size=(len(surface), 3))
    pose = surface.pose(d)
    pose_us, pose_cpu = time_calls(lambda: surface.pose(d), number, repeats)
    wrench_us, wrench_cpu = time_calls(lambda: surface.link_wrenches(d, pose, forces), number, repeats)
    return {"markers": len(surface), "pose_us": pose_us, "pose_cpu_us": pose_cpu,
            "link_wrenches_us": wrench_us, "link_wrenches_cpu_us": wrench_cpu}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=15, help="rounds per case (median taken)")
    p.add_argument("--number", type=int, default=0,
                   help="calls per round (default: about 20 ms of work per round)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    if args.repeats < 1 or args.number < 0:
        p.error("--repeats must be >= 1 and --number >= 0")
    physics = moving_bent_fish()
    results = {}
    print(f"{'case':>10s} {'markers':>8s} {'pose us':>9s} {'(cpu)':>7s} {'wrench us':>10s} {'(cpu)':>7s}")
    for dim in (3, 2):
        for spacing in SPACINGS:
            surface = FishSurface(physics.model, spacing, dim=dim)
            number = args.number or max(1, math.ceil(20e-3 / (3e-7 * len(surface) + 1e-4)))
            r = results[f"{dim}d_{spacing:g}"] = measure(physics, surface, number, args.repeats)
            print(f"{dim}d {spacing:5.3f} m {r['markers']:8d} {r['pose_us']:9.0f} {r['pose_cpu_us']:7.0f} "
                  f"{r['link_wrenches_us']:10.0f} {r['link_wrenches_cpu_us']:7.0f}", flush=True)
    load = os.getloadavg()[0]
    print(f"median of {args.repeats} rounds; load average {load:.2f} on {os.cpu_count()} CPUs")
    if args.json:
        print(json.dumps({"cases": results, "repeats": args.repeats, "load": load}))


if __name__ == "__main__":
    main()
