"""What in-place (AA-pattern) streaming would give on this machine: a prototype against the solver's sweep.

    python bench/lbm_inplace.py [--shape 128 96 32] [--rounds 3] [--json]

The solver's sweep reads the populations from one array and writes them to another, so its stores first
read their cache lines (write-allocate): it moves 1.5x the 152 B per D3Q19 cell update, and
bench/lbm_speed.py measures it at the copy bandwidth. The AA pattern keeps one array and touches each
population's memory once per step: even steps read a cell's own slots and write the post-collision
populations back swapped (slot opp(i)); odd steps pull slot opp(k) from x - c_k and push the result to
slot i of x + c_i. This prototype does it on the lane layout of stepper.py for a fully periodic D3Q19
box only (default 128 x 96 x 32), with the collision operators of collision.py; the solver does not use
it (every boundary rule would need a version for each parity). It first checks that two AA steps give
the solver's populations (to fp32 round-off), then times both, alternating, for BGK and for the production
operator (regularized + Smagorinsky C = 0.1). Lattice units; medians over `--rounds` alternations.
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from lbm_speed import make_solver, report  # noqa: E402  (puts the repository on sys.path)

from fidelity.lbm import runtime  # noqa: E402
from fidelity.lbm.solver import from_lanes, to_lanes  # noqa: E402

SHAPE, LANES, PAD = (128, 96, 32), 8, 64  # default box (cells), lanes per vector, padding vectors
MAX_DIFF = 1e-6  # largest |difference| of the shifted populations after two steps (fp32 round-off: 5e-9)
OPERATORS = {"bgk": ("bgk", None), "production": ("regularized", 0.1)}


def build(lattice, op: str, les: bool, shape: tuple):
    """Field and the even/odd AA kernels for a periodic box (lane layout: x = lane * nb + block)."""
    import taichi as ti

    from fidelity.lbm.collision import collide
    from fidelity.lbm.lattice import moments, velocity

    nx, ny, nz = shape
    nb, q, L = nx // LANES, lattice.q, LANES
    n = nb * ny * nz
    c = lattice.c.tolist()
    opp = [int(o) for o in lattice.opposite]
    f = ti.Vector.field(L, ti.f32, shape=(q, n + PAD))  # padded: the direction stride avoids 4 KiB aliasing

    @ti.func
    def rotate(v, shift: ti.template()):
        return ti.Vector([v[(lane + shift) % L] for lane in ti.static(range(L))])

    @ti.func
    def at(b, y, z):
        return (b * ny + y) * nz + z

    @ti.func
    def wrap(v, size: ti.template()):
        return ti.select(v < 0, v + size, ti.select(v >= size, v - size, v))

    @ti.func
    def load(k: ti.template(), b, y, z, sx: ti.template()):
        """Slot k of the cells x + sx (sx = -1, 0, 1) of block b, row (y, z)."""
        res = f[k, at(b, y, z)]
        if ti.static(sx == -1):
            v = f[k, at(ti.select(b > 0, b - 1, nb - 1), y, z)]
            res = ti.select(b > 0, v, rotate(v, -1))
        elif ti.static(sx == 1):
            v = f[k, at(ti.select(b < nb - 1, b + 1, 0), y, z)]
            res = ti.select(b < nb - 1, v, rotate(v, 1))
        return res

    @ti.func
    def store(k: ti.template(), b, y, z, sx: ti.template(), val):
        """Slot k of the cells x + sx of block b, row (y, z) = val (lane l of val is cell x = l nb + b)."""
        if ti.static(sx == 0):
            f[k, at(b, y, z)] = val
        elif ti.static(sx == 1):
            f[k, at(ti.select(b < nb - 1, b + 1, 0), y, z)] = ti.select(b < nb - 1, val, rotate(val, -1))
        else:
            f[k, at(ti.select(b > 0, b - 1, nb - 1), y, z)] = ti.select(b > 0, val, rotate(val, 1))

    @ti.func
    def relax(g, tau, coef):
        drho, j = moments(lattice, g)
        return collide(lattice, op, les, g, drho, velocity(j, drho), [], tau, coef)

    @ti.kernel
    def even(tau: ti.f32, coef: ti.f32):
        for t in range(n):
            out = relax([f[i, t] for i in ti.static(range(q))], tau, coef)
            for i in ti.static(range(q)):
                f[opp[i], t] = out[i]

    @ti.kernel
    def odd(tau: ti.f32, coef: ti.f32):
        for t in range(n):
            b, y, z = t // (ny * nz), (t // nz) % ny, t % nz
            g = [load(opp[k], b, wrap(y - c[k][1], ny), wrap(z - c[k][2], nz), -c[k][0])
                 for k in ti.static(range(q))]
            out = relax(g, tau, coef)
            for i in ti.static(range(q)):
                store(i, b, wrap(y + c[i][1], ny), wrap(z + c[i][2], nz), c[i][0], out[i])

    return f, even, odd


def pulled(lattice, post: np.ndarray) -> np.ndarray:
    """Pre-collision populations of the next step from post-collision ones: g_i(x) = post_i(x - c_i)."""
    return np.stack([np.roll(post[i], shift=tuple(lattice.c[i]), axis=(0, 1, 2)) for i in range(lattice.q)])


def mlups(step, cells: int, steps: int) -> float:
    import taichi as ti

    step(2)
    ti.sync()
    t0 = time.perf_counter()
    step(steps)
    ti.sync()
    return cells * steps / (time.perf_counter() - t0) / 1e6


def run(shape: tuple, rounds: int, steps: int) -> dict:
    from fidelity.lbm.stepper import smagorinsky_coefficient

    result = {"load_average_1min": os.getloadavg()[0], "shape": list(shape)}
    cells = int(np.prod(shape))
    for name, (op, smag) in OPERATORS.items():
        solver = make_solver("D3Q19", shape, op, smag)
        lat = solver.lattice
        f, even, odd = build(lat, op, smag is not None, shape)
        tau, coef = float(solver.tau), smagorinsky_coefficient(smag or 0.0)
        shifted = lat.w.reshape(-1, 1, 1, 1)
        start = np.zeros((lat.q, f.shape[1], LANES), np.float32)
        start[:, : solver.ncb] = to_lanes(pulled(lat, solver.populations() - shifted), LANES)
        f.from_numpy(start)
        solver.step(2)
        even(tau, coef)
        odd(tau, coef)
        reference = pulled(lat, solver.populations() - shifted)
        got = from_lanes(f.to_numpy()[:, : solver.ncb], shape)
        result[f"{name}_max_abs_diff"] = float(np.abs(got - reference).max())

        def aa(k, even=even, odd=odd, tau=tau, coef=coef):
            for _ in range(k // 2):
                even(tau, coef)
                odd(tau, coef)

        pairs = [(mlups(aa, cells, steps), mlups(solver.step, cells, steps)) for _ in range(rounds)]
        result[f"{name}_inplace_mlups"] = float(np.median([a for a, _ in pairs]))
        result[f"{name}_two_lattice_mlups"] = float(np.median([b for _, b in pairs]))
        result[f"{name}_speedup"] = float(np.median([a / b for a, b in pairs]))
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shape", type=int, nargs=3, default=SHAPE, metavar=("NX", "NY", "NZ"),
                   help="periodic box in cells (NX a multiple of 8; default 128 96 32, as lbm_speed.py)")
    p.add_argument("--rounds", type=int, default=3, help="alternations of the two schemes (median reported)")
    p.add_argument("--steps", type=int, default=40, help="steps per timed block (even)")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.steps < 2 or args.steps % 2:
        p.error("--rounds must be >= 1 and --steps an even number >= 2")
    if args.shape[0] % LANES or min(args.shape) < 3:
        p.error(f"--shape: NX must be a multiple of {LANES} and every size >= 3, got {args.shape}")
    runtime.init("cpu")
    result = run(tuple(args.shape), args.rounds, args.steps)
    report(result, args.json)
    wrong = [name for name in OPERATORS if result[f"{name}_max_abs_diff"] > MAX_DIFF]
    if wrong:
        print(f"error: the AA prototype differs from the solver by more than {MAX_DIFF:g} for {wrong}",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
