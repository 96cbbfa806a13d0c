"""Shared test setup: headless rendering and quiet Gymnasium bound warnings."""

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")
warnings.filterwarnings("ignore", message=".*Box observation space .* is .*infinity.*")
