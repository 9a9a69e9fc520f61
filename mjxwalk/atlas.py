"""The Atlas model: loading for MuJoCo and MJX, the joint, body and site tables, and the numbers
copied from the model (the ``stand`` targets, the legs' geometry and masses, the footprint).

The MJCF lives in ``assets/atlas/`` (see the header of ``atlas.xml`` for what it simplifies). This
module is the one place that knows its names and numbers: every other module asks for indices
and constants here.

Two orders of the 30 joints matter:

- the DRC order (``JOINT_NAMES``), which is BDI's ``atlas_msgs/AtlasState`` order (back, neck, left
  leg, right leg, left arm, right arm). Actuators, and so ``data.ctrl``, follow it.
- MuJoCo's tree order, which ``qpos`` and ``qvel`` follow (back, neck, arms, legs).
  ``Atlas.qpos_adr`` and ``Atlas.dof_adr`` map the DRC order onto it.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
from mujoco import mjx

ASSET_DIR = Path(__file__).resolve().parent.parent / "assets" / "atlas"
SCENE_XML = ASSET_DIR / "scene.xml"

#: The 30 revolute joints in the DRC order (BDI's AtlasState message, v5 with the wry2 pair).
JOINT_NAMES: tuple[str, ...] = (
    ("back_bkz", "back_bky", "back_bkx", "neck_ry")
    + tuple(f"{side}_leg_{j}" for side in "lr" for j in ("hpz", "hpx", "hpy", "kny", "aky", "akx"))
    + tuple(
        f"{side}_arm_{j}"
        for side in "lr"
        for j in ("shz", "shx", "ely", "elx", "wry", "wrx", "wry2")
    )
)

#: The 15 joints the paper walks with (Sec. 2.1): both legs and the back. This is also the order of
#: the low-level action's 15 two-bit fields.
WALKING_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{side}_leg_{j}" for side in "lr" for j in ("hpz", "hpx", "hpy", "kny", "aky", "akx")
) + ("back_bkz", "back_bky", "back_bkx")

#: The other 15 joints (neck and arms), held at a nominal pose while walking.
HELD_JOINT_NAMES: tuple[str, ...] = tuple(n for n in JOINT_NAMES if n not in WALKING_JOINT_NAMES)

#: Each foot touches the floor through six small spheres (``atlas.xml``'s header says why), one
#: under each corner of its footprint, in the order of ``FOOT_CORNERS`` (counter-clockwise seen
#: from above, starting at the heel's right corner).
FOOT_CORNER_NAMES = ("heel_right", "sole_right", "toe_right", "toe_left", "sole_left", "heel_left")
#: The foot contact geoms: the left foot's six, then the right foot's.
FOOT_GEOM_NAMES: tuple[str, ...] = tuple(
    f"{side}_foot_{corner}" for side in "lr" for corner in FOOT_CORNER_NAMES
)

#: Bits of ``geom_contype``: feet touch the floor under both contact sets, the fall geometry only
#: under ``"full"``. The floor's conaffinity picks the set.
FOOT_CONTACT_BIT = 1
BODY_CONTACT_BIT = 2
VISUAL_GROUP = 2

ContactSet = Literal["full", "feet", "none"]
CONTACT_SETS: tuple[str, ...] = ("full", "feet", "none")

# --- Numbers copied from the model ---------------------------------------------------------------
# The step generator, the leg kinematics and the contact geometry use these constants (so that jit
# folds them) rather than a compiled model's arrays; the tests check each copy against the model.

#: The ``stand`` keyframe's servo targets in the DRC order (assets/atlas/scene.xml); the test
#: suite checks this copy against the compiled model.
STAND_CTRL = np.array(
    [0.0, 0.0, 0.0, 0.0]
    + [0.0, 0.0, -0.163, 0.4, -0.237, 0.0] * 2
    + [0.0, -1.3, 0.0, 0.3, 0.0, 0.0, 0.0]
    + [0.0, 1.3, 0.0, -0.3, 0.0, 0.0, 0.0]
)
#: The left and right leg's six joints (hpz, hpx, hpy, kny, aky, akx) within the DRC order.
LEFT_LEG = slice(JOINT_NAMES.index("l_leg_hpz"), JOINT_NAMES.index("l_leg_akx") + 1)
RIGHT_LEG = slice(JOINT_NAMES.index("r_leg_hpz"), JOINT_NAMES.index("r_leg_akx") + 1)

#: Everything but the two legs (pelvis, back, torso, head, arms) at the stand pose: mass (kg) and
#: CoM in the pelvis frame. Computed with MuJoCo from atlas.xml at the stand keyframe; checked by
#: the tests.
UPPER_MASS = 138.02824
UPPER_COM = np.array([-0.00691477, 0.00130678, 0.42486329])

#: Sole centre (the ``*_sole`` site, the middle of the footprint) relative to the ankle point.
SOLE_CENTRE_X = 0.041

# Geometry of the left leg, from assets/atlas/atlas.xml (the right leg mirrors y); the chain is
# drawn in ``mjxwalk.env.leg_ik``'s docstring.
HIP_Y = 0.089  # l_uglut pos: the hpz / hpx point
HIP_PITCH_OFFSET = (0.05, 0.0225, -0.066)  # l_uleg pos: hpy's anchor relative to the hip point
THIGH = (-0.05, 0.0, -0.374)  # l_lleg pos: the knee relative to hpy's anchor
SHIN = (0.0, 0.0, -0.422)  # l_talus pos: the ankle relative to the knee

# Link masses (kg) and centres of mass in each link's own frame (left leg; y mirrors), in chain
# order: uglut, lglut, uleg, lleg, talus, foot. MuJoCo's body_mass and body_ipos.
LINK_NAMES = ("uglut", "lglut", "uleg", "lleg", "talus", "foot")
LINK_MASS = np.array([1.959, 0.898, 8.204, 4.515, 0.125, 2.41])
LINK_COM = np.array(
    [
        [0.00529262, -0.00344732, 0.00313046],
        [0.0133341, 0.0170484, -0.0312052],
        [0.0, 0.0, -0.21],
        [0.001, 0.0, -0.187],
        [0.0, 0.0, 0.0],
        [0.027, 0.0, -0.067],
    ]
)

# The foot's footprint, from assets/atlas/atlas.xml, body l_foot (r_foot is identical). Each foot
# touches the floor through six spheres (class "foot", radius 5 mm), one under each corner of the
# reference's two foot boxes (now visual only), centred on the corner's x, y and one radius above
# the box bottom, so each sphere's lowest point is exactly one of the corners below:
#   sole box: half sizes (0.1135, 0.0669435, 0.025) at pos (0.023, 0, -0.049119)
#     -> x in [0.023 - 0.1135, 0.023 + 0.1135] = [-0.0905, 0.1365], y in +-0.0669435,
#        bottom face z = -0.049119 - 0.025 = -0.074119.
#   toe plate: half sizes (0.05, 0.04, 0.01) at pos (0.1225, 0, -0.0641)
#     -> x in [0.0725, 0.1725], y in +-0.04, bottom face z = -0.0641 - 0.01 = -0.0741.
# The toe plate's back corners (x = 0.0725) lie inside the sole's rectangle and have no sphere, so
# the footprint's hull has six corners, and they are the contact points (``FOOT_GEOM_NAMES`` lists
# the spheres in this order). The toe's bottom is 19 um above the sole's; each corner keeps its own
# box's bottom z rather than rounding both to one plane (the difference is far below any contact
# threshold). The order walks the footprint counter-clockwise seen from above.
_SOLE_Z = -0.049119 - 0.025
_TOE_Z = -0.0641 - 0.01
#: The footprint's corners in the foot body's frame (m), ``FOOT_CORNER_NAMES`` order.
FOOT_CORNERS = np.array(
    [
        [-0.0905, -0.0669435, _SOLE_Z],  # heel, right side
        [0.1365, -0.0669435, _SOLE_Z],  # sole front, right side
        [0.1725, -0.04, _TOE_Z],  # toe tip, right side
        [0.1725, 0.04, _TOE_Z],  # toe tip, left side
        [0.1365, 0.0669435, _SOLE_Z],  # sole front, left side
        [-0.0905, 0.0669435, _SOLE_Z],  # heel, left side
    ]
)
NUM_FOOT_CORNERS = FOOT_CORNERS.shape[0]


def _mj_id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    idx = mujoco.mj_name2id(model, obj, name)
    if idx < 0:
        raise KeyError(f"the Atlas model has no {obj.name.removeprefix('mjOBJ_').lower()} {name!r}")
    return idx


def load_spec(contacts: ContactSet = "full", visual: bool = True) -> mujoco.MjSpec:
    """Reads ``scene.xml`` into an editable spec.

    Args:
      contacts: which geoms touch the floor: ``"full"`` (feet and fall geometry), ``"feet"``
        (the foot contact spheres only) or ``"none"`` (no contacts at all; for profiling).
      visual: keep the visual-only geoms. MJX computes the pose of every geom on every step, so the
        models that MJX steps are built without them; qpos, qvel and ctrl layouts are unchanged.

    Returns:
      The spec, ready for ``compile()``.
    """
    if contacts not in CONTACT_SETS:
        raise ValueError(f"contacts must be one of {CONTACT_SETS}, got {contacts!r}")
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    floor = spec.geom("floor")
    if contacts == "feet":
        floor.conaffinity = FOOT_CONTACT_BIT
    elif contacts == "none":
        floor.conaffinity = 0
    if not visual:
        for geom in list(spec.geoms):
            if geom.group == VISUAL_GROUP and geom.contype == 0 and geom.conaffinity == 0:
                spec.delete(geom)
    return spec


def load_model(contacts: ContactSet = "full", visual: bool = True) -> mujoco.MjModel:
    """Compiles the Atlas scene for MuJoCo (see ``load_spec`` for the arguments)."""
    return load_spec(contacts=contacts, visual=visual).compile()


def load_mjx_model(contacts: ContactSet = "full", impl: str = "jax"):
    """Compiles the scene without visual geoms and puts it on the default JAX device.

    Args:
      contacts: see ``load_spec``.
      impl: the MJX implementation, ``"jax"`` or ``"warp"`` (``config.sim.impl``). Always
        given: left to MJX, the choice would follow its environment variables on a GPU.

    Returns:
      ``(mj_model, mjx_model)``: the host model the MJX one was built from, and the MJX model.
    """
    mj_model = load_model(contacts=contacts, visual=False)
    return mj_model, mjx.put_model(mj_model, impl=impl)


@dataclasses.dataclass(frozen=True)
class Atlas:
    """Index tables of one compiled Atlas model, as numpy arrays (static under ``jit``).

    Every per-joint array is in the DRC order of ``JOINT_NAMES`` unless its name says ``walking``,
    in which case it is in the order of ``WALKING_JOINT_NAMES``.
    """

    joint_ids: np.ndarray  # (30,) MuJoCo joint ids
    qpos_adr: np.ndarray  # (30,) index of each joint's angle in qpos
    dof_adr: np.ndarray  # (30,) index of each joint's velocity in qvel
    actuator_ids: np.ndarray  # (30,) the servo of each joint (equal to arange(30))
    joint_range: np.ndarray  # (30, 2) lower, upper (rad)
    effort_limit: np.ndarray  # (30,) N m
    walking: np.ndarray  # (15,) positions of the walking joints within the DRC order
    held: np.ndarray  # (15,) positions of the neck and arm joints within the DRC order
    pelvis_body: int
    torso_body: int
    foot_bodies: np.ndarray  # (2,) left, right
    pelvis_site: int
    torso_site: int
    sole_sites: np.ndarray  # (2,) left, right: centre of each footprint, on the sole
    foot_geoms: np.ndarray  # (12,) contact spheres: left foot's 6, right's 6 (FOOT_GEOM_NAMES)
    floor_geom: int
    stand_key: int
    stand_qpos: np.ndarray  # (nq,)
    stand_ctrl: np.ndarray  # (30,) DRC order


def describe(model: mujoco.MjModel) -> Atlas:
    """Builds the index tables for a compiled Atlas scene, checking the model's structure."""
    obj = mujoco.mjtObj
    joint_ids = np.array([_mj_id(model, obj.mjOBJ_JOINT, n) for n in JOINT_NAMES])
    if np.any(model.jnt_type[joint_ids] != mujoco.mjtJoint.mjJNT_HINGE):
        raise ValueError("every Atlas joint must be a hinge")
    actuator_ids = np.array([_mj_id(model, obj.mjOBJ_ACTUATOR, n) for n in JOINT_NAMES])
    if np.any(model.actuator_trnid[actuator_ids, 0] != joint_ids):
        raise ValueError("each actuator must drive the joint of the same name")
    key = _mj_id(model, obj.mjOBJ_KEY, "stand")
    return Atlas(
        joint_ids=joint_ids,
        qpos_adr=model.jnt_qposadr[joint_ids].copy(),
        dof_adr=model.jnt_dofadr[joint_ids].copy(),
        actuator_ids=actuator_ids,
        joint_range=model.jnt_range[joint_ids].copy(),
        effort_limit=model.jnt_actfrcrange[joint_ids, 1].copy(),
        walking=np.array([JOINT_NAMES.index(n) for n in WALKING_JOINT_NAMES]),
        held=np.array([JOINT_NAMES.index(n) for n in HELD_JOINT_NAMES]),
        pelvis_body=_mj_id(model, obj.mjOBJ_BODY, "pelvis"),
        torso_body=_mj_id(model, obj.mjOBJ_BODY, "utorso"),
        foot_bodies=np.array([_mj_id(model, obj.mjOBJ_BODY, f"{s}_foot") for s in "lr"]),
        pelvis_site=_mj_id(model, obj.mjOBJ_SITE, "pelvis"),
        torso_site=_mj_id(model, obj.mjOBJ_SITE, "utorso"),
        sole_sites=np.array([_mj_id(model, obj.mjOBJ_SITE, f"{s}_sole") for s in "lr"]),
        foot_geoms=np.array([_mj_id(model, obj.mjOBJ_GEOM, n) for n in FOOT_GEOM_NAMES]),
        floor_geom=_mj_id(model, obj.mjOBJ_GEOM, "floor"),
        stand_key=key,
        stand_qpos=model.key_qpos[key].copy(),
        stand_ctrl=model.key_ctrl[key][actuator_ids].copy(),
    )


def humanoid_xml() -> Path:
    """The classic MJX humanoid shipped inside the mujoco-mjx wheel (a speed reference)."""
    path = Path(os.path.dirname(mjx.__file__)) / "test_data" / "humanoid" / "humanoid.xml"
    if not path.exists():
        raise FileNotFoundError(f"the mujoco-mjx wheel has no humanoid model at {path}")
    return path
