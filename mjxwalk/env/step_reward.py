"""The tiered reward of the high- and mixed-level phases (Sec. 3.4.5, Figure 10), as ``jnp``.

While the robot faces away from the goal (``|angle before the action| > angle_threshold``) the
reward is the decrease in ``|angle|``; once it faces the goal, the decrease in distance. Each tier
is normalised by the largest change one action is meant to make (a turn's ``turn_angle``; a
stepping action's ``step_length / 2`` of pelvis travel) and clipped to [-1, 1]. A fall gets -1, the
bottom of the range; reaching the goal gets +1, the top. The env multiplies the result by
``reward.scale`` (0.25), the same span as the low level's scaled reward. The mixed level uses the
same reward: Sec. 3.5 changes only the state.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def tiered_reward(
    angle_before: jax.Array,
    angle_after: jax.Array,
    distance_before: jax.Array,
    distance_after: jax.Array,
    fell: jax.Array,
    reached: jax.Array,
    *,
    angle_threshold: float,
    max_turn: float,
    max_advance: float,
) -> tuple[jax.Array, jax.Array]:
    """The unscaled reward in [-1, 1], and whether the angle tier applied.

    Args:
        angle_before, angle_after: the signed angle to the goal (rad) before and after the action.
        distance_before, distance_after: the distance to the goal (m).
        fell: bool, the robot fell during the action.
        reached: bool, it reached the goal.
        angle_threshold: rad; above it the angle tier applies.
        max_turn: rad, the angle change that earns 1.
        max_advance: m, the distance change that earns 1.
    """
    turning = jnp.abs(angle_before) > angle_threshold
    turn_gain = (jnp.abs(angle_before) - jnp.abs(angle_after)) / max_turn
    advance = (distance_before - distance_after) / max_advance
    r = jnp.clip(jnp.where(turning, turn_gain, advance), -1.0, 1.0)
    r = jnp.where(reached, 1.0, r)
    return jnp.where(fell, -1.0, r).astype(jnp.float32), turning
