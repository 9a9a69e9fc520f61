"""The low-level env: layout, commands, standing, episode ends, NaN isolation and batching."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjxwalk import actions
from mjxwalk.env import observe

WALK_KNEE = 3  # l_leg_kny in the walking order
WALK_HPZ = 0  # l_leg_hpz


@pytest.fixture(scope="session")
def start(low_env):
    keys = jax.random.split(jax.random.PRNGKey(7), low_env.batch)
    return low_env.reset(keys)


@pytest.fixture(scope="session")
def standing(low_env, start):
    """120 all-keep steps (60 s) from the reset states: pelvis heights and the states visited."""
    state, heights, stable, dones = start, [], [], []
    keep = jnp.zeros(low_env.batch, jnp.uint32)
    for _ in range(120):
        state = low_env.step(state, keep)
        heights.append(np.asarray(state.data.xpos[:, low_env.env.atlas.pelvis_body, 2]))
        stable.append(np.asarray(state.metrics["reward/stability"]))
        dones.append(np.asarray(state.done))
    return state, np.array(heights), np.array(stable), np.array(dones)


def obs_part(obs, name, history=10):
    return np.asarray(obs)[..., observe.low_level_slices(history)[name]]


def with_env(state, index, **fields):
    """``state`` with the given fields of env ``index`` replaced."""
    return state.replace(**{k: getattr(state, k).at[index].set(v) for k, v in fields.items()})


def test_reset_state_and_layout(low_env, start):
    env = low_env.env
    assert start.obs.shape == (low_env.batch, env.observation_size)
    assert env.observation_size == sum(n for _, n in observe.low_level_layout(10))
    assert np.isfinite(np.asarray(start.obs)).all()
    np.testing.assert_array_equal(
        obs_part(start.obs, "joint_pos"), np.asarray(start.data.qpos)[:, env.atlas.qpos_adr]
    )
    np.testing.assert_array_equal(
        obs_part(start.obs, "joint_torque"), np.asarray(start.data.actuator_force)
    )
    np.testing.assert_array_equal(obs_part(start.obs, "fallen"), 0.0)
    np.testing.assert_array_equal(obs_part(start.obs, "action_history"), 0.0)
    goal = np.asarray(start.goal)
    assert (np.abs(goal) <= 10.0).all()
    distance = obs_part(start.obs, "goal_distance")[:, 0]
    np.testing.assert_allclose(distance, np.asarray(start.start_distance))
    assert (distance >= 1.0).all()
    # the start poses were jittered independently
    assert np.ptp(obs_part(start.obs, "joint_pos")[:, 0]) > 1e-4


def test_reset_under_vmap_equals_unbatched(low_env, start):
    keys = jax.random.split(jax.random.PRNGKey(7), low_env.batch)
    for i in range(low_env.batch):
        one = low_env.reset1(keys[i])
        close_observations(np.asarray(one.obs), np.asarray(start.obs[i]), f"reset of env {i}")
        np.testing.assert_array_equal(one.goal, start.goal[i])
        np.testing.assert_array_equal(one.key, start.key[i])


def test_command_rule(low_env, start):
    env = low_env.env
    t = env.tables
    code = np.zeros(low_env.batch, np.uint32)
    code[0] = actions.encode(jnp.zeros(15).at[WALK_KNEE].set(1.0))  # increase the left knee
    code[1] = actions.encode(jnp.zeros(15).at[WALK_HPZ].set(-1.0))  # decrease left hip yaw
    code[3] = 0b11 << (2 * 5)  # an invalid field: read as keep, and counted
    after = low_env.step(start, jnp.asarray(code))
    qpos = np.asarray(start.data.qpos)[:, t.walking_qpos_adr]
    ctrl_before = np.asarray(start.data.ctrl)[:, t.walking_actuators]
    ctrl = np.asarray(after.data.ctrl)[:, t.walking_actuators]
    span = t.walking_range[:, 1] - t.walking_range[:, 0]
    np.testing.assert_allclose(
        ctrl[0, WALK_KNEE] - qpos[0, WALK_KNEE], 0.05 * span[WALK_KNEE], rtol=1e-5
    )
    np.testing.assert_allclose(
        qpos[1, WALK_HPZ] - ctrl[1, WALK_HPZ], 0.05 * span[WALK_HPZ], rtol=1e-5
    )
    # every other walking joint holds its previous target; the neck and arms hold the stand pose
    held = np.ones((low_env.batch, 15), bool)
    held[0, WALK_KNEE] = held[1, WALK_HPZ] = False
    np.testing.assert_array_equal(ctrl[held], ctrl_before[held])
    np.testing.assert_array_equal(
        np.asarray(after.data.ctrl)[:, t.held_actuators],
        np.tile(t.stand_ctrl[t.held_actuators], (low_env.batch, 1)),
    )
    np.testing.assert_array_equal(after.metrics["invalid_action_fields"], [0, 0, 0, 1])
    # the action entered the history, newest first
    hist = obs_part(after.obs, "action_history").reshape(low_env.batch, 10, 15)
    assert hist[0, 0, WALK_KNEE] == 1.0 and hist[1, 0, WALK_HPZ] == -1.0
    assert (hist[:, 1:] == 0).all()


def test_gradual_reward_in_the_env(low_env, start):
    inc = int(actions.encode(jnp.zeros(15).at[WALK_KNEE].set(1.0)))
    dec = int(actions.encode(jnp.zeros(15).at[WALK_KNEE].set(-1.0)))
    # env 0: increase, decrease (a direct switch); env 1: increase, keep, decrease (not one)
    plan = [[inc, inc, 0, 0], [dec, 0, 0, 0], [0, dec, 0, 0]]
    state, gradual = start, []
    for codes in plan:
        state = low_env.step(state, jnp.asarray(codes, jnp.uint32))
        gradual.append(np.asarray(state.metrics["reward/gradual"]))
    np.testing.assert_array_equal(np.array(gradual)[:, :2], [[15, 15], [14, 15], [15, 15]])


def test_stands_for_sixty_seconds_on_keep(low_env, standing, start):
    state, heights, stable, dones = standing
    assert not dones.any()
    start_z = np.asarray(start.data.xpos[:, low_env.env.atlas.pelvis_body, 2])
    drift = np.abs(heights - start_z[None]).max()
    assert drift < 0.02, drift
    assert (stable == 15.0).all()
    # settled flat on both feet: both in contact, all 12 sole corners down, and a hull of six
    # vertices (feet exactly parallel) to eight (the jitter tilts the inner corners off the hull's
    # edges)
    np.testing.assert_array_equal(obs_part(state.obs, "foot_contact"), 1.0)
    features = jax.vmap(low_env.env.measure)(state.data, state.goal)
    assert np.asarray(features.corner_contact).all()
    vertices = obs_part(state.obs, "support_mask").sum(-1)
    assert ((vertices >= 6) & (vertices <= 8)).all(), vertices
    np.testing.assert_array_equal(np.asarray(state.steps), 120)
    np.testing.assert_allclose(np.asarray(state.time), 60.0)


def test_standing_feet_carry_the_weight(low_env, standing, mj_model):
    state = standing[0]
    weight = float(mj_model.body_subtreemass[0]) * 9.81
    force = np.asarray(jax.vmap(low_env.env.measure)(state.data, state.goal).foot_force)
    np.testing.assert_allclose(force.sum(-1), weight, rtol=0.02)
    # the centre of pressure lies between the feet
    cop = obs_part(state.obs, "cop")
    feet = obs_part(state.obs, "foot_pos").reshape(-1, 2, 3)
    assert ((cop[:, 1] < feet[:, 0, 1]) & (cop[:, 1] > feet[:, 1, 1])).all()


def test_foot_velocity_matches_mujoco(low_env, start, mj_model):
    """The feet's linear velocity from cvel equals mj_objectVelocity on the same state (at the
    body frame's origin, which is the foot position the state reports)."""
    qvel = start.data.qvel.at[:, 0].set(0.7).at[:, 5].set(1.3)  # slide and spin the pelvis
    moving = start.replace(data=start.data.replace(qvel=qvel))
    state = low_env.step(moving, jnp.zeros(low_env.batch, jnp.uint32))
    one = jax.tree.map(lambda x: x[0], state.data)
    data = mjx.get_data(mj_model, one)
    mujoco.mj_forward(mj_model, data)
    expected = np.zeros((2, 3))
    for side, body in enumerate(low_env.env.atlas.foot_bodies):
        res = np.zeros(6)
        mujoco.mj_objectVelocity(mj_model, data, mujoco.mjtObj.mjOBJ_XBODY, int(body), res, 0)
        expected[side] = res[3:]
    got = obs_part(state.obs[0], "foot_vel").reshape(2, 3)
    np.testing.assert_allclose(got, expected, atol=1e-4)
    assert np.abs(expected).max() > 0.01  # the feet really move


def test_push_falls_and_ends_terminal_with_the_fall_reward(low_env, start):
    env = low_env.env
    qvel = start.data.qvel.at[:, 0].set(-3.0)  # shove the pelvis backwards at 3 m/s
    state = start.replace(data=start.data.replace(qvel=qvel))
    keep = jnp.zeros(low_env.batch, jnp.uint32)
    ended = np.zeros(low_env.batch, bool)
    for _ in range(8):
        state = low_env.step(state, keep)
        term = np.asarray(state.terminal)
        new = term & ~ended
        if new.any():
            np.testing.assert_array_equal(np.asarray(state.reward)[new], -0.25)
            assert np.asarray(state.info.fell)[new].all()
            assert not np.asarray(state.truncated)[new].any()
            np.testing.assert_array_equal(obs_part(state.final_obs, "fallen")[new, 0], 1.0)
            # auto-reset: the next episode starts standing
            np.testing.assert_array_equal(np.asarray(state.steps)[new], 0)
            assert (np.asarray(state.data.xpos[:, env.atlas.pelvis_body, 2])[new] > 0.9).all()
        ended |= term
    assert ended.all()


def test_goal_within_radius_ends_terminal(low_env, start):
    pelvis = np.asarray(start.data.xpos[:, low_env.env.atlas.pelvis_body, :2])
    goal = np.asarray(start.goal).copy()
    goal[2] = pelvis[2] + [0.2, 0.0]
    state = start.replace(goal=jnp.asarray(goal))
    after = low_env.step(state, jnp.zeros(low_env.batch, jnp.uint32))
    np.testing.assert_array_equal(np.asarray(after.terminal), [False, False, True, False])
    np.testing.assert_array_equal(np.asarray(after.info.reached_goal), [False, False, True, False])
    assert not np.asarray(after.info.fell).any()
    assert float(after.reward[2]) > 0.0
    assert float(obs_part(after.final_obs[2], "goal_distance")[0]) < 0.5
    # the next episode has a new goal, at least goal_min_distance away
    assert float(obs_part(after.obs[2], "goal_distance")[0]) >= 1.0


def test_time_limit_truncates(low_env, start):
    env = low_env.env
    assert env.max_steps == 1200
    state = with_env(start, 1, steps=jnp.int32(env.max_steps - 1))
    after = low_env.step(state, jnp.zeros(low_env.batch, jnp.uint32))
    np.testing.assert_array_equal(np.asarray(after.truncated), [False, True, False, False])
    assert not np.asarray(after.terminal).any()
    assert int(after.info.steps[1]) == env.max_steps
    assert int(after.steps[1]) == 0


def test_nan_in_one_env_resets_it_alone(low_env, start):
    keep = jnp.zeros(low_env.batch, jnp.uint32)
    clean = low_env.step(start, keep)
    poisoned = start.replace(data=start.data.replace(qvel=start.data.qvel.at[1, 6].set(jnp.nan)))
    after = low_env.step(poisoned, keep)
    np.testing.assert_array_equal(np.asarray(after.invalid), [False, True, False, False])
    assert not np.asarray(after.terminal | after.truncated).any()
    assert float(after.reward[1]) == 0.0
    for field in ("obs", "final_obs"):
        assert np.isfinite(np.asarray(getattr(after, field))).all()
    assert int(after.steps[1]) == 0
    assert np.isfinite(np.asarray(after.data.qvel[1])).all()
    others = np.array([0, 2, 3])
    for name in ("obs", "reward", "steps", "goal"):
        np.testing.assert_array_equal(
            np.asarray(getattr(after, name))[others], np.asarray(getattr(clean, name))[others]
        )
    np.testing.assert_array_equal(
        np.asarray(after.data.qpos)[others], np.asarray(clean.data.qpos)[others]
    )


#: Worst disagreement seen between the batched and unbatched programs, per slice, as a fraction
#: of the slice's scale (at least 1): see ``close_observations``.
DIVERGENCE = {}
#: Rates (velocities, accelerations, servo torques) amplify rounding the most.
RATE_SLICES = ("joint_vel", "joint_acc", "joint_torque", "foot_vel")
EXACT_SLICES = ("support_mask", "foot_contact", "fallen", "action_history")


def close_observations(got, want, msg):
    """A batched and an unbatched XLA program round differently, and 100 sub-steps of an
    unconverged contact solve (Newton, 3 iterations) amplify that. Measured on this test (jax
    0.9.2, CPU), as fractions of each slice's scale: joint angles 5e-4, foot positions 9e-5,
    centre of mass 3e-5, but joint velocities 1.4e-2, accelerations 2.5e-2, servo torques
    1.5e-2 and foot velocities 1.5e-2. A logic error (a mixed-up env, a missed reset, a wrong
    goal or command) is off by O(1), so positions are held to 5e-3 of their scale, rates to 1e-1,
    and the discrete slices must be equal."""
    for name, part in observe.low_level_slices(10).items():
        scale = max(1.0, float(np.abs(want[part]).max(initial=0.0)))
        err = float(np.abs(got[part] - want[part]).max(initial=0.0)) / scale
        DIVERGENCE[name] = max(DIVERGENCE.get(name, 0.0), err)
        tol = 0.0 if name in EXACT_SLICES else 1e-1 if name in RATE_SLICES else 5e-3
        assert err <= tol, f"{msg}: {name} differs by {err:.2e} of its scale (> {tol})"


def test_vmapped_step_equals_a_loop_of_unbatched_steps(low_env, start):
    """Three steps of different actions. Env 0's goal is within reach, so it ends and resets, and
    the unbatched step then continues from the reset state as the batched one does."""
    pelvis = np.asarray(start.data.xpos[0, low_env.env.atlas.pelvis_body, :2])
    state = start.replace(goal=start.goal.at[0].set(jnp.asarray(pelvis + [0.1, 0.1])))
    # Small commands on a standing robot: random ones topple it within a second, and a contact
    # that opens in one program and not the other turns rounding into centimetres.
    knee_up = int(actions.encode(jnp.zeros(15).at[WALK_KNEE].set(1.0)))
    hpz_down = int(actions.encode(jnp.zeros(15).at[WALK_HPZ].set(-1.0)))
    codes = jnp.asarray(
        [[knee_up, knee_up, hpz_down, 0], [0, 0, hpz_down, knee_up], [hpz_down, 0, 0, 0]],
        jnp.uint32,
    )
    batched = state
    for t in range(3):
        # each env's unbatched step starts from the batched state, so that the chaotic contact
        # dynamics cannot compound float-rounding differences over the horizon
        singles = [
            low_env.step1(jax.tree.map(lambda x, i=i: x[i], batched), codes[t, i])
            for i in range(low_env.batch)
        ]
        batched = low_env.step(batched, codes[t])
        for i, single in enumerate(singles):
            for name in ("obs", "final_obs"):
                close_observations(
                    np.asarray(getattr(batched, name))[i],
                    np.asarray(getattr(single, name)),
                    f"{name} of env {i} at step {t}",
                )
            np.testing.assert_allclose(batched.reward[i], single.reward, atol=1e-4)
            for name in ("terminal", "truncated", "invalid", "steps"):
                assert getattr(batched, name)[i] == getattr(single, name), (name, i, t)
        if t == 0:
            assert bool(batched.terminal[0]) and bool(batched.info.reached_goal[0])
            # the final observation of env 0 is kept beside its new first one
            assert not np.allclose(batched.final_obs[0], batched.obs[0])
            assert float(obs_part(batched.final_obs[0], "goal_distance")[0]) < 0.5
    print("batched vs unbatched divergence:", {k: f"{v:.1e}" for k, v in DIVERGENCE.items()})


def test_safeguard_bars_moves_further_past_the_eq15_thresholds(low_env):
    env, t = low_env.env, low_env.env.tables
    state = low_env.reset1(jax.random.PRNGKey(0))
    j = 3  # a walking joint, put at its upper limit
    qpos = state.data.qpos.at[t.walking_qpos_adr[j]].set(t.walking_range[j, 1])
    state = state.replace(data=state.data.replace(qpos=qpos))
    angles = np.asarray(qpos)[t.walking_qpos_adr]
    span = t.walking_range[:, 1] - t.walking_range[:, 0]
    margin = env.config.reward.angle_margin
    expected = np.stack(
        [
            np.ones(15, bool),
            angles <= t.walking_range[:, 1] - margin * span,
            angles >= t.walking_range[:, 0] + margin * span,
        ],
        axis=-1,
    )
    assert expected[j].tolist() == [True, False, True]
    np.testing.assert_array_equal(env.allowed(state), expected)

    def code(direction):
        values = np.zeros(15, np.float32)
        values[j] = direction
        return actions.encode(jnp.asarray(values))

    assert bool(env.dangerous(state, code(1.0)))  # further past the upper threshold
    assert not bool(env.dangerous(state, code(-1.0)))  # back towards the middle
    assert not bool(env.dangerous(state, code(0.0)))
