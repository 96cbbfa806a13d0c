"""Small helpers shared by the transfer CLIs: input errors, output-path safety, the env.

Headless rendering: importing `fidelity` sets MUJOCO_GL=egl when there is no display (before MuJoCo loads).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym


class UsageError(ValueError):
    """Bad command-line input; the CLI prints it and exits with status 2 before writing anything."""


def check_out_dir(path: Path, overwrite: bool) -> None:
    """Refuse an existing non-empty directory (or a file) unless `overwrite`; creates nothing."""
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out {path} exists and is not a directory; choose a directory path")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise UsageError(f"--out {path} is not empty; choose a new directory or pass --overwrite to replace "
                         "the files this command writes there")


def check_out_file(path: Path, overwrite: bool) -> None:
    """Refuse an existing file unless `overwrite`, and a path whose parent is a file; creates nothing."""
    if path.is_dir():
        raise UsageError(f"--out {path} is a directory; give a file name such as video.mp4")
    if path.exists() and not overwrite:
        raise UsageError(f"--out {path} exists; choose another name or pass --overwrite")


def add_env_args(ap: argparse.ArgumentParser) -> None:
    """--sim and the fidelity options (--fluid-model for mujoco; --resolution, --lattice for lbm)."""
    ap.add_argument("--sim", default="mujoco", help="fidelity: mujoco (default) or lbm")
    ap.add_argument("--fluid-model", default=None,
                    help="MuJoCo fluid model: inertia (the env's default) or ellipsoid")
    ap.add_argument("--resolution", default=None,
                    help="LBM preset: cpu (dx 0.02 m, the default), fine (0.01 m) or gpu (0.005 m)")
    ap.add_argument("--lattice", default=None, help="LBM lattice: D3Q19 (the default) or D2Q9 (2-D section)")


def env_options(args: argparse.Namespace) -> dict:
    """The fidelity options given on the command line (only those set)."""
    names = ("fluid_model", "resolution", "lattice")
    return {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}


def make_env(sim: str, options: dict, render_mode: str | None = None) -> gym.Env:
    """The fast-start env for `sim` with fidelity `options` (e.g. from `env_options`)."""
    import training  # noqa: F401 - registers FishFastStart-v0

    try:
        return gym.make("FishFastStart-v0", sim=sim, render_mode=render_mode, **options)
    except (ValueError, TypeError, ImportError) as exc:
        raise UsageError(f"cannot build the {sim!r} simulation with options {options}: {exc}") from exc


def fail(exc: Exception) -> int:
    print(f"error: {exc}", file=sys.stderr)
    return 2
