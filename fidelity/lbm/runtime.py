"""Taichi initialisation for the LBM solver, chosen by the caller (never at import time).

`init(arch)` is idempotent: a second call with the same arch is a no-op; asking for another arch after
initialisation raises, because re-initialising Taichi would destroy every existing field. Kernels are
compiled in fp32 with fast math and kept in Taichi's offline cache (in `<repo>/.taichi_cache` unless the
environment variable TI_OFFLINE_CACHE_FILE_PATH says otherwise), so a second run does not pay the JIT.
"""

from __future__ import annotations

import os
from pathlib import Path

import taichi as ti

ARCHS = ("cpu", "auto", "cuda", "vulkan", "metal")
CACHE_DIR = Path(__file__).resolve().parents[2] / ".taichi_cache"
_state: dict = {}


def init(arch: str = "cpu", threads: int | None = None, seed: int = 0, debug: bool = False) -> str:
    """Initialise Taichi once; returns the backend actually in use ("x64", "cuda", ...).

    arch: "cpu" (default), "cuda", "vulkan", "metal", or "auto" (the first GPU backend present, else CPU).
    threads: CPU threads (default: all cores). seed: Taichi's random seed (the fluid kernels use no
    randomness and no order-dependent atomic sums, so CPU runs are bit-reproducible).
    """
    if arch not in ARCHS:
        raise ValueError(f"unknown arch {arch!r}; choose one of {ARCHS}")
    if _state:
        if _state["requested"] != arch:
            raise RuntimeError(f"Taichi is already initialised with arch={_state['requested']!r}; "
                               f"cannot switch to {arch!r} in the same process (start a new one)")
        return _state["backend"]
    target = {"cpu": ti.cpu, "auto": ti.gpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "metal": ti.metal}[arch]
    kwargs = dict(arch=target, default_fp=ti.f32, default_ip=ti.i32, fast_math=True, random_seed=seed,
                  offline_cache=True, debug=debug, log_level=ti.WARN)
    if "TI_OFFLINE_CACHE_FILE_PATH" not in os.environ:  # Taichi reads the variable itself
        kwargs["offline_cache_file_path"] = str(CACHE_DIR)
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    ti.init(**kwargs)
    backend = ti.lang.impl.current_cfg().arch.name
    if arch not in ("auto", "cpu") and backend != arch:
        raise RuntimeError(f"Taichi backend {arch!r} was requested but is not available (got {backend!r}); "
                           "use arch='auto' to fall back to the CPU")
    _state.update(requested=arch, backend=backend)
    return backend


def requested_arch() -> str:
    """The arch `init` was called with ("cpu", "auto", ...); raises before initialisation."""
    if not _state:
        raise RuntimeError("call fidelity.lbm.runtime.init(arch) before creating a solver")
    return _state["requested"]


def is_cpu() -> bool:
    """True when the initialised backend runs on the CPU (x64/arm64); raises before initialisation."""
    requested_arch()
    return _state["backend"] in ("x64", "arm64")
