"""One interface for everything that maps an observation to an action, so evaluation never cares what it runs.

`Controller.predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)` has the
signature of Stable-Baselines3's `predict`; `reset()` starts a new episode for stateful controllers.
`load_sac(PATH.zip, env)` loads a trained policy and checks it against the env's spaces; the baseline is in
`models.baseline`, and `models.load.load_controller` builds either kind from a command-line spec (this
module imports neither, so the dependencies run one way: controller <- baseline <- load).
"""

from __future__ import annotations

import abc
from pathlib import Path

import gymnasium as gym
import numpy as np


class ControllerError(ValueError):
    """A controller cannot be built or does not fit the env; the message names the problem and the fix."""


class Controller(abc.ABC):
    """Observation (env's Box, float32) -> action in [-1, 1]^n_joints (joint targets / joint range)."""

    name: str

    @abc.abstractmethod
    def predict(
        self,
        obs: np.ndarray,
        state: object = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, object]:
        """The action for `obs` and the (unused by SB3 MLPs) recurrent state."""

    def reset(self) -> None:  # noqa: B027 - stateless controllers need nothing
        """Forget the previous episode."""


class SACController(Controller):
    """A trained Stable-Baselines3 SAC policy (`model.zip`), run on the CPU."""

    def __init__(self, model, name: str):
        self.model = model
        self.name = name

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def _describe(space: gym.Space) -> str:
    if isinstance(space, gym.spaces.Box):
        return (f"Box(shape={space.shape}, dtype={space.dtype}, "
                f"low={space.low.min():g}.., high={space.high.max():g}..)")
    return repr(space)


def check_spaces(path: str, model_obs: gym.Space, model_act: gym.Space, env_obs: gym.Space,
                 env_act: gym.Space) -> None:
    """Refuse a policy whose observation or action space differs from the env's (shape, dtype, bounds)."""
    for what, mine, theirs in (("observation", model_obs, env_obs), ("action", model_act, env_act)):
        same = (
            isinstance(mine, gym.spaces.Box)
            and isinstance(theirs, gym.spaces.Box)
            and mine.shape == theirs.shape
            and mine.dtype == theirs.dtype
            and np.array_equal(mine.low, theirs.low)
            and np.array_equal(mine.high, theirs.high)
        )
        if not same:
            raise ControllerError(
                f"policy {path} was trained with {what} space {_describe(mine)} but this env has "
                f"{_describe(theirs)}; evaluate it with the env version it was trained on, or retrain it"
            )


def load_sac(path: str | Path, env: gym.Env) -> SACController:
    """Load a SAC `model.zip` on the CPU and check its spaces against `env`."""
    from stable_baselines3 import SAC

    path = Path(path)
    if path.suffix != ".zip" or not path.is_file():
        raise ControllerError(
            f"controller {str(path)!r} is neither 'baseline' nor an existing SAC model file (.zip); "
            "pass --controller baseline or the path of a model.zip written by training"
        )
    try:
        model = SAC.load(path, device="cpu")
    except Exception as exc:  # a zip that is not an SB3 SAC archive
        raise ControllerError(f"cannot load {path} as a Stable-Baselines3 SAC model: {exc}") from exc
    check_spaces(str(path), model.observation_space, model.action_space, env.observation_space,
                 env.action_space)
    return SACController(model, name=path.parent.name + "/" + path.stem if path.parent.name else path.stem)
