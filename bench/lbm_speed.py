"""LBM speed: MLUPS (million lattice-cell updates per second) of the fluid step, with and without an
immersed body, and the fraction of the measured memory copy bandwidth it reaches.

    python bench/lbm_speed.py                 # table; fp32, the CPU, all threads Taichi sees
    python bench/lbm_speed.py --json          # ... and one JSON object on the last line
    python bench/lbm_speed.py --threads 2 --repeats 7

Configurations: D3Q19 128x96x32 and D2Q9 512x256, production collision (regularized + Smagorinsky
C = 0.1), plain BGK ("bgk_") and recursive regularization + Smagorinsky ("rr_"), periodic box, small
random velocities, force field not read (force_box = None; "force_everywhere" reads the whole field,
the solver's default). "ib" rows add a rigid
body (sphere of ~5,000 markers in 3-D; a circle with markers ~dx apart in 2-D) whose multi-direct
forcing (fidelity.lbm.immersed, 3 iterations) runs before every step, with the solver's force read
limited to the body's box. Timings are medians over --repeats blocks of --steps steps (wall clock;
"mlups_per_cpu_s" divides by the CPU time of all threads instead, which is less sensitive to other
processes on a shared machine); the machine load is printed because the numbers move with it.
The solver streams in place (AA pattern, the default for these periodic boxes); "two_lattice_" rows time
the same operators with streaming="two_lattice" in the same run, for the ratio.
Bytes per cell update: 2 Q 4 (read and write every population once, fp32); bandwidth fraction =
MLUPS x bytes / measured copy bandwidth (numpy copy, single thread, and a Taichi parallel copy kernel;
the larger is used). "taichi_inplace_gbs" times a parallel kernel that reads and writes the same array:
without the write-allocate traffic of a copy it runs faster, the bound of in-place streaming;
"inplace_fraction" is the MLUPS x bytes over it. The "ceiling" figures are those bandwidths over the bytes
per D3Q19 cell update: two-lattice (copy) and in-place.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fidelity.lbm import runtime  # noqa: E402

CONFIGS = {"d3q19": ("D3Q19", (128, 96, 32)), "d2q9": ("D2Q9", (512, 256))}
OPERATORS = {"": ("regularized", 0.1), "bgk_": ("bgk", None), "rr_": ("recursive", 0.1)}
TWO_LATTICE = ("", "bgk_")  # operators also timed with two-lattice streaming


def median_time(fn, steps: int, repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time (all threads of this process) of one step of fn(steps),
    over `repeats` calls after one warm-up call."""
    fn(1)
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn(steps)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)) / steps, float(np.median(cpu)) / steps


def copy_bandwidth(repeats: int) -> dict:
    """Copy bandwidth in GB/s (bytes read + written) of numpy and of a Taichi parallel kernel, 256 MiB."""
    import taichi as ti

    n = 64 * 1024 * 1024
    a = np.ones(n, np.float32)
    b = np.empty_like(a)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        np.copyto(b, a)
        times.append(time.perf_counter() - t)
    numpy_bw = 2 * a.nbytes / np.median(times) / 1e9
    src = ti.Vector.field(8, ti.f32, shape=n // 8)
    dst = ti.Vector.field(8, ti.f32, shape=n // 8)

    @ti.kernel
    def copy():
        for i in src:
            dst[i] = src[i]

    @ti.kernel
    def scale_in_place():
        for i in src:
            src[i] = src[i] * 0.5

    def rate(kernel) -> float:
        kernel()
        ti.sync()
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            kernel()
            ti.sync()
            times.append(time.perf_counter() - t)
        return 2 * a.nbytes / np.median(times) / 1e9

    return {"numpy_copy_gbs": numpy_bw, "taichi_copy_gbs": rate(copy),
            "taichi_inplace_gbs": rate(scale_in_place)}


def make_solver(lattice: str, shape: tuple, collision: str, smagorinsky, streaming: str = "auto"):
    from fidelity.lbm.solver import LBMSolver

    solver = LBMSolver(shape, lattice=lattice, nu=1e-3, collision=collision, smagorinsky=smagorinsky,
                       check_every=100, streaming=streaming)
    rng = np.random.default_rng(0)
    solver.initialize(1.0, 0.01 * rng.standard_normal(shape + (len(shape),)))
    solver.force_box = None
    return solver


def make_body(solver):
    """A rigid body at rest in the middle of the box: ~5,000 markers (3-D) or markers ~dx apart (2-D)."""
    from fidelity.lbm import geometry
    from fidelity.lbm.immersed import ImmersedBoundary

    center = [n / 2 for n in solver.shape]
    if solver.dim == 3:
        radius = 12.0
        markers = geometry.sphere(center, radius, dx=float(np.sqrt(4 * np.pi * radius**2 / 5000)))
    else:
        markers = geometry.circle(center, 40.0, dx=1.0)
    return ImmersedBoundary(solver, markers, iterations=3)


def bench(args) -> dict:
    result = {"load_average_1min": os.getloadavg()[0], "threads": args.threads or os.cpu_count()}
    have_ib = (Path(__file__).resolve().parents[1] / "fidelity" / "lbm" / "immersed.py").exists()
    for name, (lattice, shape) in CONFIGS.items():
        cells = int(np.prod(shape))
        q = 19 if lattice == "D3Q19" else 9
        for prefix, (collision, smag) in OPERATORS.items():
            t0 = time.perf_counter()
            solver = make_solver(lattice, shape, collision, smag)
            solver.step(1)
            compile_s = time.perf_counter() - t0
            per_step, cpu_step = median_time(solver.step, args.steps, args.repeats)
            result[f"{name}_{prefix}mlups"] = cells / per_step / 1e6
            result[f"{name}_{prefix}mlups_per_cpu_s"] = cells / cpu_step / 1e6
            result[f"{name}_{prefix}compile_s"] = compile_s
            if prefix == "":  # the default force read (whole domain) instead of none
                solver.force_box = (0,) * len(shape), shape
                result[f"{name}_force_everywhere_mlups"] = cells / median_time(solver.step, args.steps,
                                                                                args.repeats)[0] / 1e6
                solver.force_box = None
            result[f"{name}_bytes_per_cell"] = 2 * q * 4
            if have_ib:
                ib = make_body(solver)

                def ib_only(n, ib=ib):
                    for _ in range(n):
                        ib.apply()

                def coupled(n, ib=ib, solver=solver):
                    for _ in range(n):
                        ib.apply()
                        solver.force_box = ib.box()
                        solver.step(1)

                coupled_step = median_time(coupled, args.steps, args.repeats)[0]
                ib_step = median_time(ib_only, args.steps, args.repeats)[0]
                result[f"{name}_{prefix}ib_mlups"] = cells / coupled_step / 1e6
                result[f"{name}_{prefix}ib_overhead"] = coupled_step / per_step - 1
                result[f"{name}_{prefix}ib_apply_ms"] = ib_step * 1e3
                result[f"{name}_ib_markers"] = ib.n
            else:
                result[f"{name}_{prefix}ib_mlups"] = "n/a"
            del solver
            if prefix in TWO_LATTICE:
                two = make_solver(lattice, shape, collision, smag, streaming="two_lattice")
                two.step(1)
                result[f"{name}_{prefix}two_lattice_mlups"] = cells / median_time(two.step, args.steps,
                                                                                   args.repeats)[0] / 1e6
                del two
    result.update(copy_bandwidth(args.repeats))
    bw = max(result["numpy_copy_gbs"], result["taichi_copy_gbs"])
    for name in CONFIGS:
        for prefix in OPERATORS:
            mlups = result[f"{name}_{prefix}mlups"]
            bytes_per_s = mlups * 1e6 * result[f"{name}_bytes_per_cell"]
            result[f"{name}_{prefix}bandwidth_fraction"] = bytes_per_s / (bw * 1e9)
            result[f"{name}_{prefix}inplace_fraction"] = bytes_per_s / (result["taichi_inplace_gbs"] * 1e9)
    result["bandwidth_fraction"] = result["d3q19_bandwidth_fraction"]
    # what these bandwidths allow a D3Q19 step: a two-lattice scheme (read one array, write another: a
    # copy, write-allocate included) and an in-place one (AA pattern: reads and writes the same lines)
    per_cell = result["d3q19_bytes_per_cell"]
    result["d3q19_copy_ceiling_mlups"] = bw * 1e3 / per_cell
    result["d3q19_inplace_ceiling_mlups"] = result["taichi_inplace_gbs"] * 1e3 / per_cell
    # launch overhead: a tiny grid where the kernel itself costs next to nothing
    tiny = make_solver("D2Q9", (8, 8), "bgk", None)
    result["step_launch_overhead_ms"] = median_time(tiny.step, 200, args.repeats)[0] * 1e3
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=20, help="steps per timed block")
    p.add_argument("--repeats", type=int, default=5, help="timed blocks (median reported)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    p.add_argument("--arch", default="cpu", help="taichi backend (cpu, cuda, vulkan, metal, auto)")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    args = p.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        p.error("--steps and --repeats must be >= 1")
    runtime.init(args.arch, threads=args.threads)
    report(bench(args), args.json)
    return 0


def report(result: dict, as_json: bool) -> None:
    """One "name value" line per figure; with as_json, then the whole dict as one JSON line."""
    for k, v in result.items():
        print(f"{k:32s} {v:.4g}" if isinstance(v, float) else f"{k:32s} {v}")
    if as_json:
        print(json.dumps(result))


if __name__ == "__main__":
    sys.exit(main())
