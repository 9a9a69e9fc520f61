"""The step generator and its leg kinematics: pure-math checks against MuJoCo, and MJX rollouts.

The kinematics, the plan and the action mapping are checked without MJX (cheap). One compiled
program runs every MJX check: 12 random legal sequences of six actions from jittered stand states
(rows 0-5 start with each of the six actions), a ``jax.vmap`` over the sequences of a
``jax.lax.scan`` of ``stepgen.rollout_action`` over their actions. It asserts the weight shift
that starts every footstep, that no sequence falls, that a forward step pair advances the pelvis
by ``step_length`` (+-20%) and that every turn, from the stand or after any other action, turns
it by ``turn_angle`` (+-3 degrees; planned ``turn_creep`` less, for the feet's creep). Twelve
sequences, not twenty, to keep this file near 90 s on a 2-core CPU; ``benchmarks/stepgen_actions.py
--random 20`` runs more. docs/step-generator.md has the measurements.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxwalk import atlas
from mjxwalk.env import leg_ik, stepgen

LEFT, RIGHT = 1.0, -1.0
LEGS = ((LEFT, atlas.LEFT_LEG, "l"), (RIGHT, atlas.RIGHT_LEG, "r"))


def _body(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


def _leg_pose_in_pelvis(mj_model, atlas_tables, q, leg, prefix):
    """MuJoCo's foot pose and leg CoM (pelvis frame) with one leg at angles ``q``."""
    data = mujoco.MjData(mj_model)
    data.qpos[:] = atlas_tables.stand_qpos
    data.qpos[atlas_tables.qpos_adr[leg]] = q
    mujoco.mj_kinematics(mj_model, data)
    r0 = data.xmat[atlas_tables.pelvis_body].reshape(3, 3)
    p0 = data.xpos[atlas_tables.pelvis_body]
    foot = _body(mj_model, f"{prefix}_foot")
    ids = [_body(mj_model, f"{prefix}_{link}") for link in atlas.LINK_NAMES]
    mass = mj_model.body_mass[ids]
    com = mass @ data.xipos[ids] / mass.sum()
    return (
        r0.T @ (data.xpos[foot] - p0),
        r0.T @ data.xmat[foot].reshape(3, 3),
        mass.sum(),
        r0.T @ (com - p0),
    )


def _random_leg_angles(rng, n):
    q = rng.uniform(-0.35, 0.35, (n, 6))
    q[:, 2] = rng.uniform(-1.0, 0.3, n)  # hip pitch
    # Knee bent past the straight-leg angle (~0.13 rad): the branch inverse() returns.
    q[:, 3] = rng.uniform(0.2, 1.6, n)
    return q


# --- leg kinematics ---------------------------------------------------------------------------


def test_forward_kinematics_and_leg_com_match_mujoco(mj_model, atlas_tables):
    rng = np.random.default_rng(0)
    for side, leg, prefix in LEGS:
        for q in _random_leg_angles(rng, 8):
            pos, rot, mass, com = _leg_pose_in_pelvis(mj_model, atlas_tables, q, leg, prefix)
            ik_pos, ik_rot = leg_ik.forward(jnp.asarray(q, jnp.float32), side)
            ik_mass, ik_com = leg_ik.leg_com(jnp.asarray(q, jnp.float32), side)
            np.testing.assert_allclose(ik_pos, pos, atol=1e-5)
            np.testing.assert_allclose(ik_rot, rot, atol=1e-5)
            np.testing.assert_allclose(ik_com, com, atol=1e-5)
            assert float(ik_mass) == pytest.approx(mass, rel=1e-6)


def test_inverse_kinematics_round_trip():
    rng = np.random.default_rng(1)
    inverse = jax.jit(jax.vmap(leg_ik.inverse, in_axes=(0, 0, None)))
    forward = jax.jit(jax.vmap(leg_ik.forward, in_axes=(0, None)))
    for side in (LEFT, RIGHT):
        q = _random_leg_angles(rng, 64)
        q[:, 4] = -(q[:, 2] + q[:, 3])  # a flat foot: the pitch chain cancels
        q[:, 5] = -q[:, 1]  # and the ankle undoes the hip roll
        pos, rot = forward(jnp.asarray(q, jnp.float32), side)
        yaw = jnp.arctan2(rot[:, 1, 0], rot[:, 0, 0])
        # float32: the arccos near a stretched knee costs a few 1e-5 rad.
        np.testing.assert_allclose(inverse(pos, yaw, side), q, atol=2e-4)


def test_stand_constants_match_the_compiled_model(mj_model, atlas_tables):
    np.testing.assert_array_equal(atlas_tables.stand_ctrl, atlas.STAND_CTRL)
    data = mujoco.MjData(mj_model)
    data.qpos[:] = atlas_tables.stand_qpos
    mujoco.mj_kinematics(mj_model, data)
    legs = {_body(mj_model, f"{s}_{link}") for s in "lr" for link in atlas.LINK_NAMES}
    upper = [b for b in range(1, mj_model.nbody) if b not in legs]
    mass = mj_model.body_mass[upper]
    r0 = data.xmat[atlas_tables.pelvis_body].reshape(3, 3)
    com = r0.T @ (mass @ data.xipos[upper] / mass.sum() - data.xpos[atlas_tables.pelvis_body])
    assert mass.sum() == pytest.approx(atlas.UPPER_MASS, rel=1e-6)
    np.testing.assert_allclose(com, atlas.UPPER_COM, atol=1e-6)
    sole = data.site_xpos[atlas_tables.sole_sites[0]] - data.xpos[atlas_tables.foot_bodies[0]]
    assert sole[0] == pytest.approx(atlas.SOLE_CENTRE_X, abs=1e-6)
    width = np.diff(data.xpos[atlas_tables.foot_bodies, 1])[0]
    assert -width == pytest.approx(stepgen.GaitParams().stance_width, abs=1e-6)
    # The stand pose counts as uncrouched.
    feet_z = data.xpos[atlas_tables.foot_bodies, 2]
    crouch = stepgen.measured_crouch(
        stepgen.GaitParams(), data.xpos[atlas_tables.pelvis_body, 2], feet_z
    )
    assert abs(float(crouch)) < 1e-3


# --- the open-loop plan -----------------------------------------------------------------------

PARAMS = stepgen.GaitParams()
DT = 0.005
_targets_at = jax.jit(stepgen.targets_at)  # one compile serves every request and time


def _footsteps():
    """Every footstep the six actions use, by name."""
    steps = {f"action {a}": stepgen.paper_request(PARAMS, a) for a in range(4)}
    for action, direction in ((4, 1.0), (5, -1.0)):
        pair = stepgen.turn_requests(PARAMS, direction)
        for k in range(2):
            steps[f"action {action} step {k}"] = jax.tree.map(lambda x, k=k: x[k], pair)
    return steps


def _relative_feet(ctrl, swing):
    """Swing-foot ankle relative to the stance ankle (stance-foot frame) and relative yaw, by
    forward kinematics of a target vector."""
    left, left_rot = leg_ik.forward(ctrl[atlas.LEFT_LEG], LEFT)
    right, right_rot = leg_ik.forward(ctrl[atlas.RIGHT_LEG], RIGHT)
    (sw, sw_rot), (st, st_rot) = ((left, left_rot), (right, right_rot))[:: 1 if swing == 0 else -1]
    yaw = lambda r: np.arctan2(r[1, 0], r[0, 0])  # noqa: E731
    stance_yaw = yaw(np.asarray(st_rot))
    c, s = np.cos(stance_yaw), np.sin(stance_yaw)
    rel = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ np.asarray(sw - st)
    return rel, yaw(np.asarray(sw_rot)) - stance_yaw


def test_targets_at_start_are_the_stand_pose():
    for action in (0, 1):
        ctrl = _targets_at(PARAMS, stepgen.paper_request(PARAMS, action), 0.0)
        np.testing.assert_allclose(ctrl, atlas.STAND_CTRL, atol=1e-5)
    first_turn = jax.tree.map(lambda x: x[0], stepgen.turn_requests(PARAMS, 1.0))
    np.testing.assert_allclose(_targets_at(PARAMS, first_turn, 0.0), atlas.STAND_CTRL, atol=1e-5)


def test_targets_put_the_swing_foot_where_the_plan_says():
    t_swing = PARAMS.shift + PARAMS.lift + 0.5 * PARAMS.swing
    for name, request in _footsteps().items():
        swing = int(request.swing)
        home_y = PARAMS.stance_width * (1 if swing == 0 else -1)
        end = np.asarray(request.start + request.step)
        rel, yaw = _relative_feet(_targets_at(PARAMS, request, PARAMS.duration), swing)
        np.testing.assert_allclose(rel, [end[0], home_y + end[1], 0.0], atol=1e-4, err_msg=name)
        assert yaw == pytest.approx(end[2], abs=1e-4), name
        # Mid-swing the sole is step_height (plus the unloading lift) up.
        rel, _ = _relative_feet(_targets_at(PARAMS, request, t_swing), swing)
        assert rel[2] == pytest.approx(PARAMS.step_height + PARAMS.unload_lift, abs=1e-4), name


def test_planned_com_sits_over_the_stance_sole_in_single_support():
    lift_off = PARAMS.shift
    touch_down = PARAMS.shift + PARAMS.lift + PARAMS.swing + PARAMS.place
    times = jnp.linspace(lift_off, touch_down, 25)
    for name, request in _footsteps().items():
        com = np.asarray(
            jax.vmap(stepgen.planned_com, in_axes=(None, None, 0))(PARAMS, request, times)
        )
        inward = PARAMS.com_inset * (1 if int(request.swing) == 0 else -1)
        np.testing.assert_allclose(com[:, 0], atlas.SOLE_CENTRE_X + PARAMS.com_forward, atol=1e-6)
        np.testing.assert_allclose(com[:, 1], inward, atol=1e-6, err_msg=name)
        # ... which is well inside the sole box (0.227 m x 0.134 m, centred on SOLE_CENTRE_X).
        assert abs(inward) < 0.067 - 0.03


def test_trajectory_is_smooth_and_within_joint_ranges(atlas_tables):
    for name, request in _footsteps().items():
        traj = np.asarray(stepgen.trajectory(PARAMS, request, DT))
        assert traj.shape == (stepgen.num_samples(PARAMS, DT), 30)
        assert np.isfinite(traj).all()
        # The largest step seen is ~0.011 rad per 5 ms (hip pitch in mid-swing); a jump in the
        # plan (a phase boundary, a branch switch in the IK) would be far larger.
        assert np.abs(np.diff(traj, axis=0)).max() < 0.02, name
        lo, hi = atlas_tables.joint_range.T
        assert (traj >= lo - 1e-6).all() and (traj <= hi + 1e-6).all(), name


def test_action_mapping_follows_the_paper():
    assert stepgen.action_steps(PARAMS, DT) == 2 * round(PARAMS.duration / DT)
    for action in range(6):
        requests, two = stepgen.action_requests(PARAMS, action, crouch_start=0.25)
        assert bool(two) == (action >= 4)
        assert float(requests.crouch[0, 0]) == 0.25  # the measured start crouch
        assert np.all(np.asarray(requests.crouch)[:, 1] == 1.0)  # every action ends crouched
        swings = np.asarray(requests.swing)
        step = np.asarray(requests.step)
        if action < 4:
            assert swings[0] == action % 2  # 0/2 move the left foot, 1/3 the right
            assert step[0] == pytest.approx([PARAMS.step_length, 0.0, 0.0])
            start_x = -PARAMS.step_length if action >= 2 else 0.0
            assert float(requests.start[0, 0]) == pytest.approx(start_x)
        else:
            sign = 1.0 if action == 4 else -1.0
            assert swings.tolist() == ([0, 1] if action == 4 else [1, 0])  # lead with that side
            # Planned turn_creep short of turn_angle: the feet creep the rest in MJX.
            planned = PARAMS.turn_angle - PARAMS.turn_creep
            assert PARAMS.turn_creep == pytest.approx(math.radians(1.2))
            assert step[0, 2] == pytest.approx(sign * planned)
            # The second foot ends at its home beside the turned first one, turned alike.
            np.testing.assert_allclose(requests.start[1] + requests.step[1], 0.0, atol=1e-6)
            assert float(requests.start[1, 2]) == pytest.approx(-sign * planned)


# --- MJX ---------------------------------------------------------------------------------------

#: Random legal sequences of six actions, one per robot (never the same leg twice in a row: a
#: stepping action 0-3 right after one of the same leg, 0/2 left, 1/3 right, is illegal). Rows 0-5
#: start with actions 0-5 from the stand; rows 0 and 1 open with a forward step pair (0 then 3,
#: 1 then 2).
N_SEQUENCES, SEQUENCE_LENGTH = 12, 6


def _legal(a: int, b: int) -> bool:
    return not (a < 4 and b < 4 and a % 2 == b % 2)


def _sequences() -> np.ndarray:
    rng = np.random.default_rng(5)
    rows = []
    for i in range(N_SEQUENCES):
        row = {0: [0, 3], 1: [1, 2]}.get(i, [i] if i < 6 else [])
        while len(row) < SEQUENCE_LENGTH:
            a = int(rng.integers(6))
            if not row or _legal(row[-1], a):
                row.append(a)
        rows.append(row)
    return np.array(rows, np.int32)


SEQUENCES = _sequences()


def _heading(xmat):
    return np.degrees(np.arctan2(xmat[..., 1, 0], xmat[..., 0, 0]))


@pytest.fixture(scope="session")
def action_rollout(mj_model, mjx_model, atlas_tables):
    """Every sequence run through ``rollout_action`` from a jittered stand state, in one compiled
    program (a vmap over the sequences of a scan over their actions); numpy results.

    ``trace`` is the first action's ``FootstepTrace``; ``per_action`` holds for every action of
    every sequence the lowest pelvis height and torso up-axis z during it, and the pelvis position
    and heading (degrees) at its start and end.
    """
    from mjxwalk import sim

    dt = float(mj_model.opt.timestep)
    n_steps = stepgen.action_steps(PARAMS, dt)
    feet = atlas_tables.foot_bodies
    pelvis = atlas_tables.pelvis_body
    bodies = (int(feet[0]), int(feet[1]), pelvis, atlas_tables.torso_body)
    gains = stepgen.BalanceGains()
    start = sim.perturbed_stand(
        mj_model, mjx_model, atlas_tables, jax.random.PRNGKey(3), N_SEQUENCES, 0.002
    )

    def chain(data, actions):
        def one(d, action):
            end, trace = stepgen.rollout_action(
                mjx_model, PARAMS, gains, bodies, d, action, n_steps
            )
            summary = dict(
                min_z=trace.pelvis_pos[:, 2].min(),
                min_up=trace.torso_up_z.min(),
                pelvis_start=d.xpos[pelvis],
                pelvis_end=end.xpos[pelvis],
                rot_start=d.xmat[pelvis],
                rot_end=end.xmat[pelvis],
            )
            return end, (summary, trace)

        end, (summary, traces) = jax.lax.scan(one, data, actions)
        return end, summary, jax.tree.map(lambda x: x[0], traces)

    _, per_action, trace = jax.jit(jax.vmap(chain))(start, jnp.asarray(SEQUENCES))
    to_np = lambda tree: jax.tree.map(np.asarray, tree)  # noqa: E731
    per_action = to_np(per_action)
    per_action["turn"] = _heading(per_action.pop("rot_end")) - _heading(per_action.pop("rot_start"))
    per_action["turn"] = (per_action["turn"] + 180.0) % 360.0 - 180.0
    return dict(
        start=to_np(start),
        trace=to_np(trace),
        per_action=per_action,
        n_steps=n_steps,
        dt=dt,
        feet=feet,
    )


def test_actions_run_in_lock_step_and_start_from_the_stand_pose(action_rollout, mj_model):
    trace, n = action_rollout["trace"], action_rollout["n_steps"]
    batch = N_SEQUENCES
    assert trace.pelvis_pos.shape == (batch, n, 3)
    assert trace.foot_pos.shape == (batch, n, 2, 3)
    assert trace.ctrl.shape == (batch, n, 30)
    assert trace.qpos.shape == (batch, n, mj_model.nq)
    assert np.isfinite(trace.qpos).all()
    # Re-based on the measured feet, the first targets are the stand pose, up to what the
    # start jitter (0.002 rad on every joint, a few mm at the feet) asks of the IK (~0.01 rad).
    np.testing.assert_allclose(
        trace.ctrl[:, 0], np.broadcast_to(atlas.STAND_CTRL, (batch, 30)), atol=0.02
    )


def test_every_footstep_starts_by_shifting_the_weight_onto_the_stance_foot(action_rollout):
    """0.6 s in (half-way through the shift, both feet down) the pelvis has moved towards the
    stance foot by a few centimetres (the plan: ~5 cm of CoM) and the feet have stayed put."""
    trace, dt = action_rollout["trace"], action_rollout["dt"]
    i = round(0.6 / dt)
    start = action_rollout["start"]
    pelvis = action_rollout["start"].xpos[:, 1]  # body 1 is the pelvis
    for b, action in enumerate(SEQUENCES[:, 0]):
        stance_is_right = action in (0, 2, 4)  # the left foot swings first
        moved = trace.pelvis_pos[b, i, 1] - pelvis[b, 1]
        toward = -moved if stance_is_right else moved
        assert 0.02 < toward < 0.09, (action, moved)
        feet_start = start.xpos[b, action_rollout["feet"], :2]
        # The feet stay within a few mm (corner-sphere contact); a step is 20 cm.
        assert np.abs(trace.foot_pos[b, i, :, :2] - feet_start).max() < 0.01, action


def test_random_legal_action_sequences_keep_the_robot_up(action_rollout):
    per = action_rollout["per_action"]
    tilt = np.degrees(np.arccos(np.clip(per["min_up"], -1.0, 1.0)))
    fell = (per["min_z"] < 0.6) | (tilt > 30.0)
    assert not fell.any(), [SEQUENCES[b].tolist() for b in np.flatnonzero(fell.any(axis=1))]


def test_a_step_pair_advances_by_step_length_and_a_turn_turns_by_turn_angle(action_rollout):
    per = action_rollout["per_action"]
    start, end = per["pelvis_start"], per["pelvis_end"]
    for b in (0, 1):  # 0 then 3, 1 then 2, from the stand
        advance = end[b, 1, 0] - start[b, 0, 0]
        assert advance == pytest.approx(PARAMS.step_length, rel=0.2), SEQUENCES[b]
        assert abs(end[b, 1, 1] - start[b, 0, 1]) < 0.05  # and keeps to its line
    # The turns from the stand (rows 4 and 5 open with them).
    turn_deg = math.degrees(PARAMS.turn_angle)
    assert per["turn"][4, 0] == pytest.approx(turn_deg, abs=3.0)
    assert per["turn"][5, 0] == pytest.approx(-turn_deg, abs=3.0)


def test_every_turn_turns_by_turn_angle(action_rollout):
    per = action_rollout["per_action"]
    turn_deg = math.degrees(PARAMS.turn_angle)
    for action, sign in ((4, 1.0), (5, -1.0)):
        turns = per["turn"][np.equal(SEQUENCES, action)]
        assert len(turns) > 4
        np.testing.assert_allclose(turns, sign * turn_deg, atol=3.0, err_msg=f"action {action}")
