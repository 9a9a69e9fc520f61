"""The State Listener and State Converter (Sec. 3.3.1.6, 3.3.2.8): MJX data -> features -> vector.

``measure`` reads every physical quantity the low-level state, reward and termination need from
one ``mjx.Data`` into a ``Features`` pytree; ``low_level_observation`` packs them into the float32
state vector of Sec. 3.5.1 and 3.6.2, whose layout ``low_level_layout`` documents and
``low_level_slices`` names slice by slice.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from mjxwalk import actions
from mjxwalk.atlas import NUM_FOOT_CORNERS, Atlas
from mjxwalk.env import geometry

#: Sole corners in both feet (the support polygon has at most this many vertices).
NUM_CORNERS = 2 * NUM_FOOT_CORNERS


def low_level_layout(history: int, frame: str = "world") -> tuple[tuple[str, int], ...]:
    """The low-level state vector, in order: (name, size) of each slice.

    Joint arrays are in the DRC order of ``mjxwalk.atlas.JOINT_NAMES``. With ``frame`` "world"
    positions are in the world frame (m), whose origin is the start position on the floor. With
    "body" (beyond the paper, ``in_body_frame``) the CoM, the centre of pressure, the support
    polygon and the feet are measured from the pelvis on the floor plane, along its heading and
    to its left, heights and the foot velocities' vertical parts unchanged; and ``base_up`` and
    ``base_vel`` (the pelvis's tilt and velocity, an IMU's reading) join before the history.

    ``support_xy`` holds the support polygon's vertices counter-clockwise, valid ones first,
    padding zero; ``support_mask`` marks the valid ones. ``action_history`` holds the last
    ``history`` actions, newest first, each as 15 values in {-1, 0, 1} in the walking-joint
    order; before the first actions of an episode it holds zeros (keep).
    """
    return (
        ("joint_pos", 30),  # rad
        ("joint_vel", 30),  # rad/s
        ("joint_acc", 30),  # rad/s^2
        ("joint_torque", 30),  # N m, the servo's output after its effort limit
        ("com", 3),  # whole-body centre of mass (m)
        # Centre of pressure on the floor (x, y): the normal-force-weighted mean of the contact
        # points. With no force on the floor (airborne) it is the centre of mass's ground
        # projection, so it stays finite and near the body.
        ("cop", 2),
        ("support_xy", 2 * NUM_CORNERS),
        ("support_mask", NUM_CORNERS),
        ("foot_pos", 6),  # left (x, y, z), right (x, y, z): foot body origins (m)
        ("foot_vel", 6),  # their linear velocities (m/s)
        ("foot_contact", 2),  # 1 when the foot carries more than ``contact_force`` N
        ("goal_distance", 1),  # m, pelvis to goal on the ground
        ("goal_angle", 1),  # rad in (-pi, pi], from the pelvis heading to the goal, left positive
        ("fallen", 1),
        *(
            (
                ("base_up", 3),  # the world's up axis in the pelvis frame
                # the pelvis's velocity: linear (m/s) in the heading frame, angular (rad/s) in
                # its own frame (the free joint's)
                ("base_vel", 6),
            )
            if frame == "body"
            else ()
        ),
        ("action_history", actions.NUM_JOINTS * history),
    )


def slices_of(layout: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """The name of every slice of a state vector's ``(name, size)`` layout, with its position."""
    out, start = {}, 0
    for name, size in layout:
        out[name] = slice(start, start + size)
        start += size
    return out


def low_level_slices(history: int, frame: str = "world") -> dict[str, slice]:
    """The name of every slice of the low-level state vector, with its position."""
    return slices_of(low_level_layout(history, frame))


def low_level_size(history: int, frame: str = "world") -> int:
    return sum(size for _, size in low_level_layout(history, frame))


@dataclasses.dataclass(frozen=True)
class Sensors:
    """Static indices ``measure`` reads with (numpy, baked into the compiled program)."""

    qpos_adr: np.ndarray  # (30,) DRC order
    dof_adr: np.ndarray  # (30,)
    actuator_ids: np.ndarray  # (30,)
    pelvis_body: int
    torso_body: int
    foot_bodies: np.ndarray  # (2,)
    foot_root: np.ndarray  # (2,) the root body of each foot's tree (where cvel is expressed)
    contact_rows: np.ndarray  # (ncon, rows) efc rows of each contact slot's pyramid
    contact_foot: np.ndarray  # (ncon,) 0 left foot, 1 right foot, -1 neither


def make_sensors(mj_model: mujoco.MjModel, mjx_model: mjx.Model, atlas: Atlas) -> Sensors:
    """Finds the contact slots and constraint rows of the feet.

    MJX's contact list has a fixed size and order (one slot per candidate geom pair), so the slots
    of each foot and the rows of their friction pyramids are fixed for the model and read once.
    """
    if mj_model.opt.cone != mujoco.mjtCone.mjCONE_PYRAMIDAL:
        raise ValueError("the centre of pressure assumes pyramidal friction cones")
    if mj_model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or mj_model.jnt_dofadr[0] != 0:
        raise ValueError("the base velocity assumes the free joint's dofs come first")
    data = jax.jit(mjx.forward)(mjx_model, mjx.make_data(mjx_model))
    contact = data._impl.contact  # MJX's per-slot contact arrays (no public accessor in 3.17)
    geom1, geom2 = np.asarray(contact.geom1), np.asarray(contact.geom2)
    dims = np.asarray(contact.dim)
    if len(dims) and np.any(dims != dims[0]):
        raise ValueError("every floor contact must have the same condim")
    rows_per_contact = 1 if not len(dims) or dims[0] == 1 else 2 * (int(dims[0]) - 1)
    address = np.asarray(contact.efc_address)
    foot_geoms = atlas.foot_geoms.reshape(2, -1)  # the left foot's 6 spheres, the right's 6
    contact_foot = np.full(len(address), -1)
    for side in (0, 1):
        on_foot = np.isin(geom1, foot_geoms[side]) | np.isin(geom2, foot_geoms[side])
        contact_foot[on_foot] = side
    return Sensors(
        qpos_adr=atlas.qpos_adr,
        dof_adr=atlas.dof_adr,
        actuator_ids=atlas.actuator_ids,
        pelvis_body=atlas.pelvis_body,
        torso_body=atlas.torso_body,
        foot_bodies=atlas.foot_bodies,
        foot_root=mj_model.body_rootid[atlas.foot_bodies].copy(),
        contact_rows=address[:, None] + np.arange(rows_per_contact)[None, :],
        contact_foot=contact_foot,
    )


@struct.dataclass
class Features:
    """The physical quantities of one state, before packing (one env, no batch axis)."""

    joint_pos: jax.Array  # (30,)
    joint_vel: jax.Array  # (30,)
    joint_acc: jax.Array  # (30,)
    joint_torque: jax.Array  # (30,)
    com: jax.Array  # (3,)
    cop: jax.Array  # (2,)
    cop_valid: jax.Array  # () bool: some normal force on the floor
    support_xy: jax.Array  # (NUM_CORNERS, 2)
    support_mask: jax.Array  # (NUM_CORNERS,) bool
    corner_contact: jax.Array  # (NUM_CORNERS,) bool
    foot_pos: jax.Array  # (2, 3)
    foot_vel: jax.Array  # (2, 3)
    foot_force: jax.Array  # (2,) N, normal force under each foot
    foot_contact: jax.Array  # (2,) bool
    pelvis_pos: jax.Array  # (3,)
    pelvis_xmat: jax.Array  # (3, 3) the pelvis's orientation (body to world)
    base_vel: jax.Array  # (6,) the free joint's velocity: linear (world), angular (pelvis frame)
    torso_up_z: jax.Array  # () cosine of the torso's tilt from upright
    goal_distance: jax.Array  # ()
    goal_angle: jax.Array  # ()
    fallen: jax.Array  # () bool


def wrap_angle(angle: jax.Array) -> jax.Array:
    """Wraps to (-pi, pi]."""
    return jnp.pi - jnp.mod(jnp.pi - angle, 2 * jnp.pi)


def goal_geometry(
    pelvis_pos: jax.Array, pelvis_xmat: jax.Array, goal: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Ground distance from the pelvis to the goal, and the signed angle from the pelvis's heading
    (its x axis on the floor) to the goal direction, in (-pi, pi], positive to the left."""
    to_goal = goal - pelvis_pos[:2]
    heading = jnp.arctan2(pelvis_xmat[1, 0], pelvis_xmat[0, 0])
    angle = wrap_angle(jnp.arctan2(to_goal[1], to_goal[0]) - heading)
    return jnp.linalg.norm(to_goal), angle


def measure(
    sensors: Sensors,
    data: mjx.Data,
    goal: jax.Array,
    *,
    contact_height: float,
    contact_force: float,
    fall_pelvis_z: float,
    fall_cos_tilt: float,
) -> Features:
    """Reads one env's features from its (forward-computed) MJX data."""
    s = sensors
    com = data.subtree_com[0]  # the world body's subtree is the whole robot
    foot_pos = data.xpos[s.foot_bodies]
    foot_rot = data.xmat[s.foot_bodies]
    # cvel is (angular, linear) at the subtree centre of mass of the body's root; move the linear
    # part to the foot's origin, as mj_objectVelocity does.
    cvel = data.cvel[s.foot_bodies]
    lever = foot_pos - data.subtree_com[s.foot_root]
    foot_vel = cvel[:, 3:] + jnp.cross(cvel[:, :3], lever)

    contact = data._impl.contact
    # With pyramidal cones each contact's normal force is the sum of its pyramid-edge forces.
    normal = jnp.sum(data._impl.efc_force[s.contact_rows], axis=-1)
    normal = jnp.where(contact.dist <= 0.0, normal, 0.0)
    foot_force = jnp.stack([jnp.sum(jnp.where(s.contact_foot == i, normal, 0.0)) for i in (0, 1)])
    cop, cop_valid = geometry.centre_of_pressure(contact.pos, normal, com[:2])

    corners = geometry.sole_corners_world(foot_pos, foot_rot)
    support_xy, support_mask, corner_contact = geometry.support_polygon(corners, contact_height)

    pelvis_pos = data.xpos[s.pelvis_body]
    torso_up_z = data.xmat[s.torso_body, 2, 2]
    distance, angle = goal_geometry(pelvis_pos, data.xmat[s.pelvis_body], goal)
    fallen = (pelvis_pos[2] < fall_pelvis_z) | (torso_up_z < fall_cos_tilt)
    return Features(
        joint_pos=data.qpos[s.qpos_adr],
        joint_vel=data.qvel[s.dof_adr],
        joint_acc=data.qacc[s.dof_adr],
        joint_torque=data.actuator_force[s.actuator_ids],
        com=com,
        cop=cop,
        cop_valid=cop_valid,
        support_xy=support_xy,
        support_mask=support_mask,
        corner_contact=corner_contact,
        foot_pos=foot_pos,
        foot_vel=foot_vel,
        foot_force=foot_force,
        foot_contact=foot_force > contact_force,
        pelvis_pos=pelvis_pos,
        pelvis_xmat=data.xmat[s.pelvis_body],
        base_vel=data.qvel[:6],  # the free joint's dofs come first (``make_sensors`` checks)
        torso_up_z=torso_up_z,
        goal_distance=distance,
        goal_angle=angle,
        fallen=fallen,
    )


def in_body_frame(f: Features) -> Features:
    """``f`` with the CoM, the centre of pressure, the support polygon and the feet seen from the
    pelvis: on the floor plane, from the pelvis's ground point along its heading (x) and to its
    left (y); heights and vertical velocities as they were, the support polygon's padding still
    zero. The same robot anywhere on the floor, facing anywhere, then reads the same, as a
    robot's own sensors would; in world coordinates a policy trained near its start meets new
    inputs 5 m away (``benchmarks/RESULTS.md``, section 11)."""
    forward = f.pelvis_xmat[:2, 0] / jnp.maximum(jnp.linalg.norm(f.pelvis_xmat[:2, 0]), 1e-9)
    to_heading = jnp.stack([forward, jnp.stack([-forward[1], forward[0]])])  # rows: x, y axes

    def turn(v):  # (x, y) or (x, y, z) vectors: the floor-plane part turned, the height kept
        return jnp.concatenate([v[..., :2] @ to_heading.T, v[..., 2:]], axis=-1)

    def point(p):  # a point on the floor (x, y) or above it (x, y, z), from the pelvis
        return turn(p.at[..., :2].add(-f.pelvis_pos[:2]))

    return f.replace(
        com=point(f.com),
        cop=point(f.cop),
        support_xy=jnp.where(f.support_mask[:, None], point(f.support_xy), 0.0),
        foot_pos=point(f.foot_pos),
        foot_vel=turn(f.foot_vel),
        base_vel=jnp.concatenate([turn(f.base_vel[:3]), f.base_vel[3:]]),  # angular: own frame
    )


def low_level_observation(
    features: Features, action_history: jax.Array, frame: str = "world", goal_sight: float = 0.0
) -> jax.Array:
    """Packs the features and the (history, 15) past actions into the low-level state vector,
    its positions in ``frame`` (``low_level_layout``), the goal seen at most ``goal_sight`` m
    away (0: as far as it is; ``env.goal_sight``)."""
    f = in_body_frame(features) if frame == "body" else features
    if goal_sight > 0:
        f = f.replace(goal_distance=jnp.minimum(f.goal_distance, goal_sight))
    base = (f.pelvis_xmat[2], f.base_vel) if frame == "body" else ()
    parts = (
        f.joint_pos,
        f.joint_vel,
        f.joint_acc,
        f.joint_torque,
        f.com,
        f.cop,
        f.support_xy.reshape(-1),
        f.support_mask,
        f.foot_pos.reshape(-1),
        f.foot_vel.reshape(-1),
        f.foot_contact,
        f.goal_distance[None],
        f.goal_angle[None],
        f.fallen[None],
        *base,
        action_history.reshape(-1),
    )
    return jnp.concatenate([jnp.asarray(p, jnp.float32).reshape(-1) for p in parts])


#: The scaled state is clipped to this magnitude before it reaches the network.
OBS_CLIP = 5.0


def low_level_scale(effort_limit: np.ndarray, history: int, frame: str = "world") -> np.ndarray:
    """A fixed per-entry scale that brings the low-level state to O(1) for the network.

    The state mixes radians, metres within a 20 m square and torques of hundreds of N m. Each
    slice is divided by a typical magnitude: velocities by 10 rad/s, accelerations by 1000 rad/s^2,
    torques by each servo's effort limit, world positions by 10 m (half the goal square), foot
    velocities by 2 m/s, the goal distance by 10 m and the goal angle by pi. Flags, masks and past
    actions are already in [-1, 1]. A fixed scale, unlike a running normaliser, keeps a Q-value
    meaning the same thing from the first update to the last and needs no state to checkpoint.
    The trainer also clips the scaled state to [-OBS_CLIP, OBS_CLIP]: the light wrist and neck
    joints reach thousands of rad/s^2 for a moment after a reset or a fall, and one such input
    made plain SGD diverge within a few updates. In the body frame positions are within a
    metre of the pelvis and are left as they are; the pelvis's tilt is a unit vector, its
    velocity scaled as the feet's.
    """
    near = 1.0 if frame == "body" else 0.1
    per_slice = {
        "joint_pos": 1.0,
        "joint_vel": 0.1,
        "joint_acc": 0.001,
        "joint_torque": 1.0 / np.asarray(effort_limit, np.float64),
        "com": near,
        "cop": near,
        "support_xy": near,
        "support_mask": 1.0,
        "foot_pos": near,
        "foot_vel": 0.5,
        "foot_contact": 1.0,
        "goal_distance": 0.1,
        "goal_angle": 1.0 / np.pi,
        "fallen": 1.0,
        "base_up": 1.0,
        "base_vel": 0.5,
        "action_history": 1.0,
    }
    scale = np.ones(low_level_size(history, frame), np.float64)
    for name, part in low_level_slices(history, frame).items():
        scale[part] = per_slice[name]
    return scale.astype(np.float32)
