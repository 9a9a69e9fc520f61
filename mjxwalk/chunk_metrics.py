"""What a training chunk reports: sums on the device, a sample of its episodes, means on the host.

Inside the jitted chunk every iteration adds to ``ChunkSums`` (``add``) and offers its finished
episodes to an ``EpisodeSample`` (``sample_episodes``); the chunk returns both, and the host loop
turns them into one ``metrics.jsonl`` line (``summarise``) and ``episodes.jsonl`` lines
(``episodes``). Nothing leaves the device inside a chunk.

A new per-chunk sum is one row of ``SUMS`` (its dtype and what an iteration adds) and, for the
host, one line of ``summarise``; a new reward term needs neither (``terms`` holds every name in
the env's ``reward_metrics``, logged as its mean over valid transitions).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


class Iteration(NamedTuple):
    """What one iteration of a chunk hands the sums (batched over envs)."""

    learn: dict  # the iteration's update sums (``Trainer._learn``)
    env: Any  # the env states after the step (``mjxwalk.env.base.TransitionCore``)
    acted: Any  # ``Trainer.act``'s choice (``mjxwalk.policy.Acted``)
    valid: jax.Array  # bool: transitions that entered the memory (finite physics)

    @property
    def finished(self) -> jax.Array:
        return self.env.terminal | self.env.truncated

    @property
    def v(self) -> jax.Array:
        return self.valid.astype(jnp.float32)

    @property
    def fell(self) -> jax.Array:
        return self.finished & self.env.info.fell


def _count(x: jax.Array) -> jax.Array:
    return jnp.sum(x, dtype=jnp.int32)


#: Every per-chunk sum but the reward terms: its dtype, and what one iteration adds to it.
SUMS: dict[str, tuple[Any, Callable[[Iteration], jax.Array]]] = {
    "updates": (jnp.int32, lambda i: i.learn["updates"]),
    "skipped": (jnp.int32, lambda i: i.learn["skipped"]),
    "loss": (jnp.float32, lambda i: i.learn["loss"]),
    "q": (jnp.float32, lambda i: i.learn["q"]),
    "td_abs": (jnp.float32, lambda i: i.learn["td_abs"]),
    "transitions": (jnp.int32, lambda i: _count(i.valid)),  # valid ones
    "invalid": (jnp.int32, lambda i: _count(i.env.invalid)),
    "invalid_action_fields": (
        jnp.int32,
        lambda i: jnp.sum(i.env.metrics.get("invalid_action_fields", jnp.int32(0))),
    ),
    # actions the safeguard judged dangerous (replaced under safe mode)
    "dangerous": (jnp.int32, lambda i: _count(i.acted.attempted)),
    "explored": (jnp.int32, lambda i: _count(i.acted.explored)),
    # transitions whose action came from a demonstration, and their summed (valid) reward
    "shaped": (jnp.int32, lambda i: _count(i.acted.shaped)),
    "shaped_reward": (jnp.float32, lambda i: jnp.sum(i.v * i.acted.shaped * i.env.reward)),
    # shaped steps whose greedy action equals the demonstration's; their agreeing joints
    "demo_match": (jnp.int32, lambda i: _count(i.acted.demo_match)),
    "demo_joint_match": (jnp.float32, lambda i: jnp.sum(i.acted.demo_joint_match)),
    "reward": (jnp.float32, lambda i: jnp.sum(i.v * i.env.reward)),
    "episodes": (jnp.int32, lambda i: _count(i.finished)),
    "episode_return": (jnp.float32, lambda i: jnp.sum(i.finished * i.env.info.total_return)),
    "falls": (jnp.int32, lambda i: _count(i.fell)),
    "fall_actions": (jnp.int32, lambda i: jnp.sum(jnp.where(i.fell, i.env.info.steps, 0))),
    "goals": (jnp.int32, lambda i: _count(i.finished & i.env.info.reached_goal)),
    # every goal reached, also those an episode goes on past (``env.on_goal: next``)
    "goals_reached": (jnp.int32, lambda i: _count(i.valid & i.env.info.reached_goal)),
    # finished episodes that reached the weight-shift milestone
    "weight_shifts": (jnp.int32, lambda i: _count(i.finished & i.env.info.weight_shifted)),
}

#: Per-chunk sums on the device, one field per ``SUMS`` row, and ``terms``: the summed value of
#: each of the env's ``reward_metrics`` over valid transitions. The host divides (``summarise``).
ChunkSums = struct.dataclass(
    type(
        "ChunkSums",
        (),
        {
            "__annotations__": {**dict.fromkeys(SUMS, jax.Array), "terms": dict},
            "__module__": __name__,
        },
    )
)


def empty_sums(metric_names) -> ChunkSums:
    """All sums at zero, with a term for each of ``metric_names``."""
    zeros = {name: dtype(0) for name, (dtype, _) in SUMS.items()}
    return ChunkSums(**zeros, terms={name: jnp.float32(0) for name in metric_names})


def add(sums: ChunkSums, it: Iteration) -> ChunkSums:
    """``sums`` with one iteration added."""
    added = {name: getattr(sums, name) + term(it) for name, (_, term) in SUMS.items()}
    terms = {k: sums.terms[k] + jnp.sum(it.v * it.env.metrics[k]) for k in sums.terms}
    return ChunkSums(**added, terms=terms)


@struct.dataclass
class EpisodeSample:
    """Up to ``episodes_per_chunk`` finished episodes, uniformly sampled by random priority."""

    priority: jax.Array  # (C,) -1 marks an empty slot
    steps: jax.Array
    fell: jax.Array
    reached_goal: jax.Array
    total_return: jax.Array
    distance: jax.Array
    truncated: jax.Array
    dangerous: jax.Array
    weight_shifted: jax.Array


#: The dtype of each ``EpisodeSample`` field but ``priority``; all but ``truncated`` come from the
#: episode's ``EpisodeInfo``.
_SAMPLED = {
    "steps": jnp.int32,
    "fell": bool,
    "reached_goal": bool,
    "total_return": jnp.float32,
    "distance": jnp.float32,
    "truncated": bool,
    "dangerous": jnp.int32,
    "weight_shifted": bool,
}


def empty_sample(capacity: int) -> EpisodeSample:
    """An ``EpisodeSample`` of ``capacity`` empty slots."""
    fields = {name: jnp.zeros(capacity, dtype) for name, dtype in _SAMPLED.items()}
    return EpisodeSample(priority=jnp.full(capacity, -1.0), **fields)


def sample_episodes(sample: EpisodeSample, env, finished: jax.Array, key) -> EpisodeSample:
    """Keeps the ``C`` finished episodes of highest random priority: a uniform sample of all
    the chunk's episodes, without replacement, in fixed memory."""
    priority = jnp.where(finished, jax.random.uniform(key, finished.shape), -1.0)
    offered = {name: getattr(env.info, name) for name in _SAMPLED if name != "truncated"}
    offered = EpisodeSample(priority=priority, truncated=env.truncated, **offered)
    pool = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), sample, offered)
    _, keep = jax.lax.top_k(pool.priority, sample.priority.shape[0])
    return jax.tree.map(lambda x: x[keep], pool)


# --- host side --------------------------------------------------------------------------------


def summarise(out: dict) -> dict:
    """Per-chunk means from a chunk's device sums (``None`` where nothing was counted)."""
    s = jax.tree.map(np.asarray, out["sums"])

    def ratio(num, den):
        return float(num) / float(den) if int(den) > 0 else None

    metrics = {
        "loss": ratio(s.loss, s.updates),
        "q_mean": ratio(s.q, s.updates),
        "td_error_abs": ratio(s.td_abs, s.updates),
        "chunk_updates": int(s.updates),
        "skipped_updates_chunk": int(s.skipped),
        "reward_mean": ratio(s.reward, s.transitions),
        "episodes_chunk": int(s.episodes),
        "episode_return_mean": ratio(s.episode_return, s.episodes),
        "actions_before_fall_mean": ratio(s.fall_actions, s.falls),
        "fall_rate": ratio(s.falls, s.episodes),
        "goal_rate": ratio(s.goals, s.episodes),
        "goals_reached_chunk": int(s.goals_reached),
        "goals_per_episode": ratio(s.goals_reached, s.episodes),
        "explored_fraction": ratio(s.explored, s.transitions + s.invalid),
        "shaped_fraction": ratio(s.shaped, s.transitions + s.invalid),
        "shaped_reward_mean": ratio(s.shaped_reward, s.shaped),
        "demo_agreement": ratio(s.demo_match, s.shaped),
        "demo_joint_agreement": ratio(s.demo_joint_match, s.shaped),
        "weight_shift_rate": ratio(s.weight_shifts, s.episodes),
        "invalid_transitions": int(s.invalid),
        "invalid_action_fields": int(s.invalid_action_fields),
        "dangerous_attempts": int(s.dangerous),
        "action_coverage": float(out["coverage"]),
    }
    for name, value in s.terms.items():
        metrics[name] = ratio(value, s.transitions)
    return metrics


def episodes(out: dict) -> list[dict]:
    """The sampled finished episodes of a chunk, one dict each (episodes.jsonl lines)."""
    e = jax.tree.map(np.asarray, out["sample"])
    rows = []
    for i in np.flatnonzero(e.priority >= 0):
        rows.append(
            {
                "actions": int(e.steps[i]),
                "fell": bool(e.fell[i]),
                "reached_goal": bool(e.reached_goal[i]),
                "truncated": bool(e.truncated[i]),
                "return": float(e.total_return[i]),
                "final_distance": float(e.distance[i]),
                "dangerous_attempts": int(e.dangerous[i]),
                "weight_shifted": bool(e.weight_shifted[i]),
            }
        )
    return rows
