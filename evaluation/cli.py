"""Small helpers shared by the evaluation and transfer CLIs: input errors, output-path safety, the env.

Headless rendering: importing `fidelity` sets MUJOCO_GL=egl when there is no display (before MuJoCo loads).
"""

from __future__ import annotations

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


def make_env(sim: str, options: dict, render_mode: str | None = None) -> gym.Env:
    """The fast-start env for `sim` with fidelity `options` (e.g. from `fidelity.cli.fidelity_options`)."""
    import training  # noqa: F401 - registers FishFastStart-v0

    try:
        return gym.make("FishFastStart-v0", sim=sim, render_mode=render_mode, **options)
    except (ValueError, TypeError, ImportError) as exc:
        raise UsageError(f"cannot build the {sim!r} simulation with options {options}: {exc}") from exc


def fail(exc: Exception) -> int:
    print(f"error: {exc}", file=sys.stderr)
    return 2
