"""Recording the step generator walking toward a goal in the low-level env's world.

Each demonstration starts exactly as a low-level episode does (``LowLevelEnv.start`` with the
demonstration's key: the jittered ``stand`` pose and a goal), then runs high-level actions of the
step generator (``stepgen.rollout_action``) chosen by ``toward_goal``: turn while the goal is
more than ``angle_threshold`` off the heading, else walk, alternating the legs so that no leg
steps twice in a row (the safeguard's rule, ``macro.dangerous``).

The generator commands all 30 servos at the physics rate. The recording keeps, for every physics
step, the 15 walking joints' servo targets and measured angles; ``at_command_rate`` samples them
at any command period, so one recording serves every ``control_hz``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxwalk import macro
from mjxwalk.env import stepgen
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.env.step_level import gait_params, generator_bodies


class Recording(NamedTuple):
    """Demonstrations at the physics rate (leading axes: demonstration, then time)."""

    keys: jax.Array  # uint32 (D, 2) the PRNG key data each started from (LowLevelEnv.start)
    goals: jax.Array  # float32 (D, 2)
    high_actions: jax.Array  # int32 (D, A) the step generator's actions, in order
    start_command: jax.Array  # float32 (D, 15) walking servo targets at the start
    start_angles: jax.Array  # float32 (D, 15) walking joint angles at the start
    commands: jax.Array  # float32 (D, N, 15) the generator's walking servo targets per step
    angles: jax.Array  # float32 (D, N, 15) the walking joint angles after each physics step
    fell: jax.Array  # bool (D,) whether the generator itself fell during the recording


class Sampled(NamedTuple):
    """A recording at one command period (K intervals)."""

    targets: jax.Array  # float32 (D, K, 15) servo targets at each interval's end
    bases: jax.Array  # float32 (D, K, 15) angles at each interval's start
    angles: jax.Array  # float32 (D, K, 15) angles at each interval's end


def toward_goal(last_action: jax.Array, goal_angle: jax.Array, angle_threshold: float):
    """The next step-generator action of a walk toward the goal.

    A step that leaves one foot ahead (0, 1) is always followed by the one that brings the other
    foot beside it (3, 2). With the feet together, the robot turns toward the goal (4 left,
    5 right: ``goal_angle`` is positive to the left) while it is more than ``angle_threshold``
    off, and otherwise steps forward with the leg that did not move last.
    """
    last = jnp.asarray(last_action, jnp.int32)
    turn = jnp.where(goal_angle > 0, 4, 5)
    # after 3 (right came forward) or a turn or nothing, lead with the left; after 2, the right
    lead = jnp.where(last == 2, 1, 0)
    together = jnp.where(jnp.abs(goal_angle) > angle_threshold, turn, lead)
    return jnp.where(last == 0, 3, jnp.where(last == 1, 2, together)).astype(jnp.int32)


def record(
    low: LowLevelEnv, keys: jax.Array, num_actions: int, goals: jax.Array | None = None
) -> Recording:
    """Runs ``num_actions`` step-generator actions toward the goal from each key's start.

    Pure and unjitted: jit it with ``low`` and ``num_actions`` closed over (``make_recorder``).

    Args:
        low: the env whose start, model and fall thresholds the demonstrations use.
        keys: (D,) PRNG keys, one per demonstration, as ``LowLevelEnv.reset`` takes them.
        num_actions: high-level actions per demonstration (each ``stepgen.action_steps`` physics
            steps long).
        goals: float (D, 2) goals to walk toward instead of the episodes' own (a replay from the
            key then sees another goal, which changes its reward, not its physics).
    """
    cfg = low.config
    gait, gains = gait_params(cfg), stepgen.BalanceGains()
    a, t = low.atlas, low.tables
    bodies = generator_bodies(a)
    n_steps = stepgen.action_steps(gait, low.dt)
    threshold = math.radians(cfg.steps.angle_threshold_deg)
    cos_fall = math.cos(math.radians(cfg.env.fall_tilt_deg))

    def one(key, goal_override):
        _, data, goal, _ = low.start(key)
        if goal_override is not None:
            goal = goal_override

        def action(carry, _):
            data, last = carry
            chosen = toward_goal(last, low.measure(data, goal).goal_angle, threshold)
            data, trace = stepgen.rollout_action(
                low.mjx_model, gait, gains, bodies, data, chosen, n_steps
            )
            fell = jnp.any(trace.pelvis_pos[:, 2] < cfg.env.fall_pelvis_z) | jnp.any(
                trace.torso_up_z < cos_fall
            )
            out = (
                chosen,
                trace.ctrl[:, t.walking_actuators],
                trace.qpos[:, t.walking_qpos_adr],
                fell,
            )
            return (data, chosen), out

        start = (data, jnp.int32(macro.NO_ACTION))
        _, (chosen, commands, angles, fell) = jax.lax.scan(action, start, None, length=num_actions)
        return Recording(
            keys=key,
            goals=goal,
            high_actions=chosen,
            start_command=data.ctrl[t.walking_actuators],
            start_angles=data.qpos[t.walking_qpos_adr],
            commands=commands.reshape(-1, commands.shape[-1]),
            angles=angles.reshape(-1, angles.shape[-1]),
            fell=jnp.any(fell),
        )

    return jax.vmap(one)(keys, goals)


def make_recorder(low: LowLevelEnv, num_actions: int):
    """``record`` jitted for ``low`` and ``num_actions``: ``(keys, goals=None) -> Recording``."""
    return jax.jit(lambda keys, goals=None: record(low, keys, num_actions, goals))


def at_command_rate(recording: Recording, substeps: int) -> Sampled:
    """The recording sampled every ``substeps`` physics steps (one command period).

    Interval k runs from physics step ``k * substeps`` to ``(k + 1) * substeps``; its target is
    the generator's servo target at its last physics step, and the angles are those measured at
    its start and end. A trailing part-interval is dropped.
    """
    n = recording.commands.shape[1]
    k = n // substeps
    if k < 1:
        raise ValueError(f"a recording of {n} physics steps has no interval of {substeps}")
    ends = jnp.arange(1, k + 1) * substeps - 1
    angles = recording.angles[:, ends]
    bases = jnp.concatenate([recording.start_angles[:, None], angles[:, :-1]], axis=1)
    return Sampled(targets=recording.commands[:, ends], bases=bases, angles=angles)
