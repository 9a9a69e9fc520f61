"""Which env each phase trains in: the one place that maps ``config.phase`` to an env class.

A new env is a class implementing ``mjxwalk.env.base.Env``, constructed as
``cls(config, mj_model=None, mjx_model=None)``; give its phase a line in ``ENVS`` (and
``config.PHASES``).
"""

from __future__ import annotations

from mjxwalk.config import Config
from mjxwalk.env.base import Env
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.env.step_level import StepLevelEnv

#: The env class of each phase.
ENVS = {
    "low_level": LowLevelEnv,
    "high_level": StepLevelEnv,
    "mixed_level": StepLevelEnv,
}


def make_env(cfg: Config, mj_model=None, mjx_model=None) -> Env:
    """The env of the config's phase: ``LowLevelEnv`` or ``StepLevelEnv`` (high, mixed)."""
    return ENVS[cfg.phase](cfg, mj_model, mjx_model)
