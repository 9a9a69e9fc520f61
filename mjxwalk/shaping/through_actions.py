"""The step generator driving the low-level env through its own actions, closed loop.

``record`` (``mjxwalk.shaping.record``) runs the generator at the physics rate and converts its
targets afterwards; replayed open loop, those actions fall at the first single support, because
the generator balances on one foot only through its feedback. This module asks the other
question: can the low-level action space walk at all at a given command rate and step? At every
command period the generator measures the env's state, computes its servo targets with all of
its feedback (``stepgen.closed_loop_targets``, run at the command period instead of 5 ms), and
the per-joint keep / +step / -step nearest to each target (``convert``) is the action the env
steps with. The actions are those the env really executed, so they are a demonstration that
stays up wherever this run did.

Each footstep is given ``ceil(duration / period)`` command periods, so that every footstep starts
on a command boundary (its feedback re-bases the plan on the measured feet at its first control
step); actions 0-3 then hold their end pose for as long again, and the turns take two footsteps,
as ``stepgen.rollout_action`` does.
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
from mjxwalk.shaping import convert, tracking
from mjxwalk.shaping.record import toward_goal


class Driven(NamedTuple):
    """One closed-loop run per demonstration (leading axes: demonstration, command period)."""

    codes: jax.Array  # uint32 (D, K) the actions the env executed
    targets: jax.Array  # float32 (D, K, 15) the generator's walking targets they tracked
    commands: jax.Array  # float32 (D, K, 15) the servo targets the env commanded
    angles: jax.Array  # float32 (D, K, 15) walking joint angles after each period
    up: jax.Array  # bool (D, K) still standing after each period
    high_actions: jax.Array  # int32 (D, A)
    goals: jax.Array  # float32 (D, 2)


def footstep_periods(low: LowLevelEnv) -> int:
    """Command periods per footstep: the gait's duration, rounded up to whole periods."""
    return math.ceil(gait_params(low.config).duration / low.period - 1e-9)


def drive(low: LowLevelEnv, keys: jax.Array, num_actions: int, goals=None) -> Driven:
    """Walks toward the goal (``toward_goal``) for ``num_actions`` actions from each key's
    ``reset``; pure (jit it outside). ``goals`` (D, 2) replaces the episodes' own goals for the
    generator's choice of actions."""
    cfg, t, a = low.config, low.tables, low.atlas
    gait, gains = gait_params(cfg), stepgen.BalanceGains()
    bodies = generator_bodies(a)
    period, n_first = low.period, footstep_periods(low)
    joint_range = jnp.asarray(t.walking_range)
    measured_base = cfg.env.command_base == "measured"
    keep_measured = cfg.env.keep_target == "measured"
    threshold = math.radians(cfg.steps.angle_threshold_deg)
    body_mass = low.mjx_model.body_mass

    def one(key, goal_override):
        state = low.reset(key)
        goal = state.goal if goal_override is None else goal_override

        def period_step(carry, i, requests, two_steps):
            state, held, memory, up = carry
            d = state.data
            ctrl, held, memory = stepgen.control_step(
                body_mass,
                gait,
                gains,
                bodies,
                requests,
                two_steps,
                n_first,
                period,
                d,
                held,
                memory,
                i,
            )
            target = ctrl[t.walking_actuators]
            measured = d.qpos[t.walking_qpos_adr]
            conversion = convert.convert(
                target[None],
                d.ctrl[t.walking_actuators],
                joint_range,
                cfg.env.step_fraction,
                measured[None] if measured_base else None,
                keep_measured=keep_measured,
            )
            code = conversion.codes[0]
            state = low.step(state, code)
            up = tracking.still_up(up, state)
            out = (
                code,
                target,
                state.data.ctrl[t.walking_actuators],
                state.data.qpos[t.walking_qpos_adr],
                up,
            )
            return (state, held, memory, up), out

        def action_step(carry, _):
            state, last, up = carry
            d = state.data
            chosen = toward_goal(last, low.measure(d, goal).goal_angle, threshold)
            requests, two_steps = stepgen.requests_from(gait, bodies, d, chosen)
            _, held, memory = stepgen.control_start(body_mass, d, requests)
            (state, _, _, up), out = jax.lax.scan(
                lambda c, i: period_step(c, i, requests, two_steps),
                (state, held, memory, up),
                jnp.arange(2 * n_first),
            )
            return (state, chosen, up), (chosen, out)

        start = (state, jnp.int32(macro.NO_ACTION), jnp.bool_(True))
        _, (chosen, out) = jax.lax.scan(action_step, start, None, length=num_actions)
        flat = [x.reshape(-1, *x.shape[2:]) for x in out]
        return Driven(*flat, high_actions=chosen, goals=goal)

    return jax.vmap(one)(keys, goals)


def make_driver(low: LowLevelEnv, num_actions: int):
    """``drive`` jitted for ``low`` and ``num_actions``: ``(keys, goals=None) -> Driven``."""
    return jax.jit(lambda keys, goals=None: drive(low, keys, num_actions, goals))
