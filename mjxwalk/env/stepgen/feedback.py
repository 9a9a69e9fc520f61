"""The step generator's feedback: what it measures in MJX, and how that corrects the plan.

The feedback, all in ``closed_loop_targets``, runs at every control step (every 5 ms physics
step in ``stepgen.rollout``):

- ``track_feet``: the request is re-based on the measured feet at the footstep's start and at
  touchdown, so that actions chain from wherever the feet really are.
- ``balance_shift``: the planned CoM point moves against the measured CoM error and (low-passed,
  ``BalanceGains.vel_filter``) velocity. Needed because one foot on MuJoCo's soft floor is
  statically unstable (see its docstring); open loop, the robot rolls over the stance foot during
  the weight shift.
- ``level_pelvis``: stance-hip roll and pitch corrections against the measured pelvis tilt, so
  the hip servos' give under the upper body does not put the swing foot down inside its target.

``measured_start`` and ``measured_crouch`` read a request's start from a state, and
``requests_from`` builds an action's footsteps from one, so any action may follow any other.
``control_start`` and ``control_step`` are the controller of one action, shared by
``stepgen.rollout`` (at the physics rate) and ``mjxwalk.shaping.through_actions`` (at the
command rate). Everything here is pure ``jnp`` on one robot's unbatched ``mjx.Data``; nothing
steps the physics.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxwalk.env.stepgen.plan import (
    GaitParams,
    StepRequest,
    action_requests,
    planned_com,
    replan,
    smoothstep,
    stand_geometry,
    targets_at,
    weight_on_stance,
    yaw_rot2,
)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BalanceGains:
    """Gains of the closed-loop corrections (``closed_loop_targets``).

    Attributes:
      com_kp: CoM position gain of ``balance_shift`` (m of shift per m of error).
      com_kd: its CoM velocity gain (s).
      max_shift: clip (m) on each component of that shift.
      pelvis: gain of ``level_pelvis`` (rad of stance-hip correction per rad of pelvis tilt).
      vel_filter: time constant (s) of the first-order low-pass filter that ``rollout_footstep``
        and ``rollout_action`` put on the measured CoM velocity before ``balance_shift`` sees it.
        It was needed while MJX's box-foot contacts chattered (the feet bounced by up to 1.5 cm at
        the ``stand`` keyframe under constant targets); with the corner-sphere feet it is kept
        against the remaining contact noise in the raw velocity.
      start_blend: time (s) over which the CoM error measured at a footstep's first control step
        is blended out of ``balance_shift`` (minimum jerk, ``smoothstep``); 0 feeds it back at
        once. The standing robot rocks fore and aft by about 1 cm (docs/step-generator.md), so a
        footstep starts with a CoM error of up to 2 cm; fed back at once, ``com_kp`` turned it
        into a 4 cm jump of the planned pelvis at the first control step, and 12-15 of 40
        jittered starts fell from that jolt (issue 17). Blended in over 0.3 s, none did.
    """

    com_kp: float = 2.0
    com_kd: float = 0.3
    max_shift: float = 0.08
    pelvis: float = 1.0
    vel_filter: float = 0.05
    start_blend: float = 0.3


class Measurement(NamedTuple):
    """What the closed-loop step generator reads from the simulator (world frame)."""

    com_pos: jax.Array  # (3,) whole-body CoM
    com_vel: jax.Array  # (3,)
    foot_pos: jax.Array  # (2, 3) left, right foot body positions (data.xpos)
    foot_rot: jax.Array  # (2, 3, 3) their rotations (data.xmat)
    pelvis_rot: jax.Array  # (3, 3)


def com_state(body_mass: jax.Array, data) -> tuple[jax.Array, jax.Array]:
    """Whole-body CoM position and velocity (each (3,), world frame) of one MJX state.

    The position is MuJoCo's ``subtree_com`` of the world body. The velocity is the mass-weighted
    mean of the bodies' CoM velocities, from ``cvel`` (MuJoCo's spatial velocities, whose linear
    part is taken at the CoM of each body's kinematic tree: ``subtree_com`` of the pelvis, body 1).

    Args:
      body_mass: (nbody,) ``mjx_model.body_mass``.
      data: an unbatched ``mjx.Data`` after ``mjx.step`` or ``mjx.forward``.
    """
    root = data.subtree_com[1]
    ang, lin = data.cvel[:, :3], data.cvel[:, 3:]
    vel = lin + jnp.cross(ang, data.xipos - root)
    return data.subtree_com[0], body_mass @ vel / jnp.sum(body_mass)


def measure(body_mass: jax.Array, foot_bodies, pelvis_body, data) -> Measurement:
    """A ``Measurement`` of one unbatched ``mjx.Data``.

    Args:
      body_mass: (nbody,) ``mjx_model.body_mass``.
      foot_bodies: (2,) left and right foot body ids (``Atlas.foot_bodies``).
      pelvis_body: the pelvis body id.
      data: the state.
    """
    com, vel = com_state(body_mass, data)
    feet = jnp.asarray(foot_bodies)
    return Measurement(com, vel, data.xpos[feet], data.xmat[feet], data.xmat[pelvis_body])


def measured_start(
    params: GaitParams, swing, stance_pos, stance_rot, swing_pos, swing_rot
) -> jax.Array:
    """Where the swing foot really is, as a ``StepRequest.start`` (3,), from the two feet's world
    poses (``data.xpos`` / ``data.xmat`` of the foot bodies)."""
    yaw_stance = jnp.arctan2(stance_rot[1, 0], stance_rot[0, 0])
    yaw_swing = jnp.arctan2(swing_rot[1, 0], swing_rot[0, 0])
    xy = yaw_rot2(-yaw_stance) @ (swing_pos[:2] - stance_pos[:2])
    home_y = jnp.where(jnp.asarray(swing) == 0, params.stance_width, -params.stance_width)
    dyaw = jnp.arctan2(jnp.sin(yaw_swing - yaw_stance), jnp.cos(yaw_swing - yaw_stance))
    return jnp.stack([xy[0], xy[1] - home_y, dyaw])


def measured_crouch(params: GaitParams, pelvis_z, feet_z) -> jax.Array:
    """How far (a fraction of ``params.crouch``, clipped to [0, 1]) the pelvis really is below
    its ``stand`` height above the ankles; the start crouch of a request made from a state."""
    stand_z = stand_geometry()[0][2]
    drop = stand_z - (pelvis_z - jnp.mean(feet_z))
    return jnp.clip(drop / params.crouch, 0.0, 1.0).astype(jnp.float32)


def com_error(
    params: GaitParams, request: StepRequest, t, m: Measurement
) -> tuple[jax.Array, jax.Array]:
    """The measured CoM minus the planned one, and the CoM velocity, each (2,) in the stance
    foot's frame (yawed with the foot, origin at its ankle)."""
    stance = 1 - request.swing
    stance_rot = m.foot_rot[stance]
    r = yaw_rot2(-jnp.arctan2(stance_rot[1, 0], stance_rot[0, 0]))
    error = r @ (m.com_pos[:2] - m.foot_pos[stance, :2]) - planned_com(params, request, t)
    return error, r @ m.com_vel[:2]


def start_weight(gains: BalanceGains, t) -> jax.Array:
    """How much of the footstep's start error ``balance_shift`` still leaves out at ``t``: 1 at
    the start, 0 from ``gains.start_blend`` on (always 0 when that is 0)."""
    blend = jnp.asarray(gains.start_blend, jnp.float32)
    fade = 1.0 - smoothstep(jnp.asarray(t, jnp.float32) / jnp.maximum(blend, 1e-6))
    return jnp.where(blend > 0, fade, 0.0)


def balance_shift(
    gains: BalanceGains, t, error: jax.Array, velocity: jax.Array, start_error=None
) -> jax.Array:
    """The CoM feedback: a shift of the planned CoM point against the measured CoM error.

    ``error`` and ``velocity`` are ``com_error``'s: the measured CoM minus the planned one, and
    the CoM velocity, both in the stance foot's frame. The shift is ``-(com_kp * error + com_kd *
    velocity)``, clipped to ``max_shift``; ``targets_at`` takes it as ``com_shift``. With
    ``start_error`` (the error at the footstep's first control step), ``start_weight`` of it is
    taken off the error first, so the feedback takes over from the plan without a jump
    (``BalanceGains.start_blend``).

    Why it is needed: the floor is soft (MuJoCo's default contact softness: the loaded stance foot
    sinks 5-10 mm at its outer edge), and one foot's rolling stiffness on it (about 1700 N m/rad)
    is below the robot's toppling stiffness m g h (about 1900 N m/rad). Standing on one foot is
    then statically unstable: open loop, the robot rolls over the stance foot within a second or
    two however slowly the weight is shifted.

    Args:
      gains: feedback gains.
      t: time into the footstep (s).
      error: (2,) CoM error.
      velocity: (2,) CoM velocity.
      start_error: optional (2,) CoM error at the footstep's start.

    Returns:
      (2,) ``com_shift`` in the stance foot's frame.
    """
    if start_error is not None:
        error = error - start_weight(gains, t) * start_error
    # The feedback runs in double support too: turned down there (tried, with the gain ramped by
    # the weight on the stance foot), the CoM drifted and the second footstep failed.
    shift = -(gains.com_kp * error + gains.com_kd * velocity)
    return jnp.clip(shift, -gains.max_shift, gains.max_shift)


def level_pelvis(
    gains: BalanceGains, params: GaitParams, request: StepRequest, t, m: Measurement
) -> jax.Array:
    """Stance-hip corrections that turn a tilted pelvis back to level, as ``leg_offset`` (2, 6).

    The hip servos give under the upper body's weight (on one foot the stance hip roll carries
    some 150 N m, about 0.03 rad at its gain), so the pelvis droops towards the swing foot and,
    uncorrected, the swing foot landed 3 cm inside its target. Rotating the stance hip by the
    measured pelvis roll and pitch (``+gains.pelvis`` times each, on hpx and hpy) levels it again.
    The correction is scaled by the share of the weight shift done, since with both feet down the
    other leg would fight it.
    """
    roll = jnp.arcsin(jnp.clip(m.pelvis_rot[2, 1], -1.0, 1.0))  # left side up is positive
    pitch = jnp.arcsin(jnp.clip(-m.pelvis_rot[2, 0], -1.0, 1.0))  # nose down is positive
    weight = weight_on_stance(params, jnp.asarray(t, jnp.float32))
    hip = gains.pelvis * weight * jnp.stack([roll, pitch])
    row = jnp.zeros(6, hip.dtype).at[1:3].set(hip)
    none = jnp.zeros(6, hip.dtype)
    stance_is_left = request.swing == 1
    return jnp.where(stance_is_left, jnp.stack([row, none]), jnp.stack([none, row]))


def track_feet(
    params: GaitParams, base: StepRequest, held: StepRequest, t, dt: float, m: Measurement
) -> StepRequest:
    """Re-bases a footstep on the measured feet, twice: as it starts, and at touchdown.

    At the first control step (``t < dt``) the swing foot's start becomes where it really is. A
    step that ends at the swing foot's home (``start + step == 0``: bringing the feet together)
    keeps that end; any other keeps its displacement (``replan``). At touchdown (the first control
    step at or after the end of ``place``) the end becomes where the foot landed, so the shift back
    does not fight a landing error. In between, the request is held. Re-basing continuously instead
    lets a foot that slides drag the plan along (tried: the swing foot slid 8 cm during the shift).

    Args:
      params: the gait.
      base: the footstep as requested.
      held: the request returned at the previous control step (anything at the first).
      t: time into the footstep (s).
      dt: the control period (s).
      m: the measurement.

    Returns:
      The request to use now; feed it back as ``held``.
    """
    t = jnp.asarray(t, jnp.float32)
    swing, stance = base.swing, 1 - base.swing
    start = measured_start(
        params, swing, m.foot_pos[stance], m.foot_rot[stance], m.foot_pos[swing], m.foot_rot[swing]
    )
    keep_end = jnp.all(jnp.abs(base.start + base.step) < 1e-6)
    began = replan(base, start, keep_end)
    landed = held._replace(step=(start - held.start).astype(jnp.float32))
    t_down = params.shift + params.lift + params.swing + params.place
    first = t < dt
    touchdown = (t >= t_down) & (t - dt < t_down)

    def pick(a, b, c):
        return jnp.where(first, a, jnp.where(touchdown, c, b))

    return jax.tree.map(pick, began, held, landed)


def closed_loop_targets(
    params: GaitParams,
    gains: BalanceGains,
    base: StepRequest,
    held: StepRequest,
    t,
    dt: float,
    m: Measurement,
    start_error: jax.Array,
) -> tuple[jax.Array, StepRequest, jax.Array]:
    """The servo targets with all feedback: ``track_feet``, ``balance_shift``, ``level_pelvis``.

    Call once per control step; start with ``held = base`` and feed the returned request and
    start error back (the start error is measured at the first control step, ``t < dt``, so any
    value does at the first).

    Returns:
      ``(ctrl (30,), held, start_error (2,))``.
    """
    request = track_feet(params, base, held, t, dt, m)
    error, velocity = com_error(params, request, t, m)
    start_error = jnp.where(jnp.asarray(t) < dt, error, start_error)
    shift = balance_shift(gains, t, error, velocity, start_error)
    offset = level_pelvis(gains, params, request, t, m)
    return targets_at(params, request, t, shift, offset), request, start_error


class ControlMemory(NamedTuple):
    """What the controller of an action carries from one control step to the next, besides the
    request (``control_start``, ``control_step``)."""

    com_vel: jax.Array  # (3,) the low-passed CoM velocity (BalanceGains.vel_filter)
    start_error: jax.Array  # (2,) the CoM error at the footstep's start (BalanceGains.start_blend)


def _filtered(gains: BalanceGains, dt: float, m: Measurement, vel: jax.Array):
    """The measurement with its CoM velocity low-passed (``gains.vel_filter``); returns it and the
    new filter state."""
    alpha = dt / (gains.vel_filter + dt)
    vel = vel + alpha * (m.com_vel - vel)
    return m._replace(com_vel=vel), vel


def control_start(body_mass, data, requests):
    """The ``(data, held, memory)`` carry ``control_step`` starts an action's scan with."""
    memory = ControlMemory(com_state(body_mass, data)[1], jnp.zeros(2, jnp.float32))
    return data, jax.tree.map(lambda x: x[0], requests), memory


def control_step(
    body_mass,
    params,
    gains,
    bodies,
    requests,
    two_steps,
    n_first: int,
    dt: float,
    data,
    held,
    memory: ControlMemory,
    i,
):
    """The servo targets at control step ``i`` of an action of two footsteps (``requests``,
    leading axis 2): the first for ``n_first`` steps, then, if ``two_steps``, the second from its
    own start (time reset, feet re-measured), else the first on (its end pose held). ``dt`` is
    the control period; ``held`` and ``memory`` are the carry (``control_start``).

    Returns ``(ctrl, held, memory)``. Shared by ``_rollout`` (at the physics rate) and
    ``mjxwalk.shaping.through_actions`` (at the command rate)."""
    left, right, pelvis, _ = bodies
    second = jnp.asarray(two_steps) & (i >= n_first)
    base = jax.tree.map(lambda x: jnp.where(second, x[1], x[0]), requests)
    t = jnp.where(second, i - n_first, i).astype(jnp.float32) * dt
    m, vel = _filtered(
        gains, dt, measure(body_mass, jnp.array([left, right]), pelvis, data), memory.com_vel
    )
    ctrl, held, start_error = closed_loop_targets(
        params, gains, base, held, t, dt, m, memory.start_error
    )
    return ctrl, held, ControlMemory(vel, start_error)


def requests_from(params: GaitParams, bodies, data, action) -> tuple[StepRequest, jax.Array]:
    """``action_requests`` of ``action`` from the state ``data``: its first footstep starts from
    the measured crouch (``measured_crouch``)."""
    left, right, pelvis, _ = bodies
    feet = jnp.array([left, right])
    crouch = measured_crouch(params, data.xpos[pelvis, 2], data.xpos[feet, 2])
    return action_requests(params, action, crouch)
