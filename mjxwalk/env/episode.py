"""How an episode ends and restarts, shared by every env (low, high and mixed levels).

``outcome`` decides the step's flags from its physics and features: non-finite physics is
``invalid`` (the env alone is reset, the transition stays out of replay), a fall or the goal is
``terminal`` (no bootstrap), the time limit is ``truncated`` (bootstrap from ``final_obs``).
``auto_reset`` starts a finished env's next episode in place, keeping what the learner needs of
the transition that ended it, so a vmapped batch never waits. ``weight_shifted`` is the low
level's milestone (Sec. 4.4): the centre of mass over one foot while the other is off the floor.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxwalk.env import geometry

#: The fields of a finished step that survive its auto-reset: what the transition reached.
KEEP_FROM_STEP = ("final_obs", "reward", "terminal", "truncated", "invalid", "info", "metrics")


class Outcome(NamedTuple):
    finite: jax.Array  # bool: qpos, qvel and the observation are all finite
    fell: jax.Array
    reached: jax.Array
    terminal: jax.Array
    truncated: jax.Array
    invalid: jax.Array
    done: jax.Array


def outcome(
    data,
    obs,
    features,
    goal_radius: float,
    steps,
    max_steps: int,
    goal_terminal: bool = True,
    goal_ends: bool = True,
) -> Outcome:
    """The end flags of a step that reached ``data`` / ``obs`` (with ``observe.Features``
    ``features``) after ``steps`` actions of at most ``max_steps``. With ``goal_terminal``
    false, reaching the goal ends the episode as ``truncated`` (the learner bootstraps) rather
    than ``terminal``; with ``goal_ends`` false (``env.on_goal: next``) it ends nothing, and the
    env draws the next goal. ``reached`` says so in every case."""
    fallen, goal_distance = features.fallen, features.goal_distance
    finite = (
        jnp.all(jnp.isfinite(data.qpos))
        & jnp.all(jnp.isfinite(data.qvel))
        & jnp.all(jnp.isfinite(obs))
    )
    fell = fallen & finite
    reached = (goal_distance <= goal_radius) & finite & ~fell
    ends_here = reached if goal_ends else jnp.bool_(False)
    terminal = fell | ends_here if goal_terminal else fell
    truncated = ((steps >= max_steps) | ends_here) & ~terminal & finite
    invalid = ~finite
    return Outcome(
        finite, fell, reached, terminal, truncated, invalid, terminal | truncated | invalid
    )


def auto_reset(stepped, fresh, done):
    """``fresh`` (the next episode's first state) where ``done``, else ``stepped``; either way
    with ``stepped``'s ``KEEP_FROM_STEP`` fields. Both branches are computed: under vmap there is
    no skipping, and a reset costs one ``mjx.forward`` against a step's many ``mjx.step``s."""
    merged = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, stepped)
    return merged.replace(**{name: getattr(stepped, name) for name in KEEP_FROM_STEP})


def weight_shifted(features) -> jax.Array:
    """Whether the robot stands on one foot with its centre of mass over it: the paper's best
    low-level result, "Atlas learned to shift its weight onto one leg" (Sec. 4.4).

    One foot is in contact (``foot_contact``) and the other is not, and the ground projection of
    the centre of mass lies inside the support polygon, which is then that foot's sole.
    """
    contact = features.foot_contact
    one_foot = contact[0] != contact[1]
    over = geometry.pnpoly(features.com[:2], features.support_xy, features.support_mask)
    return one_foot & over
