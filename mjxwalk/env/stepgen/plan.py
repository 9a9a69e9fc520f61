"""The step generator's plan: a quasi-static footstep -> joint position targets for 30 servos.

One footstep (``StepRequest``) runs through five phases, whose durations are ``GaitParams``
fields:

1. ``shift``: the centre of mass (CoM) moves from between the feet to over the stance foot's sole
   centre, by moving the pelvis sideways (and forwards or backwards) with both feet planted.
2. ``lift``: the swing foot rises straight up to ``step_height``, flat.
3. ``swing``: it moves at that height to its new place and yaw.
4. ``place``: it comes straight down.
5. ``shift_back``: the CoM returns to between the feet, now at their new places.

Everything is planned in the stance foot's frame (origin at its ankle point, the foot body's
origin; axes the foot's), with the pelvis upright at the ``stand`` keyframe's height above the
ankles and the stance foot assumed to stay put. At every instant the pelvis position is solved so
that the whole-body CoM (legs from ``leg_ik.leg_com``, the rest held at the stand pose) sits on
the planned CoM point, and both legs come from ``leg_ik.inverse``. The arms, neck and back hold
their ``stand`` targets.

The plan itself (``targets_at``, ``trajectory``) is open loop. ``stepgen.feedback`` adds the
feedback that the soft MuJoCo floor makes necessary, and ``stepgen.rollout`` runs it in MJX.

Paper mapping (Sec. 3.4.1): actions 0 and 1 step forward with the left and right foot from feet
side by side; actions 2 and 3 bring the left and right foot from behind to beside the other
(``paper_request``). The turning actions 4 and 5 are two footsteps with a yaw change
(``turn_requests``). ``action_requests`` gives every action 0-5 as two footsteps.

Everything here is pure ``jnp`` on one robot: ``targets_at`` can be jitted and vmapped over
requests and times. ``trajectory`` needs the phase durations as Python numbers (they fix the
number of samples).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxwalk.atlas import LEFT_LEG, RIGHT_LEG, SOLE_CENTRE_X, STAND_CTRL, UPPER_COM, UPPER_MASS
from mjxwalk.env import leg_ik

_LEFT, _RIGHT = 1.0, -1.0


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GaitParams:
    """The gait's shape and timing. All lengths in m, angles in rad, durations in s.

    Attributes:
      step_length: forward step of ``paper_request``'s actions (actions 0-3).
      step_height: swing foot clearance (the sole's lift above the floor).
      stance_width: lateral distance between the two ankle points when the feet are side by side;
        the ``stand`` keyframe's is 0.223.
      turn_angle: yaw change of the turning actions (``turn_requests``).
      turn_creep: how much less than ``turn_angle`` ``action_requests`` plans a turn for: the
        feet creep in torsion while both are down (the weight shift and the touchdowns), which
        adds about that much to every turn in MJX.
      shift: duration of the CoM shift onto the stance foot.
      lift: duration of the swing foot's rise.
      swing: duration of its move at height.
      place: duration of its descent.
      shift_back: duration of the CoM's return to between the feet.
      settle: how long the end pose is held before the footstep counts as done.
      com_inset: how far (m) the single-support CoM point sits from the stance sole centre towards
        the swing foot; 0 puts it over the middle of the stance foot.
      com_forward: how far (m) the CoM point sits in front of the sole centre, in single and double
        support alike (relative to the stand keyframe's CoM in double support).
      crouch: how far (m) the pelvis sits below its ``stand`` height while walking. The stand
        pose's knees (0.4 rad) leave only about 1 cm of leg shortening, too little to shift the
        pelvis over one foot or to stand with the feet apart, so the gait lowers the pelvis.
        ``StepRequest.crouch`` says how much of it applies at the step's start and end.
      unload_lift: how far (m) the swing foot's target rises while the weight shifts off it. The
        floor is soft: the loaded stance foot sinks a few mm deeper than a foot at the stand's load,
        and a swing foot held at the stand's depth would push the robot over the stance foot.
    """

    step_length: float = 0.2
    step_height: float = 0.03
    stance_width: float = 0.223
    turn_angle: float = math.radians(10.0)
    turn_creep: float = math.radians(1.2)
    shift: float = 1.2
    lift: float = 0.2
    swing: float = 0.4
    place: float = 0.2
    shift_back: float = 1.2
    settle: float = 0.0
    com_inset: float = 0.02
    com_forward: float = 0.0
    crouch: float = 0.08
    unload_lift: float = 0.004

    @property
    def duration(self) -> float:
        """Length of one footstep (s)."""
        return self.shift + self.lift + self.swing + self.place + self.shift_back + self.settle


class StepRequest(NamedTuple):
    """One footstep, as arrays (a pytree, so a batch of requests vmaps).

    Poses are ``(x, y, yaw)`` in the stance foot's frame, relative to the swing foot's home: the
    spot ``stance_width`` to the side of the stance foot (left of it for a left swing), parallel
    to it.

    Attributes:
      swing: () 0 for the left foot swinging (the right foot stands), 1 for the right.
      start: (3,) where the swing foot is when the step begins.
      step: (3,) its displacement ``(dx, dy, dyaw)``: forward, leftward, turn to the left.
      crouch: (2,) the fraction of ``GaitParams.crouch`` the pelvis is lowered by at the start and
        at the end of the step; on one foot it is always fully lowered. ``(0, 1)`` starts from
        the ``stand`` pose and ends crouched, ready for the next step; ``(1, 1)`` chains steps.
        Ending at 0 (standing back up to the stand height) is possible, but the nearly straight
        stand knees make the robot stiff against foot-placement errors; the MJX tests walk
        crouched.
    """

    swing: jax.Array
    start: jax.Array
    step: jax.Array
    crouch: jax.Array


def step_request(
    swing, dx=0.0, dy=0.0, dyaw=0.0, start=(0.0, 0.0, 0.0), crouch=(0.0, 1.0)
) -> StepRequest:
    """A ``StepRequest`` from numbers (see its attributes); ``swing`` 0 is left, 1 right."""
    return StepRequest(
        swing=jnp.asarray(swing, jnp.int32),
        start=jnp.asarray(start, jnp.float32),
        step=jnp.stack([jnp.asarray(v, jnp.float32) for v in (dx, dy, dyaw)]),
        crouch=jnp.asarray(crouch, jnp.float32),
    )


def replan(request: StepRequest, start: jax.Array, keep_end) -> StepRequest:
    """The request re-based on a measured ``start`` (e.g. ``measured_start``).

    With ``keep_end`` the swing foot still ends where the request put it (relative to the stance
    foot; right for the steps that bring the feet together), otherwise it moves by the requested
    ``step`` from where it really is.
    """
    end = request.start + request.step
    step = jnp.where(jnp.asarray(keep_end), end - start, request.step)
    return request._replace(start=jnp.asarray(start, jnp.float32), step=step.astype(jnp.float32))


def paper_request(params: GaitParams, action, from_stand=None) -> StepRequest:
    """The paper's stepping actions 0-3 (Sec. 3.4.1) as requests.

    0 / 1: the left / right foot steps ``step_length`` forward from side by side. 2 / 3: the left /
    right foot comes forward from ``step_length`` behind to beside the other (the step that
    completes action 1 / 0). ``action`` may be traced.

    Args:
      params: the gait.
      action: 0-3.
      from_stand: whether the robot starts from the ``stand`` pose (crouch 0) rather than
        crouched from an earlier step; default: for actions 0 and 1 only.
    """
    action = jnp.asarray(action, jnp.int32)
    closing = action >= 2
    from_stand = ~closing if from_stand is None else jnp.asarray(from_stand)
    zero = jnp.zeros((), jnp.float32)
    start_x = jnp.where(closing, -params.step_length, 0.0).astype(jnp.float32)
    return StepRequest(
        swing=action % 2,
        start=jnp.stack([start_x, zero, zero]),
        step=jnp.stack([jnp.float32(params.step_length), zero, zero]),
        crouch=jnp.stack([jnp.where(from_stand, 0.0, 1.0), 1.0]).astype(jnp.float32),
    )


def turn_requests(params: GaitParams, direction, from_stand=True) -> StepRequest:
    """The paper's turning actions 4 (``direction`` +1, left) and 5 (-1, right) as two footsteps.

    The foot on the side of the turn swings first and turns in place by ``turn_angle``; the other
    foot then comes to its home beside it, turned the same way.

    Returns:
      A ``StepRequest`` whose arrays have a leading axis of 2: the two footsteps in order.
    """
    sign = jnp.asarray(direction, jnp.float32)
    angle = sign * params.turn_angle
    w = params.stance_width
    first = sign < 0  # turning right: the right foot (swing 1) leads
    # The second foot, seen from the turned first foot, relative to its home there: the first
    # foot turned by `angle` about its own ankle, so the other sits at R(-angle) (0, -+w).
    away = jnp.where(first, 1.0, -1.0) * w  # the second foot's home y, in the first foot's frame
    rel_x = -jnp.sin(-angle) * away
    rel_y = jnp.cos(-angle) * away - away
    start2 = jnp.stack([rel_x, rel_y, -angle])
    zero3 = jnp.zeros(3, jnp.float32)
    return StepRequest(
        swing=jnp.stack([first.astype(jnp.int32), 1 - first.astype(jnp.int32)]),
        start=jnp.stack([zero3, start2]),
        step=jnp.stack([jnp.stack([0.0, 0.0, angle]), -start2]).astype(jnp.float32),
        crouch=jnp.array([[1.0, 1.0], [1.0, 1.0]], jnp.float32)
        .at[0, 0]
        .set(jnp.where(from_stand, 0.0, 1.0)),
    )


def smoothstep(s: jax.Array) -> jax.Array:
    """Minimum-jerk blend 0 -> 1 on [0, 1] (clipped outside): zero velocity and acceleration at
    both ends, so a phase boundary never asks the servos for a jump in acceleration."""
    s = jnp.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def yaw_rot2(yaw: jax.Array) -> jax.Array:
    """The (2, 2) rotation of the plane by ``yaw`` (rad)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([jnp.stack([c, -s]), jnp.stack([s, c])])


def stand_geometry():
    """The stand keyframe's pelvis relative to the mid-point of the ankles, and its CoM.

    Returns ``(pelvis_offset (3,), com_offset (2,))``, both in the pelvis (= feet) frame.
    Traced from constants, so jit folds it.
    """
    q = jnp.asarray(STAND_CTRL[LEFT_LEG], jnp.float32)
    left, _ = leg_ik.forward(q, _LEFT)
    right, _ = leg_ik.forward(jnp.asarray(STAND_CTRL[RIGHT_LEG], jnp.float32), _RIGHT)
    pelvis = -(left + right) / 2.0
    com = _body_com(jnp.zeros(3), q, jnp.asarray(STAND_CTRL[RIGHT_LEG], jnp.float32))
    return pelvis, com[:2] + pelvis[:2]


def _body_com(pelvis_pos: jax.Array, q_left: jax.Array, q_right: jax.Array) -> jax.Array:
    """Whole-body CoM (3,) in the pelvis's parent frame, for an unrotated pelvis at
    ``pelvis_pos``; the yaw is handled by the caller (the CoM turns with the pelvis)."""
    m_l, c_l = leg_ik.leg_com(q_left, _LEFT)
    m_r, c_r = leg_ik.leg_com(q_right, _RIGHT)
    upper = jnp.asarray(UPPER_COM, c_l.dtype)
    total = UPPER_MASS + m_l + m_r
    return pelvis_pos + (UPPER_MASS * upper + m_l * c_l + m_r * c_r) / total


class _Plan(NamedTuple):
    """The instantaneous plan, in the stance foot's frame."""

    swing_foot: jax.Array  # (4,) x, y, z, yaw of the swing foot's ankle point
    com_xy: jax.Array  # (2,) where the CoM should be
    pelvis_yaw: jax.Array  # ()
    pelvis_z: jax.Array  # () the pelvis's height above the stance ankle


def _poses(params: GaitParams, request: StepRequest):
    """Start and end poses (x, y, yaw) of the swing foot, in the stance foot's frame."""
    home_y = jnp.where(request.swing == 0, params.stance_width, -params.stance_width)
    home = jnp.stack([jnp.zeros_like(home_y), home_y, jnp.zeros_like(home_y)])
    begin = home + request.start
    return begin, begin + request.step


def _double_support_com(foot: jax.Array, com_offset: jax.Array, params: GaitParams):
    """The CoM point with both feet down: the stand's CoM relative to the ankles' mid-point,
    turned by the mean yaw of the feet. ``foot`` is the swing foot (x, y, yaw)."""
    yaw = foot[2] / 2.0
    mid = foot[:2] / 2.0
    offset = com_offset + jnp.array([params.com_forward, 0.0])
    return mid + yaw_rot2(yaw) @ offset, yaw


def _plan(params: GaitParams, request: StepRequest, t: jax.Array, com_offset, stand_z) -> _Plan:
    begin, end = _poses(params, request)
    t1 = params.shift
    t2 = t1 + params.lift
    t3 = t2 + params.swing
    t4 = t3 + params.place
    s_shift = smoothstep(t / params.shift)
    s_lift = smoothstep((t - t1) / params.lift)
    s_swing = smoothstep((t - t2) / params.swing)
    s_place = smoothstep((t - t3) / params.place)
    s_back = smoothstep((t - t4) / params.shift_back)
    first_half = t < t4

    # The foot's pose: lift, then move at height, then set down. The height is the sole's, and
    # the foot stays flat, so the ankle rises by the same amount.
    xy_yaw = begin + s_swing * (end - begin)
    # The unloading rise comes with the weight shift and goes with the shift back, so the foot
    # is at the stand's depth whenever it carries half the weight.
    unload = jnp.where(first_half, s_shift, 1.0 - s_back) * params.unload_lift
    z = params.step_height * (s_lift - s_place) + unload
    swing_foot = jnp.concatenate([xy_yaw[:2], z[None], xy_yaw[2:]])

    inward = jnp.where(request.swing == 0, params.com_inset, -params.com_inset)
    single = jnp.stack([SOLE_CENTRE_X + params.com_forward, inward])
    ds_begin, yaw_begin = _double_support_com(begin, com_offset, params)
    ds_end, yaw_end = _double_support_com(end, com_offset, params)
    com = jnp.where(
        first_half, ds_begin + s_shift * (single - ds_begin), single + s_back * (ds_end - single)
    )
    pelvis_yaw = yaw_begin + s_back * (yaw_end - yaw_begin)

    # Fully crouched on one foot; at the ends as the request says.
    c_begin, c_end = request.crouch[0], request.crouch[1]
    crouch = jnp.where(
        first_half, c_begin + s_shift * (1.0 - c_begin), 1.0 + s_back * (c_end - 1.0)
    )
    pelvis_z = stand_z - params.crouch * crouch
    return _Plan(swing_foot=swing_foot, com_xy=com, pelvis_yaw=pelvis_yaw, pelvis_z=pelvis_z)


def weight_on_stance(params: GaitParams, t: jax.Array) -> jax.Array:
    """How far the weight shift has gone: 0 at the start and end, 1 from lift to place."""
    t4 = params.shift + params.lift + params.swing + params.place
    s_shift = smoothstep(t / params.shift)
    s_back = smoothstep((t - t4) / params.shift_back)
    return jnp.where(t < t4, s_shift, 1.0 - s_back)


def _legs_for(pelvis_xyz, pelvis_yaw, stance_foot, swing_foot, swing_is_left):
    """Both legs' joint angles for an upright pelvis, given both ankle poses (x, y, z, yaw)."""
    r_inv = leg_ik.rot_z(-pelvis_yaw)

    def leg(foot, side):
        return leg_ik.inverse(r_inv @ (foot[:3] - pelvis_xyz), foot[3] - pelvis_yaw, side)

    left_foot = jnp.where(swing_is_left, swing_foot, stance_foot)
    right_foot = jnp.where(swing_is_left, stance_foot, swing_foot)
    return leg(left_foot, _LEFT), leg(right_foot, _RIGHT)


def _solve_pelvis(plan: _Plan, swing_is_left, pelvis_offset, com_offset, iterations: int = 4):
    """Pelvis position whose whole-body CoM lands on ``plan.com_xy`` (fixed-point iterations).

    Moving the pelvis by d moves the CoM by about 0.9 d (the feet stay, so the legs move less), so
    each iteration steps the pelvis by the CoM error over that gain; four iterations leave well
    under 0.1 mm.
    """
    stance_foot = jnp.zeros(4, plan.swing_foot.dtype)
    height = plan.pelvis_z
    r = leg_ik.rot_z(plan.pelvis_yaw)
    # Start from the pelvis over the CoM point, offset as in the stand pose.
    guess = plan.com_xy - (r[:2, :2] @ (com_offset - pelvis_offset[:2]))
    gain = 1.0 / 0.9

    def body(_, xy):
        pelvis = jnp.concatenate([xy, height[None]])
        q_l, q_r = _legs_for(pelvis, plan.pelvis_yaw, stance_foot, plan.swing_foot, swing_is_left)
        # The CoM in the pelvis's unrotated frame, turned by the pelvis's yaw.
        com_local = _body_com(jnp.zeros(3), q_l, q_r)  # joint angles are pelvis-relative
        com = xy + r[:2, :2] @ com_local[:2]
        return xy + gain * (plan.com_xy - com)

    xy = jax.lax.fori_loop(0, iterations, body, guess)
    return jnp.concatenate([xy, height[None]])


def targets_at(
    params: GaitParams, request: StepRequest, t, com_shift=None, leg_offset=None
) -> jax.Array:
    """The 30 servo targets (DRC order, as ``data.ctrl``) at time ``t`` (s) into the footstep.

    Before 0 the start pose holds, after ``params.duration`` the end pose. A request with zero
    ``start`` starts exactly at ``STAND_CTRL``.

    Args:
      params: the gait.
      request: the footstep.
      t: time (s) since the footstep began.
      com_shift: optional (2,) offset (m) added to the planned CoM point, in the stance foot's
        frame: the balance feedback's output (``balance_shift``). None or zero: the open-loop plan.
      leg_offset: optional (2, 6) additions (rad) to the left and right leg's joint targets
        (hpz, hpx, hpy, kny, aky, akx), e.g. ``level_pelvis``'s.
    """
    t = jnp.asarray(t, jnp.float32)
    pelvis_offset, com_offset = stand_geometry()
    plan = _plan(params, request, t, com_offset, pelvis_offset[2])
    if com_shift is not None:
        plan = plan._replace(com_xy=plan.com_xy + com_shift)
    swing_is_left = request.swing == 0
    pelvis = _solve_pelvis(plan, swing_is_left, pelvis_offset, com_offset)
    stance_foot = jnp.zeros(4, pelvis.dtype)
    q_l, q_r = _legs_for(pelvis, plan.pelvis_yaw, stance_foot, plan.swing_foot, swing_is_left)
    if leg_offset is not None:
        q_l = q_l + leg_offset[0]
        q_r = q_r + leg_offset[1]
    ctrl = jnp.asarray(STAND_CTRL, jnp.float32)
    return ctrl.at[LEFT_LEG].set(q_l).at[RIGHT_LEG].set(q_r)


def planned_com(params: GaitParams, request: StepRequest, t) -> jax.Array:
    """The planned CoM point (2,) at time ``t``, in the stance foot's frame (x forward, y left,
    origin at the stance ankle)."""
    pelvis_offset, com_offset = stand_geometry()
    return _plan(params, request, jnp.asarray(t, jnp.float32), com_offset, pelvis_offset[2]).com_xy


def action_requests(params: GaitParams, action, crouch_start=0.0) -> tuple[StepRequest, jax.Array]:
    """The two footsteps of high-level action ``action`` (0-5, traced) and whether the second is
    a real footstep (the turns) rather than the first's end pose held (actions 0-3).

    Returns ``(requests, two_steps)``: ``requests`` has a leading axis of 2. ``crouch_start`` is
    the first footstep's start crouch (``measured_crouch``); every action ends fully crouched.
    """
    action = jnp.asarray(action, jnp.int32)
    step = paper_request(params, jnp.minimum(action, 3))
    step = jax.tree.map(lambda x: jnp.stack([x, x]), step)
    planned = dataclasses.replace(params, turn_angle=params.turn_angle - params.turn_creep)
    turn = turn_requests(planned, jnp.where(action == 4, 1.0, -1.0), from_stand=False)
    is_turn = action >= 4
    requests = jax.tree.map(lambda a, b: jnp.where(is_turn, b, a), step, turn)
    crouch = requests.crouch.at[0, 0].set(jnp.asarray(crouch_start, jnp.float32))
    return requests._replace(crouch=crouch), is_turn


def num_samples(params: GaitParams, dt: float) -> int:
    """How many samples ``trajectory`` returns: one per ``dt`` from 0 to ``duration``, inclusive."""
    return int(round(params.duration / dt)) + 1


@functools.partial(jax.jit, static_argnames=("params", "dt"))
def trajectory(params: GaitParams, request: StepRequest, dt: float) -> jax.Array:
    """``targets_at`` sampled at ``t = 0, dt, 2 dt, ...`` up to ``duration``: (T, 30).

    ``params`` and ``dt`` are static (they fix T); vmap over requests with them closed over.
    """
    times = jnp.arange(num_samples(params, dt), dtype=jnp.float32) * dt
    return jax.vmap(targets_at, in_axes=(None, None, 0))(params, request, times)
