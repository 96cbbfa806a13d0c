"""Render one episode to an MP4, offscreen (MuJoCo; headless via EGL), with target arrow and CoM trail.

    python -m evaluation.render [--sim mujoco|lbm] [--resolution cpu] [--lattice D3Q19|D2Q9]
        [--controller baseline|PATH.zip] [--direction 60] [--out video.mp4] [--width 640] [--height 480]
        [--camera top|angled|vorticity|speed|top:vorticity|...] [--vmax V] [--steps N] [--seed 0]
        [--overwrite]

One frame after the reset and one per control step (51 frames for the 1 s episode, played at the control
rate, 50 fps, so the video runs in real time). The initial heading gets the protocol's ±2° deviation
drawn from --seed, as trial 0 of `evaluation.evaluate`. An existing --out is refused unless --overwrite;
the file appears only when the video is complete.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from evaluation.cli import UsageError, check_out_file, fail, make_env
from evaluation.protocol import trial_specs
from fidelity.body import Overlay
from fidelity.cli import add_fidelity_args, fidelity_options
from models.controller import ControllerError
from models.load import load_controller
from training.episode import Episode, run_episode


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m evaluation.render", description=__doc__.split("\n\n")[0])
    add_fidelity_args(ap)
    ap.add_argument("--controller", default="baseline",
                    help="'baseline' (default), 'baseline:PARAMS.yaml' or a SAC model.zip path")
    ap.add_argument("--direction", type=float, default=60.0,
                    help="target direction, deg counter-clockwise from +x (default 60)")
    ap.add_argument("--out", type=Path, default=Path("runs/video.mp4"), help="MP4 (default runs/video.mp4)")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--camera", default="top",
                    choices=("top", "angled", "vorticity", "speed", "top:vorticity", "top:speed",
                             "angled:vorticity", "angled:speed"),
                    help="MuJoCo camera (top, angled) or, with --sim lbm, the flow field of the window's "
                         "mid-plane with the fish outline (vorticity z, speed), or a camera's shaded fish "
                         "over that field (top:vorticity, ...; colour bar and 1 BL scale bar)")
    ap.add_argument("--vmax", type=float, default=None,
                    help="with an LBM field: its colour limit, 1/s or m/s (default 30 1/s, 0.5 m/s)")
    ap.add_argument("--steps", type=int, default=None,
                    help="stop after this many control steps (default: the whole episode)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the ±2° heading deviation (default 0)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    return ap.parse_args(argv)


def render_episode(env, controller, direction: float, seed: int, width: int, height: int, camera: str,
                   steps: int | None, vmax: float | None = None) -> tuple[list[np.ndarray], Episode]:
    """Frames (height, width, 3) uint8 of one episode (after the reset and every control step), with the
    CoM trail and the target arrow drawn in, and the episode; `vmax`: the LBM field's colour limit."""
    scale = {} if vmax is None else {"vmax": vmax}
    spec = trial_specs(direction, 1, seed)[0]
    frames: list[np.ndarray] = []

    def grab(env, states) -> None:
        stage = "I" if env.unwrapped.task.stage == 1 else "II"
        goal = math.degrees(spec.escape_direction)
        label = f"t = {states[-1].time:.2f} s  stage {stage}  goal {goal:.0f} deg"
        overlay = Overlay(trail=np.array([s.com_pos for s in states]), target_direction=spec.escape_direction,
                          target_origin=tuple(states[0].com_pos), label=label)
        frames.append(env.unwrapped.physics.render(width, height, camera=camera, overlay=overlay, **scale))

    episode = run_episode(env, controller, spec.heading, spec.escape_direction, spec.seed, max_steps=steps,
                          on_step=grab)
    return frames, episode


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.width < 16 or args.height < 16 or args.width % 2 or args.height % 2:
            raise UsageError(f"--width {args.width} --height {args.height}: need even sizes of at least "
                             "16 px (H.264 with yuv420p)")
        if args.vmax is not None and not args.vmax > 0:
            raise UsageError(f"--vmax {args.vmax:g}: give a positive colour limit")
        if args.steps is not None and args.steps < 1:
            raise UsageError(f"--steps {args.steps}: need at least 1 step")
        if not -180.0 <= args.direction <= 180.0:
            raise UsageError(f"--direction {args.direction:g}: give an angle in [-180, 180] deg")
        if args.out.suffix.lower() != ".mp4":
            raise UsageError(f"--out {args.out}: the video is written as MP4; give a name ending in .mp4")
        check_out_file(args.out, args.overwrite)
        if args.camera.rpartition(":")[2] in ("vorticity", "speed") and args.sim != "lbm":
            raise UsageError(f"--camera {args.camera} shows the LBM flow field; use it with --sim lbm")
        env = make_env(args.sim, fidelity_options(args))
        controller = load_controller(args.controller, env)
    except (UsageError, ControllerError) as exc:
        return fail(exc)
    frames, _ = render_episode(env, controller, args.direction, args.seed, args.width, args.height,
                               args.camera, args.steps, vmax=args.vmax)
    fps = env.metadata["render_fps"]
    env.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    partial = args.out.with_name(args.out.stem + ".partial.mp4")
    with imageio.get_writer(partial, fps=fps, codec="libx264", macro_block_size=2, quality=7) as writer:
        for frame in frames:
            writer.append_data(frame)
    partial.replace(args.out)
    print(f"wrote {args.out}: {len(frames)} frames, {args.width}x{args.height}, {fps} fps, "
          f"{args.sim} fidelity")
    return 0


if __name__ == "__main__":
    sys.exit(main())
