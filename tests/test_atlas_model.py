"""The Atlas MJCF against the DRC Atlas v5 reference figures (FIGURES.md, DRCSim's URDF)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjxwalk import atlas

# (lower, upper, effort) of every joint, in the DRC order, transcribed from the reference table.
REFERENCE = {
    "back_bkz": (-0.663225, 0.663225, 106),
    "back_bky": (-0.219388, 0.538783, 445),
    "back_bkx": (-0.523599, 0.523599, 300),
    "neck_ry": (-0.602139, 1.14319, 25),
    "l_leg_hpz": (-0.174358, 0.786794, 275),
    "l_leg_hpx": (-0.523599, 0.523599, 530),
    "l_leg_hpy": (-1.61234, 0.65764, 840),
    "l_leg_kny": (0.0, 2.35637, 890),
    "l_leg_aky": (-1.0, 0.7, 740),
    "l_leg_akx": (-0.8, 0.8, 360),
    "r_leg_hpz": (-0.786794, 0.174358, 275),
    "r_leg_hpx": (-0.523599, 0.523599, 530),
    "r_leg_hpy": (-1.61234, 0.65764, 840),
    "r_leg_kny": (0.0, 2.35637, 890),
    "r_leg_aky": (-1.0, 0.7, 740),
    "r_leg_akx": (-0.8, 0.8, 360),
    "l_arm_shz": (-1.5708, 0.785398, 87),
    "l_arm_shx": (-1.5708, 1.5708, 99),
    "l_arm_ely": (0.0, 3.14159, 63),
    "l_arm_elx": (0.0, 2.35619, 112),
    "l_arm_wry": (-3.011, 3.011, 25),
    "l_arm_wrx": (-1.7628, 1.7628, 25),
    "l_arm_wry2": (-2.9671, 2.9671, 25),
    "r_arm_shz": (-0.785398, 1.5708, 87),
    "r_arm_shx": (-1.5708, 1.5708, 99),
    "r_arm_ely": (0.0, 3.14159, 63),
    "r_arm_elx": (-2.35619, 0.0, 112),
    "r_arm_wry": (-3.011, 3.011, 25),
    "r_arm_wrx": (-1.7628, 1.7628, 25),
    "r_arm_wry2": (-2.9671, 2.9671, 25),
}

# World axis and anchor (pelvis frame, q = 0) of a few joints from the reference table, the left
# wry2 with the +y sign fix.
REFERENCE_ANCHORS = {
    "back_bkx": ((1, 0, 0), (-0.0125, 0, 0.212)),
    "neck_ry": ((0, 1, 0), (0.2421, 0, 0.8335)),
    "l_leg_hpy": ((0, 1, 0), (0.05, 0.1115, -0.066)),
    "r_leg_kny": ((0, 1, 0), (0, -0.1115, -0.44)),
    "l_leg_akx": ((1, 0, 0), (0, 0.1115, -0.862)),
    "l_arm_shx": ((1, 0, 0), (0.1281, 0.3356, 0.4446)),
    "r_arm_elx": ((1, 0, 0), (0.1281, -0.6416, 0.4378)),
    "l_arm_wry2": ((0, 1, 0), (0.1281, 0.94115, 0.42859)),
    "r_arm_wry2": ((0, 1, 0), (0.1281, -0.94115, 0.42859)),
}


def test_loads_in_mujoco_and_mjx(mj_model, mjx_model):
    assert (mj_model.nq, mj_model.nv, mj_model.nu) == (37, 36, 30)
    assert mjx_model.nq == 37 and mjx_model.nu == 30
    assert mj_model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE


def test_thirty_hinges_with_drc_names_in_drc_order(mj_model, atlas_tables):
    assert tuple(REFERENCE) == atlas.JOINT_NAMES
    hinge_names = [
        mj_model.joint(i).name
        for i in range(mj_model.njnt)
        if mj_model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    assert sorted(hinge_names) == sorted(REFERENCE)
    # Actuators (and so ctrl) follow the DRC order, each driving its own joint.
    assert [mj_model.actuator(i).name for i in range(mj_model.nu)] == list(REFERENCE)
    np.testing.assert_array_equal(atlas_tables.actuator_ids, np.arange(30))
    for i, name in enumerate(atlas.JOINT_NAMES):
        assert mj_model.joint(int(atlas_tables.joint_ids[i])).name == name
        assert atlas_tables.qpos_adr[i] == mj_model.jnt_qposadr[mj_model.joint(name).id]


def test_walking_joints_are_legs_and_back():
    assert len(atlas.WALKING_JOINT_NAMES) == 15
    assert set(atlas.WALKING_JOINT_NAMES) == {
        n for n in REFERENCE if "_leg_" in n or n.startswith("back_")
    }
    assert set(atlas.HELD_JOINT_NAMES) == {n for n in REFERENCE if "_arm_" in n or n == "neck_ry"}


def test_joint_ranges_and_effort_limits_equal_reference(atlas_tables):
    ref = np.array(list(REFERENCE.values()))
    np.testing.assert_allclose(atlas_tables.joint_range, ref[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(atlas_tables.effort_limit, ref[:, 2], rtol=0, atol=1e-9)


def test_total_mass_is_within_one_percent_of_reference(mj_model):
    total = mujoco.mj_getTotalmass(mj_model)
    assert abs(total - 174.25) / 174.25 < 0.01
    # The URDF's links sum to 172.83 kg without the head (1.41984 kg): both must be there.
    assert total == pytest.approx(174.25024, abs=1e-3)
    assert mj_model.body("head").mass[0] == pytest.approx(1.41984)
    assert mj_model.body("utorso").mass[0] == pytest.approx(84.609)  # SA cameras fused in


def test_axes_and_anchors_match_reference_at_zero_pose(mj_model):
    data = mujoco.MjData(mj_model)
    mujoco.mj_kinematics(mj_model, data)
    pelvis = data.xpos[mj_model.body("pelvis").id]
    for name, (axis, anchor) in REFERENCE_ANCHORS.items():
        j = mj_model.joint(name).id
        np.testing.assert_allclose(data.xaxis[j], axis, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(data.xanchor[j] - pelvis, anchor, atol=1e-6, err_msg=name)


def test_visual_geoms_are_stripped_for_mjx_without_changing_layout():
    full = atlas.load_model(visual=True)
    bare = atlas.load_model(visual=False)
    assert bare.ngeom < full.ngeom
    assert not np.any(bare.geom_group == atlas.VISUAL_GROUP)
    assert (bare.nq, bare.nv, bare.nu, bare.nbody) == (full.nq, full.nv, full.nu, full.nbody)
    collides = (full.geom_contype | full.geom_conaffinity) != 0
    assert int(collides.sum()) == bare.ngeom  # every collision geom (and the floor) survives


def test_contact_sets_choose_what_the_floor_touches():
    floor = {c: atlas.load_model(contacts=c, visual=False) for c in atlas.CONTACT_SETS}
    fid = floor["full"].geom("floor").id
    assert floor["full"].geom_conaffinity[fid] == atlas.FOOT_CONTACT_BIT | atlas.BODY_CONTACT_BIT
    assert floor["feet"].geom_conaffinity[fid] == atlas.FOOT_CONTACT_BIT
    assert floor["none"].geom_conaffinity[fid] == 0
    m = floor["full"]
    feet = [m.geom(n).id for n in atlas.FOOT_GEOM_NAMES]
    assert all(m.geom_contype[g] == atlas.FOOT_CONTACT_BIT for g in feet)
    # No self-collision: no robot geom has a conaffinity bit.
    robot = [g for g in range(m.ngeom) if g != fid]
    assert not np.any(m.geom_conaffinity[robot])
    with pytest.raises(ValueError, match="contacts must be one of"):
        atlas.load_spec(contacts="some")


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain, counter-clockwise."""
    pts = sorted(map(tuple, points))

    def half(seq):
        out = []
        for p in seq:
            while (
                len(out) >= 2
                and _cross2(np.subtract(out[-1], out[-2]), np.subtract(p, out[-2])) <= 0
            ):
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(pts[::-1]))


def test_stand_keyframe_puts_com_inside_support_polygon(mj_model, atlas_tables):
    data = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, data, atlas_tables.stand_key)
    mujoco.mj_forward(mj_model, data)
    # The feet touch the floor through corner spheres: each one's lowest point is a sole corner.
    g = atlas_tables.foot_geoms
    assert np.all(mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE)
    corners = data.geom_xpos[g] - np.array([0.0, 0.0, 1.0]) * mj_model.geom_size[g, :1]
    # Feet flat on the floor: every sole corner within 2 mm of z = 0.
    assert np.all(np.abs(corners[:, 2]) < 2e-3), corners[:, 2]
    hull = _convex_hull(corners[:, :2])
    com = data.subtree_com[atlas_tables.pelvis_body][:2]
    edges = np.roll(hull, -1, axis=0) - hull
    margins = _cross2(edges, com - hull) / np.linalg.norm(edges, axis=1)
    assert np.all(margins > 0.03), margins  # at least 3 cm inside every edge
    # The servo targets are the keyframe's joint angles.
    np.testing.assert_allclose(
        atlas_tables.stand_ctrl, data.qpos[atlas_tables.qpos_adr], atol=1e-12
    )


def test_feet_touch_through_spheres_at_the_footprint_corners(mj_model, atlas_tables):
    """Each foot's contact spheres hang one radius below the foot-frame ``FOOT_CORNERS``, in that
    order, so the support polygon and the contact points agree; the boxes are visual only."""
    g = atlas_tables.foot_geoms.reshape(2, -1)
    assert g.shape == (2, atlas.NUM_FOOT_CORNERS)
    for side, foot in enumerate(atlas_tables.foot_bodies):
        assert np.all(mj_model.geom_bodyid[g[side]] == foot)
        assert np.all(mj_model.geom_type[g[side]] == mujoco.mjtGeom.mjGEOM_SPHERE)
        radius = mj_model.geom_size[g[side], 0]
        assert np.all((radius > 0.001) & (radius < 0.01))
        bottom = mj_model.geom_pos[g[side]] - radius[:, None] * np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(bottom, atlas.FOOT_CORNERS, atol=1e-9)
        # Nothing else on the foot collides (the reference's boxes stay only as visual geoms).
        on_foot = np.flatnonzero(mj_model.geom_bodyid == foot)
        colliding = on_foot[mj_model.geom_contype[on_foot] != 0]
        assert sorted(colliding) == sorted(g[side])
