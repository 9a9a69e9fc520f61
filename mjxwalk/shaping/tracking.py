"""How well converted actions track a recording: replay them open loop in the low-level env.

``replay`` starts each demonstration's episode from its own key (so from the very state the
recording started from), steps the env with the converted action codes one command period at a
time, and returns the walking joints' angles after each step and whether, and when, the robot
fell. ``summary`` turns that into the numbers the shaping issue asks for: the mean absolute
walking-joint error against the recording (over the intervals before any fall) and the fraction
of demonstrations that stayed up.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk.env.low_level import LowLevelEnv


class Replay(NamedTuple):
    angles: jax.Array  # float32 (D, K, 15) walking joint angles after each step
    up: jax.Array  # bool (D, K) still standing after each step (False from the fall on)
    commands: jax.Array  # float32 (D, K, 15) the walking servo targets the env commanded
    pelvis: jax.Array  # float32 (D, K, 3) the pelvis position after each step


def replay(low: LowLevelEnv, keys: jax.Array, codes: jax.Array) -> Replay:
    """Steps ``codes`` (uint32 (D, K)) from ``reset(keys[d])``; pure (jit it outside)."""
    t = low.tables

    def one(key, demo):
        def step(carry, code):
            state, up = carry
            state = low.step(state, code)
            up = still_up(up, state)
            out = (
                state.data.qpos[t.walking_qpos_adr],
                up,
                state.data.ctrl[t.walking_actuators],
                state.data.xpos[low.atlas.pelvis_body],
            )
            return (state, up), out

        _, out = jax.lax.scan(step, (low.reset(key), jnp.bool_(True)), demo)
        return Replay(*out)

    return jax.vmap(one)(keys, codes)


def still_up(up: jax.Array, state) -> jax.Array:
    """``up`` after a step that reached ``state``: a fall (or non-finite physics) ends the episode
    and the env auto-resets, so nothing after it belongs to the walk."""
    return up & ~(state.terminal & state.info.fell) & ~state.invalid


def make_replayer(low: LowLevelEnv):
    """``replay`` jitted for ``low``: ``(keys, codes) -> Replay``."""
    return jax.jit(lambda keys, codes: replay(low, keys, codes))


def summary(
    result: Replay, recorded_angles: jax.Array, commands=None, targets=None, valid=None
) -> dict:
    """The tracking numbers of a replay against the recorded angles (D, K, 15).

    Returns a dict of Python numbers:

    - ``joint_error_rad``: mean absolute walking-joint angle error over every interval at which
      the replay was still up (NaN if none);
    - ``joint_error_max_rad``: the largest such error of any joint;
    - ``stayed_up``: the fraction of demonstrations that never fell;
    - ``intervals_up``: the mean fraction of intervals completed before a fall;
    - with ``commands`` and ``targets`` (the commands the actions give and the targets they
      track), ``command_error_rad``: their mean absolute difference, the quantisation error, over
      the intervals ``valid`` (bool (D, K)) marks, or all of them.
    """
    up = np.asarray(result.up)
    error = np.abs(np.asarray(result.angles) - np.asarray(recorded_angles))
    mask = np.broadcast_to(up[..., None], error.shape)
    out = {
        "joint_error_rad": float(error[mask].mean()) if mask.any() else float("nan"),
        "joint_error_max_rad": float(error[mask].max()) if mask.any() else float("nan"),
        "stayed_up": float(up[:, -1].mean()),
        "intervals_up": float(up.mean()),
    }
    if commands is not None and targets is not None:
        quantisation = np.abs(np.asarray(commands) - np.asarray(targets))
        if valid is not None:
            quantisation = quantisation[
                np.broadcast_to(np.asarray(valid)[..., None], quantisation.shape)
            ]
        out["command_error_rad"] = float(quantisation.mean()) if quantisation.size else float("nan")
    return out
