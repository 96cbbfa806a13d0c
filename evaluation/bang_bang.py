"""A bang-bang reference for agility: every joint to one stop, then to the other, the fastest bend the servo
allows, swept over the switch time; the best speeds and acceleration it reaches in a fidelity.

    python -m evaluation.bang_bang [--sim mujoco|lbm] [--resolution refined] [--lbm KEY=VALUE ...]
        [--switch 0.04:0.60:0.04] [--out DIR] [--overwrite]

The C-start's two strokes at their limit: all five joint targets at +1 (60°, the fish bends into a C) from
rest, then at -1 from `switch` seconds on, the servo (Eq. 7, 300°/s) slewing each joint as fast as it may.
Per switch time (one episode, heading 0, no goal: the quantities are goal-free): the maximum CoM speed, the
maximum forward speed (CoM velocity along the head) and the maximum CoM acceleration |dv/dt| (BL/s, BL/s²),
and the maximum yaw rate (deg/s). Over the sweep, the best of each bounds what this family of open-loop
strokes reaches: a reference for the policies' Stage I speed (no more than the CoM speed) and acceleration
along the goal (no more than |dv/dt|), not a bound over every policy. Writes DIR/bang_bang.json and prints
a table; --out default runs/bang_bang/<sim>.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from evaluation.cli import UsageError, check_out_dir, fail, make_env
from evaluation.metrics import forward_speed_bl_s
from fidelity.body import BODY_LENGTH
from fidelity.cli import add_fidelity_args, fidelity_options, pin_body
from models.controller import Controller
from training.episode import run_episode


class BangBang(Controller):
    """Actions +1 on every joint until `switch` s, then -1 (control steps of `control_dt` s)."""

    def __init__(self, switch: float, control_dt: float):
        self.name = f"bang-bang {switch:g} s"
        self.switch_step = round(switch / control_dt)
        self._step = 0

    def reset(self) -> None:
        self._step = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        sign = 1.0 if self._step < self.switch_step else -1.0
        self._step += 1
        return np.full(5, sign, np.float32), None


def stroke_figures(env, switch: float) -> dict:
    """One bang-bang episode from rest at heading 0: its goal-free agility figures (BL/s, BL/s², deg/s)."""
    traj = run_episode(env, BangBang(switch, env.unwrapped.physics.control_dt), 0.0, 0.0, seed=0).trajectory
    accel = np.gradient(traj.com_vel, traj.time, axis=0)
    return {"switch_s": switch,
            "max_speed_bl_s": float(np.linalg.norm(traj.com_vel, axis=1).max() / BODY_LENGTH),
            "max_forward_speed_bl_s": float(forward_speed_bl_s(traj, BODY_LENGTH).max()),
            "max_accel_bl_s2": float(np.linalg.norm(accel, axis=1).max() / BODY_LENGTH),
            "max_yaw_rate_deg_s": float(np.degrees(np.abs(traj.yaw_rate).max()))}


def parse_switch(text: str) -> list[float]:
    try:
        start, stop, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--switch {text!r}: use START:STOP:STEP in s, e.g. 0.04:0.60:0.04") from None
    if not 0 < start <= stop < 1.0 or step <= 0:
        raise argparse.ArgumentTypeError(f"--switch {text!r}: need 0 < START <= STOP < 1 s (the episode) and "
                                         "STEP > 0")
    return [round(v, 6) for v in np.arange(start, stop + 1e-9, step)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m evaluation.bang_bang", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_fidelity_args(ap)
    ap.add_argument("--switch", type=parse_switch, default=parse_switch("0.04:0.60:0.04"),
                    help="switch times START:STOP:STEP in s (default 0.04:0.60:0.04)")
    ap.add_argument("--out", type=Path, help="output folder (default runs/bang_bang/<sim>)")
    ap.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty --out")
    args = ap.parse_args(argv)
    out = args.out or Path("runs/bang_bang") / args.sim
    try:
        check_out_dir(out, args.overwrite)
        env = make_env(args.sim, fidelity_options(args))
    except UsageError as exc:
        return fail(exc)
    rows = []
    for switch in args.switch:
        rows.append(stroke_figures(env, switch))
        print("  ".join(f"{k} {v:.2f}" for k, v in rows[-1].items()), flush=True)
    keys = [k for k in rows[0] if k != "switch_s"]
    best = {k: max(rows, key=lambda r, k=k: r[k]) for k in keys}
    doc = {"fidelity": pin_body({"sim": args.sim, **fidelity_options(args)}, env.unwrapped.physics),
           "strokes": rows, "best": {k: {"value": best[k][k], "switch_s": best[k]["switch_s"]} for k in keys}}
    env.close()
    out.mkdir(parents=True, exist_ok=True)
    (out / "bang_bang.json").write_text(json.dumps(doc, indent=2) + "\n")
    for k in keys:
        print(f"best {k}: {best[k][k]:.2f} (switch {best[k]['switch_s']:g} s)")
    print(f"wrote {out / 'bang_bang.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
