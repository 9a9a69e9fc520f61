"""The Reward Generator of the low-level phase (Sec. 3.6.6, Eq. 10-16), one jnp function a term.

Each term is clipped to its own range, so that the best possible total is
``RewardConfig.max_total`` (150 with the paper's weights) and a fall, which replaces the total,
gets its negative. ``scaled_total`` maps the total onto [-scale, +scale] (+-0.25 in the paper), so
that the extremes land exactly on the bounds. ``scaled`` is the one place any phase's reward is
scaled for the learner.

Two deviations from the printed equations, both because the printed forms cannot be meant:

- Eq. 12 is applied to |theta| with theta in (-pi, pi]: the printed ``(2 pi - angle) / 2 pi`` only
  stays in range for a non-negative angle of at most 2 pi, and an angle of -pi and +pi are the
  same heading. The term therefore spans [angle / 2, angle] = [7.5, 15].
- Eq. 5's L1 term sums |w| (``mjxwalk.agent.loss``), where the printed form sums w.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxwalk.config import RewardConfig
from mjxwalk.env import geometry

#: The term names, in logging order (``reward/<name>``): those of the config's term maxima, with
#: the time term's ``time_start`` named ``time``.
TERMS = tuple(name.removesuffix("_start") for name in RewardConfig.TERM_MAXIMA)


def term_names(cfg: RewardConfig) -> tuple[str, ...]:
    """The terms a config uses, in logging order: ``TERMS``, then ``progress`` when its weight is
    positive (beyond the paper)."""
    return tuple(name.removesuffix("_start") for name in cfg.term_maxima)


def time_reward(time_s: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 10: ``60 - 0.1 t``, t in seconds of episode time; in [0, 60]."""
    return jnp.clip(cfg.time_start - cfg.time_rate * time_s, 0.0, cfg.time_start)


def distance_reward(start_distance: jax.Array, distance: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 11: ``15 (d0 - d) / d0``; in [-15, 15], since the robot can end farther than it began."""
    progress = (start_distance - distance) / jnp.maximum(start_distance, 1e-6)
    return jnp.clip(cfg.distance * progress, -cfg.distance, cfg.distance)


def angle_reward(angle: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 12 on |theta|, theta in (-pi, pi]: ``15 (2 pi - |theta|) / 2 pi``; in [7.5, 15]."""
    value = cfg.angle * (2 * jnp.pi - jnp.abs(angle)) / (2 * jnp.pi)
    return jnp.clip(value, cfg.angle / 2, cfg.angle)


def progress_reward(
    previous_distance: jax.Array,
    distance: jax.Array,
    period: float,
    cfg: RewardConfig,
    angle: jax.Array | None = None,
) -> jax.Array:
    """Beyond the paper: the speed towards the goal over the last control step, as a share of
    ``progress_speed``, times ``progress``; in [-progress, progress].

    Eq. 11 pays where the robot stands, which changes by a few millimetres a step at 50 Hz; this
    pays each step's approach, so a step towards the goal is worth more than standing still.
    With ``progress_facing`` an approach is paid times ``max(cos(angle), 0)``, ``angle`` being
    the goal's bearing from the pelvis heading (Eq. 12's theta): walking at the goal pays in
    full, backing or sidestepping towards it nothing. A step away costs in full either way.
    """
    speed = (previous_distance - distance) / period
    paid = jnp.clip(cfg.progress * speed / cfg.progress_speed, -cfg.progress, cfg.progress)
    if not cfg.progress_facing:
        return paid
    if angle is None:
        raise ValueError("progress_facing needs the goal's bearing (angle)")
    return jnp.where(paid > 0, paid * jnp.maximum(jnp.cos(angle), 0.0), paid)


def direction_switches(directions: jax.Array, previous: jax.Array) -> jax.Array:
    """N of Eq. 13: joints commanded to increase after a decrease or the other way round.

    A keep in between breaks the chain, since ``previous`` is the action just before this one.
    """
    return jnp.sum(directions * previous < 0, dtype=jnp.int32)


def gradual_reward(directions: jax.Array, previous: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 13: ``15 - N``; in [0, 15]."""
    switches = direction_switches(directions, previous).astype(jnp.float32)
    return jnp.clip(cfg.gradual - switches, 0.0, cfg.gradual)


def stability_reward(
    com_xy: jax.Array, support_xy: jax.Array, support_mask: jax.Array, cfg: RewardConfig
) -> jax.Array:
    """Eq. 14: 15 when the centre of mass's ground projection is inside the support polygon
    (W. R. Franklin's PNPoly), else 0. With fewer than three contacting corners there is no
    polygon, so the robot is not statically stable."""
    inside = geometry.pnpoly(com_xy, support_xy, support_mask)
    # float32, not a weak type: the env state that carries it must keep one type from reset to
    # step, or every jitted chunk compiles a second time for the state its first call returns
    return jnp.where(inside, jnp.float32(cfg.stability), jnp.float32(0.0))


def threshold_excess(
    value: jax.Array, lower: jax.Array, upper: jax.Array, size: jax.Array
) -> jax.Array:
    """The summand of Eq. 15 and 16: how far each value lies outside [lower, upper], in units of
    ``size``; summed over the joints."""
    below = jnp.maximum(lower - value, 0.0)
    above = jnp.maximum(value - upper, 0.0)
    return jnp.sum((below + above) / size)


def angle_thresholds(joint_range: jax.Array, margin: float):
    """Eq. 15's thresholds: ``margin`` of each range in from either limit, and that width as the
    threshold size, so a joint at its limit adds exactly 1."""
    size = margin * (joint_range[:, 1] - joint_range[:, 0])
    return joint_range[:, 0] + size, joint_range[:, 1] - size, size


def torque_thresholds(effort_limit: jax.Array, margin: float):
    """Eq. 16's thresholds: +-(1 - margin) of the effort limit, with ``margin`` of it as the size,
    so a servo at its effort limit adds exactly 1."""
    size = margin * effort_limit
    return -(effort_limit - size), effort_limit - size, size


def joint_angle_reward(angles: jax.Array, joint_range: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 15 over the walking joints: ``15 - sum of normalised excess``; in [0, 15]."""
    lower, upper, size = angle_thresholds(joint_range, cfg.angle_margin)
    excess = threshold_excess(angles, lower, upper, size)
    return jnp.clip(cfg.joint_angle - excess, 0.0, cfg.joint_angle)


def joint_torque_reward(
    torques: jax.Array, effort_limit: jax.Array, cfg: RewardConfig
) -> jax.Array:
    """Eq. 16 over the walking joints: ``15 - sum of normalised excess``; in [0, 15]."""
    lower, upper, size = torque_thresholds(effort_limit, cfg.torque_margin)
    excess = threshold_excess(torques, lower, upper, size)
    return jnp.clip(cfg.joint_torque - excess, 0.0, cfg.joint_torque)


def reward_terms(
    *,
    time_s: jax.Array,
    start_distance: jax.Array,
    distance: jax.Array,
    angle: jax.Array,
    directions: jax.Array,
    previous_directions: jax.Array,
    com_xy: jax.Array,
    support_xy: jax.Array,
    support_mask: jax.Array,
    walking_angles: jax.Array,
    walking_range: jax.Array,
    walking_torques: jax.Array,
    walking_effort: jax.Array,
    cfg: RewardConfig,
    previous_distance: jax.Array | None = None,
    period: float | None = None,
) -> dict[str, jax.Array]:
    """Every term of the low-level reward, unscaled, keyed by ``term_names(cfg)``.

    ``previous_distance`` (m to the goal before the step) and ``period`` (s) feed the progress
    term, which is there only when ``cfg.progress`` is positive."""
    terms = {
        "time": time_reward(time_s, cfg),
        "distance": distance_reward(start_distance, distance, cfg),
        "angle": angle_reward(angle, cfg),
        "gradual": gradual_reward(directions, previous_directions, cfg),
        "stability": stability_reward(com_xy, support_xy, support_mask, cfg),
        "joint_angle": joint_angle_reward(walking_angles, walking_range, cfg),
        "joint_torque": joint_torque_reward(walking_torques, walking_effort, cfg),
    }
    if cfg.progress > 0:
        if previous_distance is None or period is None:
            raise ValueError("the progress term needs previous_distance and period")
        terms["progress"] = progress_reward(previous_distance, distance, period, cfg, angle)
    return terms


def total(terms: dict[str, jax.Array], fallen: jax.Array, cfg: RewardConfig) -> jax.Array:
    """The sum of the terms, or ``-max_total`` after a fall (Sec. 3.6.6)."""
    summed = sum(terms[name] for name in term_names(cfg))
    return jnp.where(fallen, -cfg.max_total, summed)


def scaled(unscaled: jax.Array, scale: float, span: float) -> jax.Array:
    """The reward the learner sees: ``unscaled`` in [-span, span] mapped onto [-scale, scale]
    (``atlas_env.EnvPlan``'s ``reward_scale`` and ``reward_span``)."""
    # Multiplying before dividing keeps the extremes exact: 150 * 0.25 / 150 is 0.25 in float32.
    return unscaled * scale / span


def scaled_total(terms: dict[str, jax.Array], fallen: jax.Array, cfg: RewardConfig) -> jax.Array:
    """The low level's reward as the learner sees it: ``total * scale / max_total``, in
    [-scale, +scale]."""
    return scaled(total(terms, fallen, cfg), cfg.scale, cfg.max_total)
