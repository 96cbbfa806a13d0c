"""Shared test setup: headless rendering and quiet Gymnasium bound warnings."""

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")
# Taichi's own IR optimizations off for the tests: the suite compiles dozens of kernel configurations from a
# cold cache in CI, and this halves their compile time (measured: 55 -> 29 s for two 3-D boundary tests);
# LLVM still optimizes, results agree within the tests' tolerances. Benchmarks and runs keep the default.
os.environ.setdefault("TI_ADVANCED_OPTIMIZATION", "0")
warnings.filterwarnings("ignore", message=".*Box observation space .* is .*infinity.*")
