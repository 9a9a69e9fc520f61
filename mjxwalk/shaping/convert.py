"""Joint targets -> low-level actions: the per-joint keep / +step / -step that best tracks them.

The shaping demonstrations (Sec. 3.6.4) are step-generator trajectories turned into the actions
of the low-level space (Sec. 3.6.1). At every command period the low-level env can move each
walking joint's servo target by one step (``step_fraction`` of its range) up or down from a base,
or keep it. ``convert`` chooses, interval by interval and joint by joint, the option whose new
servo target lands nearest to the recorded one. It is a greedy delta modulator: it is exact
where a trajectory moves by whole steps, and otherwise its error is at most half a step per
interval plus whatever the trajectory moves faster than one step per period.

The base is the env's ``command_base`` (``LowLevelEnv.command``):

- ``target``: the previous servo target. The chain of commands is then known in advance, so the
  conversion predicts exactly what the env will command on replay.
- ``measured``: the measured joint angle. On replay the env adds the step to the angle it
  measures then, which the conversion cannot know; it uses the angles measured in the recording
  instead (``bases``), so replay drifts wherever the replayed motion leaves the recorded one.

A kept joint takes the previous target (``keep_target: hold``) or the base (``measured``), as in
the env. Ties go to keep, then to increase.

Everything is pure ``jnp`` over one trajectory; ``vmap`` it over demonstrations.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxwalk import actions


class Conversion(NamedTuple):
    """The actions of one trajectory and what they command (leading axis: interval)."""

    directions: jax.Array  # float32 (K, 15) in {0, +1, -1}
    codes: jax.Array  # uint32 (K,) the same as action codes
    commands: jax.Array  # float32 (K, 15) the servo targets the actions command (predicted)


def convert(
    targets: jax.Array,
    start_command: jax.Array,
    joint_range: jax.Array,
    step_fraction: float | jax.Array,
    bases: jax.Array | None = None,
    keep_measured: bool = False,
) -> Conversion:
    """The action sequence that best tracks ``targets``.

    Args:
        targets: float (K, 15) the walking joints' recorded servo targets at the end of each of
            K command intervals, in ``WALKING_JOINT_NAMES`` order.
        start_command: float (15,) the servo targets before the first interval (the env's start
            ``ctrl``).
        joint_range: float (15, 2) lower and upper limits; commands are clipped to them as the env
            clips them.
        step_fraction: the step as a fraction of each joint's range.
        bases: None for ``command_base: target`` (the base is the previous command); else float
            (K, 15), the angles the env will measure at the start of each interval
            (``command_base: measured``).
        keep_measured: ``keep_target: measured`` (a kept joint takes the base) instead of hold.
            Only meaningful with ``bases``.

    Returns:
        A ``Conversion`` of K actions.
    """
    targets = jnp.asarray(targets, jnp.float32)
    joint_range = jnp.asarray(joint_range, jnp.float32)
    lower, upper = joint_range[:, 0], joint_range[:, 1]
    step = jnp.asarray(step_fraction, jnp.float32) * (upper - lower)
    use_measured = bases is not None
    if bases is None:
        bases = jnp.zeros_like(targets)  # unused: the base is the previous command
    bases = jnp.asarray(bases, jnp.float32)
    # The options in the order ties are broken in: keep, increase, decrease.
    signs = jnp.array([0.0, 1.0, -1.0], jnp.float32)

    def interval(previous, inputs):
        target, measured = inputs
        base = measured if use_measured else previous
        kept = base if (use_measured and keep_measured) else previous
        moved = jnp.clip(base[None] + signs[1:, None] * step[None], lower, upper)
        options = jnp.concatenate([kept[None], moved], axis=0)  # (3, 15)
        choice = jnp.argmin(jnp.abs(options - target[None]), axis=0)  # first minimum wins ties
        command = jnp.take_along_axis(options, choice[None], axis=0)[0]
        return command, (signs[choice], command)

    start = jnp.asarray(start_command, jnp.float32)
    _, (directions, commands) = jax.lax.scan(interval, start, (targets, bases))
    return Conversion(directions, actions.encode(directions), commands)
