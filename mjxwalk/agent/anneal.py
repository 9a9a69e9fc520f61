"""The simulated-annealing explorer of the high- and mixed-level phases (Sec. 3.4.3, Eq. 8-9).

The annealing starts from the action the network chose. Each iteration draws a random
alternative, predicts the state each of the two would lead to with the displacement model
(``mjxwalk.macro.predict``), and compares their energies (Eq. 8):

    E = d / d0 + 2 |theta| / pi     if the action is not dangerous,  3 otherwise,

with ``d`` the predicted distance to the goal, ``d0`` the episode's starting distance and
``theta`` the predicted angle to the goal. The alternative replaces the current choice with the
probability of Eq. 9: 1 if its energy is lower, else ``exp(-(E_new - E_old) / T)``. Many
iterations at a low temperature walk straight to the goal; few, or a hot temperature, explore.
The temperature falls linearly from ``start`` to ``end`` over ``decay_updates`` updates.

Everything is pure and unbatched; vmap it over envs.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from mjxwalk import macro

MAX_ENERGY = 3.0  # Eq. 8's value for a dangerous action: above any safe energy (at most 1 + 2)


def energy(
    distance: jax.Array, angle: jax.Array, start_distance: jax.Array, is_dangerous: jax.Array
) -> jax.Array:
    """Eq. 8: ``d / d0 + 2 |theta| / pi``, or 3 for a dangerous action."""
    safe = distance / jnp.maximum(start_distance, 1e-6) + 2.0 * jnp.abs(angle) / jnp.pi
    return jnp.where(is_dangerous, MAX_ENERGY, safe).astype(jnp.float32)


def acceptance(new_energy: jax.Array, old_energy: jax.Array, temperature: jax.Array) -> jax.Array:
    """Eq. 9: 1 where the energy falls, else ``exp(-(E_new - E_old) / T)``."""
    rise = new_energy - old_energy
    return jnp.where(rise < 0, 1.0, jnp.exp(-rise / jnp.maximum(temperature, 1e-12)))


def temperature(updates: jax.Array, start: float, end: float, decay_updates: int) -> jax.Array:
    """Linear cooling from ``start`` at update 0 to ``end`` at ``decay_updates``, then flat."""
    frac = jnp.clip(jnp.asarray(updates, jnp.float32) / max(decay_updates, 1), 0.0, 1.0)
    return jnp.float32(start) + frac * jnp.float32(end - start)


def anneal(
    key: jax.Array,
    start_action: jax.Array,
    distance: jax.Array,
    angle: jax.Array,
    start_distance: jax.Array,
    last_action: jax.Array,
    temp: jax.Array,
    iterations: int,
    step_length: float,
    turn_angle: float,
) -> jax.Array:
    """The action ``iterations`` annealing steps lead to from ``start_action`` (int32 ())."""

    def action_energy(action):
        d, theta = macro.predict(distance, angle, action, step_length, turn_angle)
        return energy(d, theta, start_distance, macro.dangerous(last_action, action))

    def step(carry, k):
        current, current_energy = carry
        pick_key, coin_key = jax.random.split(k)
        candidate = jax.random.randint(pick_key, (), 0, macro.NUM_ACTIONS, jnp.int32)
        candidate_energy = action_energy(candidate)
        take = jax.random.uniform(coin_key) < acceptance(candidate_energy, current_energy, temp)
        return (
            jnp.where(take, candidate, current),
            jnp.where(take, candidate_energy, current_energy),
        ), None

    start_action = jnp.asarray(start_action, jnp.int32)
    carry = (start_action, action_energy(start_action))
    (action, _), _ = jax.lax.scan(step, carry, jax.random.split(key, iterations))
    return action


def make_annealing(
    iterations: int,
    temperature_start: float,
    temperature_end: float,
    decay_updates: int,
    step_length: float,
    turn_angle: float,
):
    """An ``Explorer`` (``mjxwalk.agent.explore``) that anneals from the greedy action.

    It reads the goal's distance and angle, the episode's starting distance and the last action
    from the env state (``mjxwalk.env.step_level.StepEnvState``).

    Returns:
        ``explore(key, greedy_action, step, env_state) -> (action, explored)``; ``explored`` is
        True where the annealing moved away from the greedy action.
    """
    if iterations < 1:
        raise ValueError(f"annealing needs at least 1 iteration, got {iterations}")

    def explore(
        key: jax.Array, greedy_action: jax.Array, step: jax.Array, env_state: Any = None
    ) -> tuple[jax.Array, jax.Array]:
        s = env_state
        action = anneal(
            key,
            greedy_action,
            s.goal_distance,
            s.goal_angle,
            s.start_distance,
            s.history[0],
            temperature(step, temperature_start, temperature_end, decay_updates),
            iterations,
            step_length,
            turn_angle,
        )
        return action.astype(greedy_action.dtype), action != greedy_action

    return explore
