"""Wall time per physical second of the coupled LBM fish env, per resolution preset, with a breakdown.

    python bench/lbm_env_speed.py                    # cpu, fine and refined, 3-D, both body boundaries
    python bench/lbm_env_speed.py --preset refined --body sharp
    python bench/lbm_env_speed.py --preset refined --body ib,coupling_intervals=1 --body sharp,wall=no_slip
    python bench/lbm_env_speed.py --preset cpu --lattice D2Q9
    python bench/lbm_env_speed.py --preset gpu       # on a CUDA machine (Taichi arch "auto")
    python bench/lbm_env_speed.py --json             # last line: {"cpu:ib": {"wall_per_physical_s": ..}, ..}

Each preset: build the env, run one warm-up control step, a divergence check and a window shift (JIT
compile, offline cache), then time `--episodes` 1 s episodes (50 control steps each, default 3) of seeded
uniformly random actions and report the median episode and the range (the shared VM's speed drifts by
tens of per cent). The breakdown (wall s per physical s) comes from the fidelity's own clocks: "lbm" (force
copy, stream/collide steps), "ib" (the body boundary: for `--body ib` marker update, moments, immersed
boundary forcing, force readout; for `--body sharp` classification, refill, links, momentum exchange),
"mujoco" (mj_forward, mj_step), "python" (surface pose, window, wrenches and the rest of the coupling);
"env" is what the env and task add on top. "levels" splits the fluid's own clock (refine.py): each grid
level's stream/collide steps and "interface" (the transfers between levels and the window moves).
On a GPU, kernel launches are asynchronous, so there the split
between lbm and ib is indicative only.

Overhead (issue 27's figure): the production sweep's MLUPS (bench/lbm_speed.py's periodic box: D3Q19
128x96x32 or D2Q9 512x256, regularized + Smagorinsky, no force read), measured in the same process right
before and right after each preset's episodes (their mean; both are in the JSON, and on a shared VM whose
speed drifts their spread says by how much it moved meanwhile), divided by the env's cell updates (all
levels) per wall second: 1 would mean that the episode costs only its cell updates at the sweep's speed;
everything else (smaller grids, the interface, the body boundary, MuJoCo, Python) makes it larger.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium
import numpy as np
from lbm_speed import CONFIGS, OPERATORS, make_solver, median_time

import training  # noqa: F401  (registers the env)
from fidelity.cli import lbm_option
from fidelity.lbm.physics import BODIES, RESOLUTIONS


def episode(env, rng, seed: int) -> dict:
    """Time one episode: wall s per physical s and its breakdown."""
    physics = env.unwrapped.physics
    env.reset(seed=seed)
    physics.timing = dict.fromkeys(physics.timing, 0.0)
    physics.fluid.timing = dict.fromkeys(physics.fluid.timing, 0.0)
    start = time.perf_counter()
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 5).astype(np.float32))
        steps, done = steps + 1, terminated or truncated
    wall = time.perf_counter() - start
    physical = physics.state().time
    parts = {k: v / physical for k, v in physics.timing.items()}
    parts["env"] = wall / physical - sum(parts.values())
    levels = {k: v / physical for k, v in physics.fluid.timing.items()}
    return {"wall_per_physical_s": wall / physical, "breakdown_s_per_s": parts, "levels_s_per_s": levels,
            "control_steps": steps,
            "lbm_mlups": cell_updates(physics) * round(physical / physics.physics_dt)
            / max(physics.timing["lbm"], 1e-12) / 1e6}


def cell_updates(physics) -> int:
    """Cell updates of all grid levels per physics step (level l steps 2^l times per window step)."""
    levels = physics.fluid.levels
    return sum(int(np.prod(lv.solver.shape)) * 2**k * physics.substeps for k, lv in enumerate(levels))


def production_sweep_mlups(lattice: str, steps: int = 20, repeats: int = 5) -> float:
    """MLUPS of bench/lbm_speed.py's production row for `lattice` (median of `repeats` blocks)."""
    shape = next(shape for name, shape in CONFIGS.values() if name == lattice)
    solver = make_solver(lattice, shape, *OPERATORS[""])
    solver.step(1)
    return int(np.prod(shape)) / median_time(solver.step, steps, repeats)[0] / 1e6


def body_spec(text: str) -> tuple[str, dict]:
    """`BODY[,KEY=VALUE...]` -> (body, LBMConfig overrides), e.g. "ib,coupling_intervals=1"."""
    body, *pairs = text.split(",")
    if body not in BODIES:
        raise argparse.ArgumentTypeError(f"{text!r}: the body must be one of {BODIES}, then ,KEY=VALUE pairs")
    return body, dict(lbm_option(pair) for pair in pairs)


def measure(preset: str, lattice: str, body: str, episodes: int = 3, seed: int = 0,
            **options) -> dict:
    env = gymnasium.make("FishFastStart-v0", sim="lbm", resolution=preset, lattice=lattice, body=body,
                         **options)
    physics = env.unwrapped.physics
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env.step(rng.uniform(-1, 1, 5).astype(np.float32))  # compile the step's kernels,
    for level in physics.fluid.levels:  # the divergence check and the window shift, which episodes call later
        level.solver.check()
    for sign in (1, -1):  # (the next reset re-initializes the fluid)
        physics.fluid.shift((sign,) + (0,) * (physics.dim - 1))
    before = production_sweep_mlups(lattice)  # the machine's speed right before and after the episodes
    runs = sorted((episode(env, rng, seed + k) for k in range(episodes)),
                  key=lambda r: r["wall_per_physical_s"])
    after = production_sweep_mlups(lattice)
    out = dict(runs[len(runs) // 2])  # the median episode
    out.update(range_wall_per_physical_s=[runs[0]["wall_per_physical_s"], runs[-1]["wall_per_physical_s"]],
               episodes=episodes, lattice=lattice, dx_m=physics.units.dx,
               near_body_dx_m=physics.near_units.dx,
               grids=[list(lv.solver.shape) for lv in physics.fluid.levels],
               cells=sum(int(np.prod(lv.solver.shape)) for lv in physics.fluid.levels),
               cell_updates_per_physics_step=cell_updates(physics), body=body, options=options,
               wall=physics.config.body_wall, coupling_intervals=physics.config.coupling_intervals,
               markers=physics.ib.n if physics.ib is not None else 0,
               physics_dt_s=physics.physics_dt,
               sharp_cells=dict(zip(("band", "solid", "refilled"), physics.sharp.counts, strict=True))
               if physics.sharp is not None else {}, lbm_substeps=physics.substeps,
               production_sweep_mlups_before_after=[before, after])
    env.close()
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", action="append", choices=sorted(RESOLUTIONS),
                        help="preset to run (repeatable; default: cpu, fine and refined)")
    parser.add_argument("--lattice", default="D3Q19", choices=("D3Q19", "D2Q9"))
    parser.add_argument("--body", action="append", metavar="BODY[,KEY=VALUE...]",
                        help="body boundary ib or sharp, optionally with LBMConfig overrides, e.g. "
                             "ib,coupling_intervals=1 (repeatable; default: ib and sharp)")
    parser.add_argument("--episodes", type=int, default=3, help="timed 1 s episodes (median reported)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    try:
        specs = {spec: body_spec(spec) for spec in args.body or BODIES}
    except argparse.ArgumentTypeError as err:
        parser.error(f"--body {err}")
    results = {}
    for preset in args.preset or ["cpu", "fine", "refined"]:
        for spec, (body, options) in specs.items():
            r = measure(preset, args.lattice, body, args.episodes, **options)
            updates_per_physical_s = r["cell_updates_per_physics_step"] / r["physics_dt_s"]
            r["env_mlups_wall"] = updates_per_physical_s / r["wall_per_physical_s"] / 1e6
            r["production_sweep_mlups"] = float(np.mean(r["production_sweep_mlups_before_after"]))
            r["overhead"] = r["production_sweep_mlups"] / r["env_mlups_wall"]
            results[f"{preset}:{spec}"] = r
            report(preset, spec, r)
    print(f"load average {os.getloadavg()[0]:.2f} (2-core machine: > 0.5 means other work shared the cores)")
    if args.json:
        print(json.dumps(results))
    return 0


def report(preset: str, label: str, r: dict) -> None:
    parts = ", ".join(f"{k} {v:.3f}" for k, v in r["breakdown_s_per_s"].items())
    levels = ", ".join(f"{k} {v:.3f}" for k, v in r["levels_s_per_s"].items())
    skin = (f"{r['markers']} markers" if r["body"] == "ib" else
            "sharp skin " + ", ".join(f"{k} {v}" for k, v in r["sharp_cells"].items()) + " cells")
    print(f"{preset:8s} {label} {r['lattice']} dx={r['dx_m']:g} m, near the body {r['near_body_dx_m']:g} "
          "m, "
          f"grids {r['grids']} ({r['cells']:,} cells, {r['cell_updates_per_physics_step']:,} cell "
          f"updates per 4 ms, {skin}, {r['lbm_substeps']} window steps per 4 ms): "
          f"{r['wall_per_physical_s']:.3f} s wall per physical s (median of {r['episodes']}, range "
          f"{r['range_wall_per_physical_s'][0]:.3f}-{r['range_wall_per_physical_s'][1]:.3f})  [{parts}]  "
          f"fluid [{levels}]  LBM {r['lbm_mlups']:.0f} MLUPS; env {r['env_mlups_wall']:.1f} cell-update "
          f"MLUPS per wall s, overhead {r['overhead']:.1f} (production sweep "
          f"{'/'.join(f'{v:.0f}' for v in r['production_sweep_mlups_before_after'])} MLUPS before/after)",
          flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
