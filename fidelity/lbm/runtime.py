"""Taichi initialisation for the LBM solver, chosen by the caller (never at import time).

`init(arch)` is idempotent: a second call with the same arch is a no-op; asking for another arch after
initialisation raises, because re-initialising Taichi would destroy every existing field. Kernels are
compiled in fp32 with fast math and kept in Taichi's offline cache (in `<repo>/.taichi_cache` unless the
environment variable TI_OFFLINE_CACHE_FILE_PATH says otherwise), so a second run does not pay the JIT.

CPU threads (Linux): the threads Taichi starts are pinned round-robin to the CPUs the process may use, so
that its parallel workers run on distinct cores. Unpinned, the scheduler's wake-up placement kept both
workers of a 2-core machine on one CPU for whole runs (measured: 64×52×25 D3Q19 sweep 2.55 ms with both
workers on CPU 0, 1.58 ms pinned; per-thread CPU time from /proc/self/task). `pin_threads=False` leaves
placement to the OS, e.g. when several processes share the machine with fewer threads each.
"""

from __future__ import annotations

import os
from pathlib import Path

import taichi as ti

ARCHS = ("cpu", "auto", "cuda", "vulkan", "metal")
CACHE_DIR = Path(__file__).resolve().parents[2] / ".taichi_cache"
_state: dict = {}
_default_threads: list[int | None] = [None]


def init(arch: str = "cpu", threads: int | None = None, seed: int = 0, debug: bool = False,
         pin_threads: bool | None = None) -> str:
    """Initialise Taichi once; returns the backend actually in use ("x64", "cuda", ...).

    arch: "cpu" (default), "cuda", "vulkan", "metal", or "auto" (the first GPU backend present, else CPU).
    threads: CPU threads (default: `set_default_threads`'s, else one per CPU the process may use: Taichi's
    own default counts every core of the machine, even under `taskset -c 0`). seed: Taichi's random seed
    (the fluid kernels use no randomness and no order-dependent atomic sums, so CPU runs are
    bit-reproducible).
    pin_threads: pin Taichi's CPU threads to distinct cores (module doc); default: when Taichi uses all the
    CPUs the process may use (threads None or equal to their number) on a CPU backend.
    """
    if arch not in ARCHS:
        raise ValueError(f"unknown arch {arch!r}; choose one of {ARCHS}")
    if _state:
        if _state["requested"] != arch:
            raise RuntimeError(f"Taichi is already initialised with arch={_state['requested']!r}; "
                               f"cannot switch to {arch!r} in the same process (start a new one)")
        return _state["backend"]
    # "auto" tries CUDA, Vulkan, Metal, then falls back to the CPU; not Taichi's ti.gpu, whose list also
    # probes OpenGL/GLES, and that probe segfaults on headless Mesa machines (this VM, Taichi 1.7.4)
    target = {"cpu": ti.cpu, "auto": [ti.cuda, ti.vulkan, ti.metal], "cuda": ti.cuda, "vulkan": ti.vulkan,
              "metal": ti.metal}[arch]
    kwargs = dict(arch=target, default_fp=ti.f32, default_ip=ti.i32, fast_math=True, random_seed=seed,
                  offline_cache=True, debug=debug, log_level=ti.WARN)
    if "TI_OFFLINE_CACHE_FILE_PATH" not in os.environ:  # Taichi reads the variable itself
        kwargs["offline_cache_file_path"] = str(CACHE_DIR)
    threads = _default_threads[0] if threads is None else threads
    if threads is None:
        threads = _affinity_threads()
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    started = _thread_ids()
    _memoize_frontend_sources()
    ti.init(**kwargs)
    backend = ti.lang.impl.current_cfg().arch.name
    if backend in ("x64", "arm64") and _should_pin(pin_threads, threads):
        _pin(sorted(_thread_ids() - started))
    if arch not in ("auto", "cpu") and backend != arch:
        raise RuntimeError(f"Taichi backend {arch!r} was requested but is not available (got {backend!r}); "
                           "use arch='auto' to fall back to the CPU")
    _state.update(requested=arch, backend=backend)
    return backend


def _memoize_frontend_sources() -> None:
    """Read each kernel function's source, and format each of its source positions, once per process.

    Taichi's frontend (1.7) re-reads a `ti.func`'s source (inspect: tokenize) at every call it inlines,
    and attaches to every AST node it builds a source excerpt with a caret line (textwrap), building a
    node again for every iteration of a `ti.static` loop: the unrolled LBM kernels inline ~2,900 calls
    and visit the same few thousand nodes ~300,000 times. On a tiny D3Q19 env's first step the frontend
    took 60 s, 32 s of it formatting positions and 9 s reading sources (cProfile), on every new solver
    (the offline cache skips only the backend compilation that follows). Both depend only on the
    function and the node's position in it, so they are cached: identical sources and messages.
    """
    import functools

    from taichi.lang import kernel_impl
    from taichi.lang.ast import ast_transformer_utils as utils

    context = utils.ASTTransformerContext
    if getattr(context.get_pos_info, "memoized", False):
        return
    format_position = context.get_pos_info
    positions: dict[tuple, str] = {}

    def get_pos_info(ctx, node):
        body = getattr(node, "body", None)
        key = (ctx.file, ctx.func.func.__qualname__, ctx.lineno_offset, ctx.indent, type(node).__name__,
               node.lineno, node.end_lineno, node.col_offset, node.end_col_offset,
               body[0].lineno if isinstance(body, list) and body else None)
        if key not in positions:
            positions[key] = format_position(ctx, node)
        return positions[key]

    get_pos_info.memoized = True
    context.get_pos_info = get_pos_info
    # kernel_impl copies the source lines it gets into a new list, so sharing the cached one is safe
    kernel_impl.getsourcelines = functools.lru_cache(maxsize=None)(kernel_impl.getsourcelines)
    kernel_impl.getsourcefile = functools.lru_cache(maxsize=None)(kernel_impl.getsourcefile)


def set_default_threads(threads: int | None) -> None:
    """The CPU threads `init` uses when its caller names none (None: all cores): a worker process that
    shares the machine with others (training.workers) sets it before its env builds the solver."""
    if _state:
        raise RuntimeError("Taichi is already initialised; set its threads before the first solver")
    _default_threads[0] = None if threads is None else int(threads)


def requested_arch() -> str:
    """The arch `init` was called with ("cpu", "auto", ...); raises before initialisation."""
    if not _state:
        raise RuntimeError("call fidelity.lbm.runtime.init(arch) before creating a solver")
    return _state["requested"]


def is_cpu() -> bool:
    """True when the initialised backend runs on the CPU (x64/arm64); raises before initialisation."""
    requested_arch()
    return _state["backend"] in ("x64", "arm64")


def _thread_ids() -> set[int]:
    """Ids of this process's threads (Linux; empty elsewhere)."""
    try:
        return {int(t) for t in os.listdir("/proc/self/task")}
    except OSError:
        return set()


def _affinity_threads() -> int | None:
    """The number of CPUs the process may use where that is fewer than the machine's (taskset, a cpuset),
    else None. More Taichi threads than CPUs time-share them: one `"refined"` env pinned to one core ran
    14.4 s per physical second with 1 thread and 15.8 s with Taichi's 2 (2026-12-25, 3 episodes each)."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    allowed = len(os.sched_getaffinity(0))
    return allowed if allowed < (os.cpu_count() or allowed) else None


def _should_pin(pin_threads: bool | None, threads: int | None) -> bool:
    if not hasattr(os, "sched_setaffinity"):
        return False
    if pin_threads is not None:
        return pin_threads
    cpus = len(os.sched_getaffinity(0))
    return cpus > 1 and (threads is None or threads == cpus)


def _pin(thread_ids: list[int]) -> None:
    """Pin threads, in creation order, round-robin to the allowed CPUs: consecutive threads (Taichi's
    workers are started together) land on distinct CPUs."""
    cpus = sorted(os.sched_getaffinity(0))
    for k, tid in enumerate(thread_ids):
        try:
            os.sched_setaffinity(tid, {cpus[k % len(cpus)]})
        except OSError:  # the thread ended meanwhile
            pass
