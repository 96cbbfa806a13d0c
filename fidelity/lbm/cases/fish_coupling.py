"""Does the C-start depend on the coupling's stabilization? (issue 26, item 5; SI units, world frame.)

The explicit coupling (physics.py) gives each link an invisible added mass M_a = `added_mass` x strip
theory and feeds M_a a back one coupling interval late: the answer should not depend on the factor, and
the interval (`coupling_intervals` per physics step) should be short enough not to matter. The case
replays fish_convergence's recorded open-loop commands (the baseline's 60° C-start in MuJoCo) with the
sharp body at `preset` and reports the heading change, the displacement along the goal (BL) and the
peak speed (BL/s) at each factor of `factors` and each interval count of `intervals`.

A single run cannot show a 2 % effect: the momentum exchange books each node the body covers or uncovers
at once, so the wrench on a link jumps from step to step (the rms of its second difference is twice its
rms at 0.02 m in 3-D), and C-starts at factors 2.00 and 2.05 end up to 9° apart in 3-D at 0.02 m, 2.5°
in 2-D at 0.01 m. Each configuration is therefore an ensemble over the fish's placement on the lattice:
`members` starts along headings 0, 1°, 2°, ... (the goal turned with it; a degree moves the tail tip by
half a 0.01 m cell; fish_convergence.ensemble), and the rows compare ensemble means:
- each factor against the first, at every interval count (tolerance 2 %, issue 26);
- each interval count against the previous one at the first factor (2 %: the coupling's time error well
  below the 10 % of the convergence criterion).
The notes give the means, the standard deviations and the standard error of the difference. Every run's
metrics go to out/fish_coupling_<lattice>_<preset>.csv.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fidelity.lbm.cases import register, row
from fidelity.lbm.cases.fish_convergence import ensemble
from fidelity.lbm.cases.ib_flow import write_history

METRICS = ("heading change (deg)", "displacement (BL)", "peak speed (BL/s)")
TOL = 0.02


@register("fish_coupling")
def coupling(quick: bool, out: Path, preset: str = "refined", lattice: str = "D2Q9", wall: str = "slip",
             factors: str = "2,3", intervals: str = "1,2,4", members: int = 4,
             nu: float = 1.0e-6) -> list[dict]:
    """Rows of the module doc; quick: preset "cpu" (0.02 m), intervals 1 and 2, two members."""
    if quick:
        preset, intervals, members = "cpu", "1,2", 2
    factor_list = [float(f) for f in str(factors).split(",")]  # `--set factors=2` arrives as a number
    interval_list = [int(n) for n in str(intervals).split(",")]
    runs = {}  # (intervals, factor) -> (members, len(METRICS))
    table = {"intervals": [], "added_mass": [], "start_heading_deg": [], **{m: [] for m in METRICS}}
    for n in interval_list:
        for f in factor_list:
            members_run = ensemble(preset, "openloop60", lattice, members, body="sharp", wall=wall,
                                   added_mass=f, coupling_intervals=n, nu=nu)
            runs[n, f] = np.array([[m[k] for k in METRICS] for _, _, m in members_run])
            for h0, _, m in members_run:
                for key, v in (("intervals", n), ("added_mass", f), ("start_heading_deg", h0),
                               *((k, m[k]) for k in METRICS)):
                    table[key].append(v)
    write_history(Path(out) / f"fish_coupling_{lattice}_{preset}.csv",
                  {k: np.array(v) for k, v in table.items()})
    tag = f"{lattice} {preset} sharp {wall}" + ("" if nu == 1.0e-6 else f" nu={nu:g}")
    rows, first = [], factor_list[0]
    for n in interval_list:
        for f in factor_list[1:]:
            rows += _compare(f"added_mass {f:g} vs {first:g}, {n} coupling interval(s) ({tag})",
                             runs[n, first], runs[n, f], (f"factor {first:g}", f"factor {f:g}"))
    for prev, n in zip(interval_list, interval_list[1:], strict=False):
        rows += _compare(f"{n} vs {prev} coupling intervals, added_mass {first:g} ({tag})",
                         runs[prev, first], runs[n, first], (f"{prev} intervals", f"{n} intervals"))
    return rows


def _compare(what: str, ref: np.ndarray, got: np.ndarray, names: tuple[str, str]) -> list[dict]:
    """One row per metric: the ensemble mean of `got` against that of `ref` (members, len(METRICS))."""
    rows = []
    for j, key in enumerate(METRICS):
        a, b = ref[:, j], got[:, j]
        se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b)) if len(a) > 1 else float("nan")
        note = (f"ensemble means over {len(a)} start headings: {names[0]} {a.mean():.4g} "
                f"(sd {a.std(ddof=1):.2g}), {names[1]} {b.mean():.4g} (sd {b.std(ddof=1):.2g}); standard "
                f"error of the difference {se:.2g}")
        rows.append(row("fish_coupling", f"{key}, {what}", a.mean(), b.mean(), tol=TOL, note=note))
    return rows
