"""benchmarks/low_level_gait.py's geometry against hand values: headings, bearings, the
body-frame velocity of a trial and the way a fall leans. No physics: a hand-made trace."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def gait():
    from benchmarks import low_level_gait

    return low_level_gait


def yaw_matrix(yaw: float, pitch: float = 0.0) -> np.ndarray:
    """A body rotation: ``yaw`` about z, then ``pitch`` about the body's y axis (positive pitch
    leans the body's z axis towards its x axis: forward)."""
    cz, sz, cy, sy = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return rz @ ry


def test_heading_frame_and_bearing(gait):
    yaw, forward, left = gait.heading_frame(yaw_matrix(np.pi / 2)[None])
    np.testing.assert_allclose(yaw, [np.pi / 2])
    np.testing.assert_allclose(forward, [[0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(left, [[-1.0, 0.0]], atol=1e-12)
    # facing +y, a goal at -x is 90 degrees to the left, one at +x 90 to the right
    assert gait.bearing_degrees([0, 0], [-3, 0], np.pi / 2) == pytest.approx(90.0)
    assert gait.bearing_degrees([0, 0], [3, 0], np.pi / 2) == pytest.approx(-90.0)
    assert gait.bearing_degrees([1, 1], [1, -4], np.pi / 2) == pytest.approx(-180.0)
    assert gait.wrap_degrees(np.radians(190.0)) == pytest.approx(-170.0)


@pytest.mark.parametrize(
    "yaw, pitch, want",
    [(0.0, 0.5, "forward"), (0.0, -0.5, "backward"), (np.pi / 2, 0.5, "forward")],
)
def test_fall_direction_is_the_lean_from_the_heading(gait, yaw, pitch, want):
    _, forward, left = gait.heading_frame(yaw_matrix(yaw))
    assert gait.fall_direction(yaw_matrix(yaw, pitch), forward, left) == want
    # the same torso seen from a heading turned a quarter to the right leans to the left
    _, forward, left = gait.heading_frame(yaw_matrix(yaw - np.pi / 2))
    side = {"forward": "left", "backward": "right"}[want]
    assert gait.fall_direction(yaw_matrix(yaw, pitch), forward, left) == side


def test_a_trial_backing_towards_a_goal_behind_it(gait):
    """Facing +x, the goal 5 m behind at -x; the CoM backs at 0.8 m/s for 3 s and falls."""
    period, steps = 0.02, 150
    t = np.arange(steps + 1) * period
    com = np.zeros((steps + 1, 2, 3))  # poses before steps 0 to 150
    com[:, 0, 0] = -0.8 * t
    trace = {
        "com": com,
        "pelvis_xmat": np.broadcast_to(yaw_matrix(0.0), (steps + 1, 2, 3, 3)).copy(),
        "torso_xmat": np.broadcast_to(yaw_matrix(0.0, -1.0), (steps + 1, 2, 3, 3)).copy(),
        # trial 0 fell at its 150th step; trial 1 was still going when the rollout stopped
        "steps": np.array([steps, steps + 1]),
        "ended": np.array([True, False]),
        "fell": np.array([True, False]),
        "goal": np.array([False, False]),
        "goal_xy": np.array([[-5.0, 0.0], [0.0, 5.0]]),
    }
    row = gait.trial_summary(trace, 0, period)
    assert row["end"] == "fell" and row["time_s"] == pytest.approx(3.0)
    assert row["bearing_deg"] == pytest.approx(-180.0)
    assert row["travel_bearing_deg"] == pytest.approx(-180.0)
    # the last pose kept is the one before the ending step: 149 steps of 0.016 m
    assert row["travelled_m"] == pytest.approx(0.8 * 149 * period)
    assert row["v_forward"] == pytest.approx(-0.8) and row["v_left"] == pytest.approx(0.0)
    assert row["backward_share"] == 1.0 and row["yaw_change_deg"] == pytest.approx(0.0)
    assert row["fall_direction"] == "backward"
    # trial 1 stood still to the end with its goal to the left
    still = gait.trial_summary(trace, 1, period)
    assert (still["end"], still["time_s"], still["fall_direction"]) == ("open", None, None)
    assert still["bearing_deg"] == pytest.approx(90.0) and still["v_forward"] == 0.0

    summary = gait.summarise([row, still])
    assert summary["behind"] == {
        "trials": 1,
        "goals": 0,
        "falls": 1,
        "v_forward_mean": pytest.approx(-0.8),
        "moving_backward": 1,
    }
    assert summary["side"]["trials"] == 1 and summary["ahead"]["trials"] == 0
    assert summary["fall_directions"] == {"backward": 1}
    # whole seconds: trial 0's 149 velocities make 2 (0.8 m/s), trial 1's 150 make 3 (still)
    assert row["speed_by_second"] == [pytest.approx(0.8)] * 2
    # a trial that ended at its first step has no whole second
    first = {**trace, "steps": np.array([1, 1]), "ended": np.array([True, True])}
    assert gait.trial_summary(first, 0, period)["speed_by_second"] == []
    assert still["speed_by_second"] == [0.0] * 3
    assert summary["by_second"] == [
        {"second": 0, "alive": 2, "fell": 0, "goals": 0, "speed": pytest.approx(0.4)},
        {"second": 1, "alive": 2, "fell": 0, "goals": 0, "speed": pytest.approx(0.4)},
        # trial 0 falls at 3.0 s, in second 2, which it did not live through: only trial 1's
        {"second": 2, "alive": 2, "fell": 1, "goals": 0, "speed": 0.0},
    ]


def test_a_moved_start_is_the_same_robot_elsewhere(gait, low_env):
    """``moved_start`` turns the starts a quarter about z and moves them by (3, -2) m: the joints,
    the goal's distance and bearing stay; the CoM and the feet, which the state holds in world
    coordinates, move and turn with the robot."""
    import jax

    from mjxwalk.env import observe

    env = low_env.env
    state = low_env.reset(jax.random.split(jax.random.PRNGKey(0), low_env.batch))
    carry = {"state": state, "goal": state.goal, "video_trial": 0, "qpos0": state.data.qpos[0]}
    moved = jax.jit(lambda c: gait.moved_start(env, c, (3.0, -2.0), 90.0))(carry)
    before = jax.vmap(env.measure)(state.data, state.goal)
    after = jax.vmap(env.measure)(moved["state"].data, moved["goal"])
    np.testing.assert_allclose(after.joint_pos, before.joint_pos, atol=1e-6)
    np.testing.assert_allclose(after.goal_distance, before.goal_distance, rtol=1e-5)
    np.testing.assert_allclose(after.goal_angle, before.goal_angle, atol=1e-5)
    turned = np.stack([-before.com[:, 1], before.com[:, 0]], axis=-1) + [3.0, -2.0]
    np.testing.assert_allclose(after.com[:, :2], turned, atol=1e-4)
    np.testing.assert_allclose(after.com[:, 2], before.com[:, 2], atol=1e-5)
    feet = np.stack([-before.foot_pos[..., 1], before.foot_pos[..., 0]], axis=-1) + [3.0, -2.0]
    np.testing.assert_allclose(after.foot_pos[..., :2], feet, atol=1e-4)
    yaw_before = gait.heading_frame(np.asarray(state.data.xmat[:, env.atlas.pelvis_body]))[0]
    yaw_after = gait.heading_frame(np.asarray(moved["state"].data.xmat[:, env.atlas.pelvis_body]))[
        0
    ]
    np.testing.assert_allclose(gait.wrap_degrees(yaw_after - yaw_before), 90.0, atol=1e-3)
    # the observation the policy acts on is the moved robot's, and the rollout's goal moved too
    obs = jax.vmap(observe.low_level_observation)(after, moved["state"].history)
    np.testing.assert_array_equal(np.asarray(moved["state"].obs), np.asarray(obs))
    np.testing.assert_array_equal(
        np.asarray(moved["qpos0"]), np.asarray(moved["state"].data.qpos[0])
    )


def test_a_body_frame_state_is_the_same_anywhere(gait, low_env):
    """The state of ``env.observation_frame: body`` reads the same robot moved and turned
    elsewhere on the floor the same (to float32 rounding); the world frame's does not."""
    import dataclasses

    import jax

    from mjxwalk.env import observe
    from mjxwalk.env.low_level import LowLevelEnv

    world = low_env.env
    cfg = world.config
    body = LowLevelEnv(
        dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, observation_frame="body")),
        world.mj_model,
        world.mjx_model,
    )
    state = low_env.reset(jax.random.split(jax.random.PRNGKey(1), low_env.batch))
    carry = {"state": state, "goal": state.goal, "video_trial": 0, "qpos0": state.data.qpos[0]}

    @jax.jit
    def both(c):
        moved = gait.moved_start(body, c, (4.0, 3.0), -120.0)["state"]
        f0 = jax.vmap(body.measure)(c["state"].data, c["state"].goal)
        f1 = jax.vmap(body.measure)(moved.data, moved.goal)
        return jax.vmap(body.observe)(f0, c["state"].history), moved.obs, f0, f1

    before, after, f0, f1 = both(carry)
    assert after.shape == (low_env.batch, world.observation_size + 9)
    # what the pose and velocities fix; accelerations, the centre of pressure and which sole
    # corners count as touching come out of the contact solver, which the move perturbs
    slices = observe.low_level_slices(cfg.env.history, "body")
    kinematic = ("joint_pos", "joint_vel", "com", "foot_pos", "foot_vel", "goal_distance")
    for name in (*kinematic, "goal_angle", "base_up", "base_vel", "action_history"):
        part = slices[name]
        np.testing.assert_allclose(
            np.asarray(after)[:, part], np.asarray(before)[:, part], atol=2e-5, err_msg=name
        )
    w0 = jax.vmap(world.observe)(f0, state.history)
    w1 = jax.vmap(world.observe)(f1, state.history)
    assert np.abs(np.asarray(w1) - np.asarray(w0)).max() > 1.0  # the CoM moved by 5 m
