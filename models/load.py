"""`load_controller(spec, env)`: any controller the CLIs accept, from its command-line spec."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from models.baseline import BaselineController, BaselineParams
from models.controller import Controller, ControllerError, load_sac


def load_controller(spec: str, env: gym.Env) -> Controller:
    """`"baseline"` -> the C-start baseline with models/baseline.yaml; `"baseline:PARAMS.yaml"` -> with
    another calibration file (named after it); anything else -> the path of a SAC model.zip."""
    if spec == "baseline" or spec.startswith("baseline:"):
        if spec == "baseline":
            return BaselineController.for_env(env)
        path = Path(spec.removeprefix("baseline:"))
        if not path.is_file():
            raise ControllerError(f"baseline parameter file {path} does not exist; give a YAML written by "
                                  "python -m evaluation.calibrate_baseline")
        controller = BaselineController.for_env(env, BaselineParams.from_yaml(path))
        controller.name = f"baseline:{path.stem}"
        return controller
    return load_sac(spec, env)
