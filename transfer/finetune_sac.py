"""`FinetuneSAC`: stable-baselines3's SAC, adapted to continue a pretrained policy in another fidelity.

Everything in the project that reaches into SB3's internals is here, written against the version pinned in
constraints.txt (tests/test_finetune.py exercises each of them); on an SB3 upgrade, check these first:
- `SAC._sample_action`: explore with the policy from the first step (no uniform-random warm-up);
- `SAC._update_learning_rate`: hold the actor and the temperature (learning rate 0) during the critic
  warm-up;
- `SAC._setup_learn` and the actor optimizer's step pre-hook: the anchor's gradient (below);
- `SAC._excluded_save_params`: the anchor actor is not saved (it is rebuilt from the pretrained model.zip);
- the attributes a loaded model is reset with for the new fidelity (`from_pretrained`): `num_timesteps`,
  `buffer_size`, `replay_buffer`, and the temperature's `ent_coef`, `ent_coef_tensor`, `log_ent_coef`,
  `ent_coef_optimizer`.
The replay buffer's layout (`ReplayBuffer`'s arrays, `pos`, `full`) is the other internal the project relies
on, in transfer/replay.py, which carries pretraining transitions into the new buffer.
"""

from __future__ import annotations

from pathlib import Path

from stable_baselines3 import SAC

from training.runs import RunError


class FinetuneSAC(SAC):
    """SAC that explores with its (pretrained) policy from the first step, holds the actor and the entropy
    temperature still until env step `actor_starts` (critic warm-up: their learning rates are 0, so Adam
    leaves them unchanged while the critics adapt to the new fidelity's returns), and then, while
    `anchor_weight` > 0, pulls the actor towards the pretrained one.

    The anchor adds `weight * mean |a(s) - a0(s)|^2` to the actor loss, a(s) and a0(s) the deterministic
    (squashed, in [-1, 1]) actions of the actor and of the pretrained actor at a batch of replay
    observations; the weight falls linearly from `anchor_weight` at `actor_starts` to 0 at `actor_starts +
    anchor_steps`. It keeps the actor from following young critics, fitted to a small on-policy buffer,
    into actions where they extrapolate (the early dip, docs/transfer.md)."""

    actor_starts: int = 0
    anchor_weight: float = 0.0
    anchor_steps: int = 0
    anchor_model: str | None = None  # the pretrained model.zip whose actor is the anchor

    @classmethod
    def from_pretrained(cls, model: Path, venv, *, device: str, seed: int, tensorboard_log: str,
                        settings: dict, buffer_size: int, learning_starts: int, learning_rate: float,
                        ent_coef: str | float, actor_starts: int, anchor_weight: float,
                        anchor_steps: int) -> FinetuneSAC:
        """The SAC model.zip at `model` (actor, critics, targets, temperature) set up in `venv` for the new
        fidelity: env steps counted from 0, an empty replay buffer of `buffer_size` laid out for venv's
        envs, `settings` (SAC keyword arguments such as batch_size, gamma) applied, the temperature per
        `set_temperature`, and the pretrained actor itself as the anchor."""
        from stable_baselines3.common.buffers import ReplayBuffer

        sac = cls.load(model, env=venv, device=device, buffer_size=1, learning_starts=learning_starts,
                       learning_rate=learning_rate, tensorboard_log=tensorboard_log, verbose=0, **settings)
        sac.actor_starts, sac.anchor_weight, sac.anchor_steps = actor_starts, anchor_weight, anchor_steps
        sac.anchor_model = str(model)
        sac.num_timesteps = 0  # steps in the new fidelity
        sac.set_random_seed(seed)
        sac.buffer_size = buffer_size
        sac.replay_buffer = ReplayBuffer(buffer_size, sac.observation_space, sac.action_space,
                                         device=sac.device, n_envs=venv.num_envs)
        sac.set_temperature(ent_coef)
        return sac

    def set_temperature(self, ent_coef: str | float) -> None:
        """"keep": the loaded (auto-tuned) temperature; a float: fixed at it; "auto:VALUE": auto-tuned again,
        from VALUE."""
        import torch

        if isinstance(ent_coef, float):
            self.ent_coef, self.ent_coef_optimizer = ent_coef, None
            self.ent_coef_tensor = torch.tensor(ent_coef, device=self.device)
        elif ent_coef.startswith("auto:"):
            start = float(ent_coef.removeprefix("auto:"))
            self.ent_coef = f"auto_{start}"
            self.log_ent_coef = torch.log(torch.tensor([start], device=self.device)).requires_grad_(True)
            self.ent_coef_optimizer = torch.optim.Adam([self.log_ent_coef], lr=self.lr_schedule(1))

    def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
        return super()._sample_action(0, action_noise, n_envs)

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        if self.num_timesteps < self.actor_starts:
            for optimizer in (self.actor.optimizer, self.ent_coef_optimizer):
                for group in getattr(optimizer, "param_groups", []):
                    group["lr"] = 0.0

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_anchor"]

    def current_anchor_weight(self) -> float:
        """The anchor's weight at the current env step."""
        if self.anchor_steps <= 0:
            return 0.0
        left = 1.0 - (self.num_timesteps - self.actor_starts) / self.anchor_steps
        return self.anchor_weight * min(max(left, 0.0), 1.0)

    def _setup_learn(self, *args, **kwargs):
        result = super()._setup_learn(*args, **kwargs)
        if self.anchor_weight > 0 and getattr(self, "_anchor", None) is None:
            self._anchor = _frozen_actor(Path(self.anchor_model), self.device)
            self.actor.optimizer.register_step_pre_hook(self._anchor_gradient)
        return result

    def _anchor_gradient(self, optimizer, args, kwargs) -> None:
        """Optimizer pre-step hook: add the anchor's gradient to the actor loss's."""
        import torch

        weight = self.current_anchor_weight()
        if weight <= 0 or self.num_timesteps < self.actor_starts:
            return
        obs = self.replay_buffer.sample(self.batch_size, env=self._vec_normalize_env).observations
        with torch.no_grad():
            target = self._anchor(obs, deterministic=True)
        loss = weight * ((self.actor(obs, deterministic=True) - target) ** 2).sum(dim=1).mean()
        loss.backward()
        self.logger.record("train/anchor_loss", loss.item())


def _frozen_actor(model: Path, device):
    """The actor of the SAC model.zip at `model`, without gradients."""
    if not model.is_file():
        raise RunError(f"the anchor policy {model} (this run's --init) is gone; put it back there to "
                       "continue the run")
    actor = SAC.load(model, device=device).actor
    actor.requires_grad_(False)
    return actor
