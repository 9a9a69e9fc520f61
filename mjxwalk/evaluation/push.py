"""``mjxwalk.evaluate --push N``: shoves on the pelvis during the trials, and what they did.

Every trial is pushed by a horizontal force of ``N`` newtons for ``PUSH_SECONDS``, in a
uniformly random direction, once in every gap of ``GAP_SECONDS`` (each gap's length uniform in
that range: the first push comes 4-6 s after the start, the next 4-6 s after that, ...). The
force goes into ``xfrc_applied`` of the pelvis (MuJoCo applies it at the body's centre of mass),
so it acts on every physics sub-step of the env steps it covers and is cleared after them.

The schedule is drawn on the device from its own key, folded from the evaluation's seed apart
from the start poses, goals and joint orders, so the trials with and without ``--push`` start
alike. A push lasts whole env steps (``push_steps``): the env's command period must be at most
``PUSH_SECONDS``, which the 50 Hz low level is (5 steps of 20 ms) and the 2 Hz paper low level
and the step levels are not.

``count`` reads, on the host, how many pushes each trial was given (those that began while it
still ran) and whether it fell within ``FALL_WINDOW_SECONDS`` of a push's start.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

PUSH_SECONDS = 0.1
GAP_SECONDS = (4.0, 6.0)
FALL_WINDOW_SECONDS = 2.0
#: folded into the evaluation's key for the schedule, so the trials' own keys are untouched
KEY_SALT = 0x9054


def push_steps(period: float) -> int:
    """Env steps one push lasts: ``PUSH_SECONDS`` in whole command periods.

    Raises:
        ValueError: ``period`` is longer than a push.
    """
    if period > PUSH_SECONDS + 1e-9:
        raise ValueError(
            f"a push lasts {PUSH_SECONDS:g} s, shorter than this env's {period:g} s command"
            " period: pushes need an env that decides at least every 0.1 s (the 50 Hz low level)"
        )
    return max(1, round(PUSH_SECONDS / period))


def pushes_per_trial(max_steps: int, period: float, gap=GAP_SECONDS) -> int:
    """How many pushes a trial of ``max_steps`` env steps can hold at the shortest gap."""
    return max(1, math.ceil(max_steps * period / gap[0]))


def schedule(
    key: jax.Array, num_trials: int, max_steps: int, period: float, gap=GAP_SECONDS
) -> dict:
    """Each trial's pushes: ``start_step`` (N, K) int32, the env step at which push k begins,
    and ``angle`` (N, K) float32, its direction in the world's x-y plane (radians from +x).
    ``gap`` (s): the range of each gap's length (tests shorten it)."""
    gap_key, angle_key = jax.random.split(jax.random.fold_in(key, KEY_SALT))
    k = pushes_per_trial(max_steps, period, gap)
    gaps = jax.random.uniform(gap_key, (num_trials, k), minval=gap[0], maxval=gap[1])
    start_step = jnp.round(jnp.cumsum(gaps, axis=1) / period).astype(jnp.int32)
    angle = jax.random.uniform(angle_key, (num_trials, k), minval=0.0, maxval=2 * jnp.pi)
    return {"start_step": start_step, "angle": angle}


def force_at(pushes: dict, t: jax.Array, newtons: float, steps: int) -> jax.Array:
    """The horizontal force (N, 2) on each trial's pelvis during env step ``t``: ``newtons``
    along the angle of the push that covers ``t``, zero between pushes. Gaps of at least 4 s
    keep pushes apart, so at most one covers a step."""
    start = pushes["start_step"]
    active = (start <= t) & (t < start + steps)
    direction = jnp.stack([jnp.cos(pushes["angle"]), jnp.sin(pushes["angle"])], axis=-1)
    return newtons * jnp.sum(jnp.where(active[..., None], direction, 0.0), axis=1)


def apply(data, force_xy: jax.Array, body: int):
    """Batched ``data`` with ``xfrc_applied`` of ``body`` set to the force (N, 2), no torque
    and no vertical part; every other body's stays as it was (zero: nothing else pushes)."""
    xfrc = data.xfrc_applied.at[:, body, :].set(0.0)
    xfrc = xfrc.at[:, body, :2].set(force_xy.astype(xfrc.dtype))
    return data.replace(xfrc_applied=xfrc)


def count(start_step: np.ndarray, actions: int, fell: bool, period: float) -> dict:
    """One trial's pushes (host side): ``pushes``, those that began before the trial ended
    (after ``actions`` env steps), and ``push_times_s``, when each began; ``fell_after_push``,
    whether it fell at most ``FALL_WINDOW_SECONDS`` after the start of one of them."""
    given = [int(s) for s in start_step if int(s) < actions]
    fall_s = actions * period
    after = fell and any(0.0 <= fall_s - s * period <= FALL_WINDOW_SECONDS + 1e-9 for s in given)
    return {
        "pushes": len(given),
        "push_times_s": [round(s * period, 6) for s in given],
        "fell_after_push": bool(after),
    }
