"""The evaluation's trials on the device: every trial of a greedy policy in jitted segments.

``make_rollout`` builds the trials as three pure functions (``Rollout``) and ``run_trials`` runs
them to their end in ``PROGRESS_SEGMENTS`` jitted ``lax.while_loop`` segments, with a progress
line after each. A trial is the first episode of its env; what an env does after it is masked
out. ``eval_steps`` turns ``--max-seconds`` into env steps.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk.evaluation import push as push_lib


def eval_steps(max_seconds: float | None, episode_seconds: float, period: float) -> int:
    """Env steps a trial may last: ``--max-seconds`` (default ``episode_seconds``) in whole
    command periods, never past the env's own time limit."""
    seconds = episode_seconds if max_seconds is None else min(max_seconds, episode_seconds)
    return max(1, math.ceil(seconds / period - 1e-9))


#: How many progress lines a long evaluation prints: the loop runs in this many segments.
PROGRESS_SEGMENTS = 10


@dataclasses.dataclass(frozen=True)
class Rollout:
    """The trials as three pure functions, so the host can report progress between segments.

    ``start(key, video_trial) -> carry`` resets the trials; ``advance(params, carry, until) ->
    carry`` steps them until env step ``until`` or until every trial has ended;
    ``result(carry) -> dict`` reads the outcome. Segments end the same as one loop would: each
    env step's key is ``fold_in(act_key, t)``, whatever segment it falls in.
    """

    start: Callable
    advance: Callable
    result: Callable


def make_rollout(
    actor,
    num_trials: int,
    max_steps: int,
    every: int,
    push_newtons: float = 0.0,
    push_gap=push_lib.GAP_SECONDS,
) -> Rollout:
    """The ``Rollout`` of ``num_trials`` trials of at most ``max_steps`` env steps.

    With ``push_newtons`` > 0 every trial is pushed on the pelvis (``evaluation.push``); with 0
    the program has no push in it at all, so it is the same as before pushes existed.
    ``push_gap`` (s) is the range of the gaps between pushes.

    Every trial steps with ``step_traced`` so that the program, and so the table, is the same
    with or without ``--video``; only ``video_trial``'s poses are kept, (max_steps,
    substeps // every, nq), a few MB at the 10-minute limit.

    ``result`` returns a dict of arrays: ``ended``, ``steps``, ``fell``, ``reached_goal``,
    ``truncated``, ``invalid``, ``total_return``, ``distance``, ``dangerous`` (the first
    episode's outcome, (N,)); ``goal`` (N, 2) and ``start_distance`` (N,); ``qpos0`` and
    ``trace`` of the video trial; ``iterations`` (env steps the loop ran); ``first_action``;
    with pushes, ``push_start_step`` and ``push_angle`` (N, K), the schedule.

    Raises:
        ValueError: pushes on an env whose command period is longer than a push.
    """
    env = actor.env
    frames = env.substeps // every
    pushing = push_newtons > 0
    push_len = push_lib.push_steps(env.period) if pushing else 0

    def outcome_of(state):
        return {
            "ended": state.terminal | state.truncated | state.invalid,
            "steps": state.info.steps,
            "fell": state.info.fell,
            "reached_goal": state.info.reached_goal,
            "truncated": state.truncated,
            "invalid": state.invalid,
            "total_return": state.info.total_return,
            "distance": state.info.distance,
            "dangerous": state.info.dangerous,
        }

    def start(key, video_trial):
        reset_key, act_key = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(reset_key, num_trials))
        nq = state.data.qpos.shape[-1]
        return {
            "t": jnp.int32(0),
            "state": state,
            "outcome": outcome_of(state),
            "trace": jnp.zeros((max_steps, frames, nq), state.data.qpos.dtype),
            "first_action": jnp.zeros((num_trials, *actor.space.shape), actor.space.dtype),
            "act_key": act_key,
            "video_trial": video_trial,
            "goal": state.goal,
            "start_distance": state.start_distance,
            "qpos0": state.data.qpos[video_trial],
            "pushes": push_lib.schedule(key, num_trials, max_steps, env.period, push_gap)
            if pushing
            else {},
        }

    def advance(params, carry, until):
        def cond(c):
            return (c["t"] < jnp.minimum(until, max_steps)) & ~jnp.all(c["outcome"]["ended"])

        def body(c):
            t, state = c["t"], c["state"]
            key = jax.random.fold_in(c["act_key"], t)
            acted = actor.act(params, state, key, t, explore_on=False)
            action, attempted = acted.action, acted.attempted
            if pushing:  # set for this step's sub-steps, cleared (zero force) between pushes
                force = push_lib.force_at(c["pushes"], t, push_newtons, push_len)
                state = state.replace(data=push_lib.apply(state.data, force, env.atlas.pelvis_body))
            state, qpos = jax.vmap(lambda s, a, d: env.step_traced(s, a, every, d))(
                state, action, attempted
            )
            # A trial's outcome is frozen at its first end; after it the env plays its next
            # episode (auto-reset), which no row reports.
            frozen = c["outcome"]["ended"]
            outcome = jax.tree.map(
                lambda old, new: jnp.where(frozen, old, new), c["outcome"], outcome_of(state)
            )
            return {
                **c,
                "t": t + 1,
                "state": state,
                "outcome": outcome,
                "trace": c["trace"].at[t].set(qpos[c["video_trial"]]),
                "first_action": jnp.where(t == 0, action, c["first_action"]),
            }

        return jax.lax.while_loop(cond, body, carry)

    def result(carry):
        return {
            **carry["outcome"],
            "goal": carry["goal"],
            "start_distance": carry["start_distance"],
            "qpos0": carry["qpos0"],
            "trace": carry["trace"],
            "iterations": carry["t"],
            "first_action": carry["first_action"],
            **{f"push_{k}": v for k, v in carry["pushes"].items()},
        }

    return Rollout(start=start, advance=advance, result=result)


def run_trials(rollout: Rollout, params, key, video_trial: int, max_steps: int, log=print):
    """Runs the trials to their end in ``PROGRESS_SEGMENTS`` jitted segments, logging the
    compile time and, between segments, how far the trials have got. Returns ``result`` as
    NumPy arrays."""
    began = time.monotonic()
    carry = jax.jit(rollout.start)(key, jnp.int32(video_trial))
    advance = jax.jit(rollout.advance).lower(params, carry, jnp.int32(0)).compile()
    log(f"compiled in {time.monotonic() - began:.1f} s", flush=True)
    began = time.monotonic()
    segment = max(1, math.ceil(max_steps / PROGRESS_SEGMENTS))
    while True:
        until = min(int(carry["t"]) + segment, max_steps)
        carry = advance(params, carry, jnp.int32(until))
        done, ended = int(carry["t"]), np.asarray(carry["outcome"]["ended"])
        if done >= max_steps or ended.all():
            break
        log(
            f"  {done}/{max_steps} actions: {int(ended.sum())}/{ended.size} trials ended"
            f" ({time.monotonic() - began:.0f} s)",
            flush=True,
        )
    return jax.tree.map(np.asarray, rollout.result(carry))
