"""What a phase is, in one place: its env class, the action spaces it offers and its explorer.

``config.phase`` names one of ``PHASES``. Everything that differs between the phases and is not an
env's own business (its observation, reward and timing are) is a field of its ``Phase`` here, so
the trainer reads a phase and holds no branch on its name. ``config.PHASES`` lists the same names
for the config's own check: the config sits below the envs and cannot import them, and
``tests/test_env_interface.py`` keeps the two lists equal.

A new phase: its env class (``mjxwalk.env.base.Env``, built as ``cls(config, mj_model=None,
mjx_model=None)``), a ``Phase`` line in ``PHASES`` and its name in ``config.PHASES``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

from mjxwalk.agent import anneal, explore, spaces
from mjxwalk.agent.spaces import ActionSpace
from mjxwalk.config import Config
from mjxwalk.env.base import Env
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.env.step_level import StepLevelEnv, gait_params

#: ``(config, action space) -> explorer``: ``explore(key, greedy_action, updates, env_state)
#: -> (action, explored)`` (``mjxwalk.agent.explore.Explorer``).
MakeExplorer = Callable[[Config, ActionSpace], Callable]


def epsilon_greedy(cfg: Config, space: ActionSpace) -> Callable:
    """Epsilon-greedy on the ``train.epsilon_*`` schedule, drawing the space's random actions."""
    t = cfg.train
    return explore.make_epsilon_greedy(
        t.epsilon_start, t.epsilon_end, t.epsilon_decay_updates, space.random
    )


def step_explorer(cfg: Config, space: ActionSpace) -> Callable:
    """The whole-step phases' ``steps.explorer``: simulated annealing over the six actions with
    the gait's displacement model (Sec. 3.4.3), or epsilon-greedy."""
    st = cfg.steps
    if st.explorer != "annealing":
        return epsilon_greedy(cfg, space)
    gait = gait_params(cfg)
    return anneal.make_annealing(
        st.anneal_iterations,
        st.anneal_temperature_start,
        st.anneal_temperature_end,
        st.anneal_decay_updates,
        gait.step_length,
        gait.turn_angle,
    )


@dataclasses.dataclass(frozen=True)
class Phase:
    """What the trainer needs to know of one phase besides its env's members."""

    env: type[Env]
    #: the action space of each ``agent.value`` the phase offers
    spaces: Mapping[str, ActionSpace]
    explorer: MakeExplorer
    shaping: bool  # whether step-generator demonstrations may shape it (``mjxwalk.shaping``)


#: The low level's per-joint codes, greedy (Sec. 3.6.3) or factorised; its explorer is
#: epsilon-greedy whatever ``steps.explorer`` says (a ``steps`` key).
_LOW = Phase(
    env=LowLevelEnv,
    spaces={"greedy": spaces.LOW_LEVEL_ACTIONS, "factorised": spaces.FACTORISED_ACTIONS},
    explorer=epsilon_greedy,
    shaping=True,
)
#: The high and mixed levels differ only in the state their env observes (Sec. 3.5).
_STEP = Phase(
    env=StepLevelEnv,
    spaces={"greedy": spaces.STEP_ACTIONS},
    explorer=step_explorer,
    shaping=False,
)
PHASES: Mapping[str, Phase] = {"low_level": _LOW, "high_level": _STEP, "mixed_level": _STEP}


def of(cfg: Config) -> Phase:
    """The config's phase."""
    return PHASES[cfg.phase]


def action_space(cfg: Config) -> ActionSpace:
    """The action space of the config's phase and ``agent.value``."""
    return of(cfg).spaces[cfg.agent.value]


def make_env(cfg: Config, mj_model=None, mjx_model=None) -> Env:
    """The env of the config's phase: ``LowLevelEnv``, or ``StepLevelEnv`` (high, mixed)."""
    return of(cfg).env(cfg, mj_model, mjx_model)
