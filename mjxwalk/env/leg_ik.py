"""Atlas leg kinematics: forward kinematics and closed-form inverse kinematics, in pure ``jnp``.

Every function works on one leg of one robot (no batch axis) and can be jitted and vmapped. Poses
are in the pelvis frame; a leg's six angles are in the DRC order (hpz, hpx, hpy, kny, aky, akx),
as in ``data.ctrl[atlas.LEFT_LEG]`` and ``data.ctrl[atlas.RIGHT_LEG]``. ``side`` is +1 for the left
leg and -1 for the right; it may be a traced value.

The chain, from ``assets/atlas/atlas.xml`` (every body frame is world-aligned at q = 0; the
lengths and masses are ``mjxwalk.atlas``'s, for the left leg, the right mirroring y):

    pelvis -> hip point H = (0, +-HIP_Y, 0): hpz (about z), then hpx (about x), both at H
           -> D1 = HIP_PITCH_OFFSET, in the frame after hpz and hpx: hpy (about y)
           -> T2 = THIGH: kny (about y)
           -> T3 = SHIN: the ankle point A, where aky (about y) and akx (about x) cross.
    The foot body's origin is A.

Why the inverse is exact (no iteration needed): the hip pitch axis is offset from the yaw/roll
point H by D1, but D1 is fixed in the frame that hpz and hpx rotate, and the three pitch axes (hpy,
kny, aky) are parallel with T2 and T3 in that frame's x-z plane. So, in the frame after yaw and
roll, the hip-pitch, knee and ankle points lie in one plane at the constant lateral offset
``D1_y`` from H: a planar two-link chain. For a flat foot with yaw psi:

1. The foot's x axis must have no component along the roll frame's y axis (the pitch chain cannot
   turn it), which forces ``hpz = psi`` exactly.
2. The ankle, seen from H in that yawed frame, must sit ``D1_y`` to the side of the rolled x-z
   plane: ``w_y cos(hpx) + w_z sin(hpx) = D1_y``, one trigonometric equation for ``hpx``.
3. The rest is the planar two-link problem (law of cosines for ``kny``, one angle for ``hpy``),
   and the ankle undoes the pitch and roll: ``aky = -(hpy + kny)``, ``akx = -hpx``.

A Gauss-Newton refinement would only add rounding; ``tests/test_stepgen.py`` checks the round
trip and checks ``forward`` against MuJoCo.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk.atlas import HIP_PITCH_OFFSET, HIP_Y, LINK_COM, LINK_MASS, SHIN, THIGH

_THIGH_LEN = float(np.hypot(THIGH[0], THIGH[2]))
_SHIN_LEN = float(np.hypot(SHIN[0], SHIN[2]))
# The knee angle at which hip-pitch point, knee and ankle are collinear: the thigh leans back by
# this much (its 5 cm x offset), so the leg is at full stretch at kny = _KNEE_STRAIGHT, not at 0.
_KNEE_STRAIGHT = float(np.arctan2(-THIGH[0], -THIGH[2]))


def rot_x(a: jax.Array) -> jax.Array:
    """Rotation matrix about x by ``a`` (rad)."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([o, z, z]), jnp.stack([z, c, -s]), jnp.stack([z, s, c])])


def rot_y(a: jax.Array) -> jax.Array:
    """Rotation matrix about y by ``a`` (rad)."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, z, s]), jnp.stack([z, o, z]), jnp.stack([-s, z, c])])


def rot_z(a: jax.Array) -> jax.Array:
    """Rotation matrix about z by ``a`` (rad)."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def _mirror(v, side: jax.Array) -> jax.Array:
    """A left-leg vector, with y flipped for the right leg (``side`` = -1)."""
    v = jnp.asarray(v, jnp.result_type(float))
    return v * jnp.stack([jnp.ones_like(side), side, jnp.ones_like(side)]).astype(v.dtype)


def link_frames(q: jax.Array, side: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The frames of the six leg links (uglut, lglut, uleg, lleg, talus, foot) in the pelvis frame.

    Args:
      q: (6,) joint angles hpz, hpx, hpy, kny, aky, akx (rad).
      side: +1 for the left leg, -1 for the right.

    Returns:
      ``pos`` (6, 3), each link's origin (its joint's anchor), and ``rot`` (6, 3, 3), each link's
      orientation (columns: the link's axes), as MuJoCo's ``xpos`` / ``xmat`` relative to the
      pelvis.
    """
    q = jnp.asarray(q)
    side = jnp.asarray(side, q.dtype)
    hip = jnp.stack([jnp.zeros_like(side), side * HIP_Y, jnp.zeros_like(side)])
    r_yaw = rot_z(q[0])
    r_roll = r_yaw @ rot_x(q[1])
    r_thigh = r_roll @ rot_y(q[2])
    r_shin = r_thigh @ rot_y(q[3])
    r_talus = r_shin @ rot_y(q[4])
    r_foot = r_talus @ rot_x(q[5])
    p_pitch = hip + r_roll @ _mirror(HIP_PITCH_OFFSET, side)
    p_knee = p_pitch + r_thigh @ jnp.asarray(THIGH, q.dtype)
    p_ankle = p_knee + r_shin @ jnp.asarray(SHIN, q.dtype)
    pos = jnp.stack([hip, hip, p_pitch, p_knee, p_ankle, p_ankle])
    rot = jnp.stack([r_yaw, r_roll, r_thigh, r_shin, r_talus, r_foot])
    return pos, rot


def forward(q: jax.Array, side: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The foot body's pose in the pelvis frame: position (3,) and rotation (3, 3)."""
    pos, rot = link_frames(q, side)
    return pos[-1], rot[-1]


def leg_com(q: jax.Array, side: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The leg's mass (kg, a constant) and centre of mass (3,) in the pelvis frame."""
    pos, rot = link_frames(q, side)
    com_local = jax.vmap(_mirror, in_axes=(0, None))(jnp.asarray(LINK_COM, pos.dtype), side)
    com = pos + jnp.einsum("lij,lj->li", rot, com_local)
    mass = jnp.asarray(LINK_MASS, pos.dtype)
    return jnp.sum(mass), mass @ com / jnp.sum(mass)


def inverse(foot_pos: jax.Array, foot_yaw: jax.Array, side: jax.Array) -> jax.Array:
    """Joint angles that put a flat foot at ``foot_pos`` with yaw ``foot_yaw`` (closed form).

    "Flat" means the foot frame is the pelvis frame turned by ``foot_yaw`` about z: the sole is
    parallel to the pelvis's x-y plane (the floor, while the pelvis is upright).

    Args:
      foot_pos: (3,) the foot body's origin (the ankle point) in the pelvis frame.
      foot_yaw: () the foot's yaw relative to the pelvis (rad).
      side: +1 for the left leg, -1 for the right.

    Returns:
      (6,) hpz, hpx, hpy, kny, aky, akx (rad). Joint limits are not applied. A target out of reach
      gives the nearest stretched (or fully folded) leg, still finite. Of the two knee solutions
      the forward-bent one, ``kny >= _KNEE_STRAIGHT`` (about 0.13 rad), is returned, so the round
      trip ``inverse(forward(q)) == q`` holds for knees bent more than that (the gait's are
      0.4 rad and more).
    """
    foot_pos = jnp.asarray(foot_pos)
    dtype = foot_pos.dtype
    side = jnp.asarray(side, dtype)
    yaw = jnp.asarray(foot_yaw, dtype)
    hip = jnp.stack([jnp.zeros_like(side), side * HIP_Y, jnp.zeros_like(side)])
    d1 = _mirror(HIP_PITCH_OFFSET, side)

    # Step 2: the ankle seen from the hip point, in the yawed frame; then the roll that puts it at
    # the lateral offset d1_y from the rolled x-z plane. Of the two roots, the one near zero
    # (phi + acos, for either side: the legs hang down) is the real leg.
    w = rot_z(-yaw) @ (foot_pos - hip)
    r = jnp.hypot(w[1], w[2])
    phi = jnp.arctan2(w[2], w[1])
    roll = phi + jnp.arccos(jnp.clip(d1[1] / jnp.maximum(r, 1e-9), -1.0, 1.0))

    # Step 3: the planar chain in the rolled frame, from the hip-pitch anchor to the ankle.
    u = rot_x(-roll) @ w - d1  # u[1] == 0 by construction
    reach2 = u[0] ** 2 + u[2] ** 2
    cos_bend = (reach2 - _THIGH_LEN**2 - _SHIN_LEN**2) / (2.0 * _THIGH_LEN * _SHIN_LEN)
    knee = _KNEE_STRAIGHT + jnp.arccos(jnp.clip(cos_bend, -1.0, 1.0))
    # The chain's vector at hpy = 0, then the hpy that turns it onto u. Angles are measured from
    # straight down (atan2(x, -z)), so legs that point down never cross the +-pi branch cut; a
    # positive rotation about y swings a downward vector backwards, hence v - u.
    v = jnp.asarray(THIGH, dtype) + rot_y(knee) @ jnp.asarray(SHIN, dtype)
    pitch = jnp.arctan2(v[0], -v[2]) - jnp.arctan2(u[0], -u[2])
    return jnp.stack([yaw, roll, pitch, knee, -(pitch + knee), -roll])
