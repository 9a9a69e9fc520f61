"""The step generator in MJX: footsteps and high-level actions stepped under feedback.

High-level actions: ``rollout_action(mjx_model, params, gains, bodies, data, action, n_steps)``
runs action 0-5 from any state in ``n_steps = action_steps(params, dt)`` physics steps (two
footsteps' worth, the same for every action so that a vmapped batch stays in lock-step). Actions
0-3 are one footstep and then its end pose held under feedback; 4 and 5 are two footsteps of half
the steps each (``action_requests``). Each footstep starts from the measured feet (``track_feet``)
and the first from the measured crouch (``measured_crouch``), so any action may follow any other.
The feedback (``stepgen.feedback``) runs at every physics step (5 ms).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from mujoco import mjx

from mjxwalk.env.stepgen.feedback import BalanceGains, control_start, control_step, requests_from
from mjxwalk.env.stepgen.plan import GaitParams, StepRequest


class FootstepTrace(NamedTuple):
    """Per physics step of ``rollout_footstep`` and ``rollout_action`` (leading axis: time)."""

    pelvis_pos: jax.Array  # (T, 3)
    torso_up_z: jax.Array  # (T,) z of the torso's up axis: cos of its tilt
    foot_pos: jax.Array  # (T, 2, 3)
    ctrl: jax.Array  # (T, 30) the servo targets applied at each step
    qpos: jax.Array  # (T, nq) the state after each step (for rendering)


def rollout_footstep(
    mjx_model,
    params: GaitParams,
    gains: BalanceGains,
    bodies: tuple[int, int, int, int],
    data,
    base: StepRequest,
    n_steps: int,
):
    """One footstep in MJX under ``closed_loop_targets``, one control step per physics step.

    Unbatched and pure (vmap and jit it outside; ``n_steps`` must be static). The control runs at
    the physics rate because the soft-floor balance needs it fast; its cost is small next to
    ``mjx.step``.

    Args:
      mjx_model: the MJX model.
      params: the gait.
      gains: the feedback gains.
      bodies: ``(left foot, right foot, pelvis, torso)`` body ids.
      data: the start state.
      base: the footstep.
      n_steps: physics steps to run (``num_samples(params, dt) - 1`` covers the footstep; more
        hold its end pose under feedback).

    Returns:
      ``(data, FootstepTrace)``.
    """
    two = jax.tree.map(lambda x: jnp.stack([x, x]), base)
    return _rollout(
        mjx_model, params, gains, bodies, data, two, jnp.asarray(False), n_steps, n_steps
    )


def _rollout(mjx_model, params, gains, bodies, data, requests, two_steps, n_steps, n_first):
    """Runs ``requests[0]`` for ``n_first`` physics steps, then, if ``two_steps``, ``requests[1]``
    from its own start (time reset, feet re-measured), else ``requests[0]`` on (its end pose
    held under feedback), to ``n_steps`` in all."""
    dt = float(mjx_model.opt.timestep)
    left, right, pelvis, torso = bodies
    feet = jnp.array([left, right])
    two_steps = jnp.asarray(two_steps)

    def step(carry, i):
        d, held, memory = carry
        ctrl, held, memory = control_step(
            mjx_model.body_mass,
            params,
            gains,
            bodies,
            requests,
            two_steps,
            n_first,
            dt,
            d,
            held,
            memory,
            i,
        )
        d = mjx.step(mjx_model, d.replace(ctrl=ctrl))
        trace = FootstepTrace(d.xpos[pelvis], d.xmat[torso, 2, 2], d.xpos[feet], ctrl, d.qpos)
        return (d, held, memory), trace

    (data, _, _), trace = jax.lax.scan(
        step, control_start(mjx_model.body_mass, data, requests), jnp.arange(n_steps)
    )
    return data, trace


def action_steps(params: GaitParams, dt: float) -> int:
    """Physics steps every high-level action takes (static): two footsteps' worth."""
    return 2 * int(round(params.duration / dt))


def rollout_action(
    mjx_model, params: GaitParams, gains: BalanceGains, bodies, data, action, n_steps: int
):
    """Runs high-level action `action` (traced int32, 0..5, the paper's ids) to completion from
    `data`. Returns (data, FootstepTrace). Unbatched and pure; vmap/jit outside; n_steps static
    (= action_steps).

    Actions 0-3 are one footstep (``paper_request``) followed by its end pose held under feedback;
    4 and 5 are ``turn_requests``' two footsteps, each given half of ``n_steps``. Every footstep
    is re-based on the measured feet as it starts (``track_feet``), and the first one starts from
    the measured crouch (``measured_crouch``), so any action may follow any other.
    """
    requests, two_steps = requests_from(params, bodies, data, action)
    return _rollout(
        mjx_model, params, gains, bodies, data, requests, two_steps, n_steps, n_steps // 2
    )
