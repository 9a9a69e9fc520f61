"""The Atlas model: loading for MuJoCo and MJX, and the joint, body and site tables.

The MJCF lives in ``assets/atlas/`` (see the header of ``atlas.xml`` for what it simplifies). This
module is the one place that knows its names: every other module asks for indices here.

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
#: under each corner of its footprint, in the order of ``mjxwalk.env.geometry.FOOT_CORNERS``
#: (counter-clockwise seen from above, starting at the heel's right corner).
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


def load_mjx_model(contacts: ContactSet = "full", impl: str | None = None):
    """Compiles the scene without visual geoms and puts it on the default JAX device.

    Returns:
      ``(mj_model, mjx_model)``: the host model the MJX one was built from, and the MJX model.
    """
    from mujoco import mjx  # imported here so that host-only users need no JAX set-up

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
    from mujoco import mjx

    path = Path(os.path.dirname(mjx.__file__)) / "test_data" / "humanoid" / "humanoid.xml"
    if not path.exists():
        raise FileNotFoundError(f"the mujoco-mjx wheel has no humanoid model at {path}")
    return path
