"""PPO's hyper-parameters (``PPOSettings``), set from the command line as ``--set ppo.KEY=VALUE``.

The defaults are MuJoCo Playground's humanoid joystick PPO (Brax's trainer: unrolls of 20
steps, 4 passes over each batch, learning rate 3e-4, entropy cost 0.01, gradient norm clipped
at 1, observation normalisation, 512-256-128 networks) scaled down for a 2-core CPU. Playground
runs 8,192 envs and one unroll of each per training step: 32 minibatches of 256 unrolls, 163,840
env steps a step. Here 128 envs and 2,560 env steps a training step (4 minibatches of 32
unrolls), so that a step takes seconds, not minutes, on the CPU, and every sample is used as
often as there (4 passes, 4 gradient steps of 640 transitions per 2,560). The discount is the
walk config's ``agent.gamma``, 0.99 (2 s ahead at 50 Hz; Playground's humanoids use 0.97), so
that both methods look as far ahead on the same reward.

Brax's trainer runs in epochs of ``epoch_training_steps`` training steps, one jitted call each;
the training command saves and checks its wall-clock budget between epochs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from mjxwalk.config import loading
from mjxwalk.errors import ConfigError

#: The prefix of the ``--set`` keys that are PPO's, not the env config's.
PREFIX = "ppo."


@dataclasses.dataclass(frozen=True)
class PPOSettings:
    """Brax PPO's hyper-parameters for one run (``brax.training.agents.ppo.train``'s names)."""

    num_envs: int = 128
    unroll_length: int = 20
    batch_size: int = 32  # unrolls per minibatch
    num_minibatches: int = 4
    num_updates_per_batch: int = 4  # passes over each batch
    epoch_training_steps: int = 8  # training steps per jitted epoch: 20,480 env steps
    num_timesteps: int = 1_000_000_000  # env steps at most; --minutes usually stops it first
    learning_rate: float = 3e-4
    entropy_cost: float = 1e-2
    discounting: float = 0.99
    gae_lambda: float = 0.95
    clipping_epsilon: float = 0.3  # Brax's default, which Playground keeps
    max_grad_norm: float = 1.0
    reward_scaling: float = 1.0
    normalize_observations: bool = True
    policy_hidden: tuple[int, ...] = (512, 256, 128)
    value_hidden: tuple[int, ...] = (512, 256, 128)
    # Brax's training-metrics logger: each epoch, the return, length, goal and fall rate of the
    # last 100 episodes. Its host callback keeps the epoch's program out of JAX's persistent
    # compilation cache, so a run with it compiles afresh (the tests turn it off).
    episode_metrics: bool = True

    def validate(self) -> None:
        """Raises ``ConfigError`` naming the first value out of range."""
        for name in (
            "num_envs",
            "unroll_length",
            "batch_size",
            "num_minibatches",
            "num_updates_per_batch",
            "epoch_training_steps",
            "num_timesteps",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"ppo.{name} must be at least 1, got {getattr(self, name)}")
        if (self.batch_size * self.num_minibatches) % self.num_envs:
            raise ConfigError(
                "ppo.batch_size x ppo.num_minibatches must be a multiple of ppo.num_envs"
                f" (Brax unrolls every env alike), got {self.batch_size} x"
                f" {self.num_minibatches} and {self.num_envs} envs"
            )
        for name in ("learning_rate", "clipping_epsilon", "max_grad_norm", "reward_scaling"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ppo.{name} must be positive, got {getattr(self, name)}")
        if self.entropy_cost < 0:
            raise ConfigError(f"ppo.entropy_cost must be >= 0, got {self.entropy_cost}")
        if not 0 < self.discounting <= 1:
            raise ConfigError(f"ppo.discounting must be in (0, 1], got {self.discounting}")
        if not 0 <= self.gae_lambda <= 1:
            raise ConfigError(f"ppo.gae_lambda must be in [0, 1], got {self.gae_lambda}")
        for name in ("policy_hidden", "value_hidden"):
            widths = getattr(self, name)
            if not widths or any(w < 1 for w in widths):
                raise ConfigError(f"ppo.{name} must be a non-empty list of widths >= 1")

    @property
    def env_steps_per_training_step(self) -> int:
        return self.batch_size * self.num_minibatches * self.unroll_length

    @property
    def updates_per_training_step(self) -> int:
        """Gradient steps of one training step."""
        return self.num_updates_per_batch * self.num_minibatches

    @property
    def env_steps_per_epoch(self) -> int:
        return self.epoch_training_steps * self.env_steps_per_training_step

    @property
    def epochs(self) -> int:
        """Epochs to reach ``num_timesteps`` (Brax rounds up to whole epochs)."""
        return math.ceil(self.num_timesteps / self.env_steps_per_epoch)

    def updates_at(self, env_steps: int) -> int:
        """Gradient steps taken once ``env_steps`` env steps are trained."""
        return env_steps // self.env_steps_per_training_step * self.updates_per_training_step


def split_overrides(overrides: Sequence[str]) -> tuple[list[str], list[str]]:
    """``--set`` assignments split into (PPO's ``ppo.KEY=VALUE``, the env config's)."""
    ppo = [a for a in overrides if a.strip().startswith(PREFIX)]
    return ppo, [a for a in overrides if not a.strip().startswith(PREFIX)]


def from_dict(raw: dict, overrides: Sequence[str] = ()) -> PPOSettings:
    """``PPOSettings`` from a mapping plus ``ppo.KEY=VALUE`` assignments, typed and checked as
    the config's own keys are (``mjxwalk.config.loading``).

    Raises:
        ConfigError: An unknown key, a wrong type or a value out of range.
    """
    outer = {"ppo": dict(raw)}
    for assignment in overrides:
        loading._apply_override(outer, assignment)
    settings = loading._build(PPOSettings, outer["ppo"], "ppo")
    settings.validate()
    return settings


def to_dict(settings: PPOSettings) -> dict:
    """Plain data (lists for tuples), as the run folder's ``ppo.yaml`` stores it."""
    return {
        k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(settings).items()
    }
