"""The low-level reward terms (Eq. 10-16) against hand-computed values, and the +-0.25 scaling."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk.config import RewardConfig
from mjxwalk.env import reward

CFG = RewardConfig()
RANGE = np.tile(np.array([[-1.0, 1.0]], np.float32), (15, 1))  # every joint spans 2 rad
EFFORT = np.full(15, 100.0, np.float32)
SQUARE = np.zeros((12, 2), np.float32)
SQUARE[:4] = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
SQUARE_MASK = np.arange(12) < 4


def terms(**overrides):
    args = dict(
        time_s=jnp.float32(0.0),
        start_distance=jnp.float32(10.0),
        distance=jnp.float32(0.0),
        angle=jnp.float32(0.0),
        directions=jnp.zeros(15),
        previous_directions=jnp.zeros(15),
        com_xy=jnp.zeros(2),
        support_xy=jnp.asarray(SQUARE),
        support_mask=jnp.asarray(SQUARE_MASK),
        walking_angles=jnp.zeros(15),
        walking_range=jnp.asarray(RANGE),
        walking_torques=jnp.zeros(15),
        walking_effort=jnp.asarray(EFFORT),
        cfg=CFG,
    )
    args.update(overrides)
    return reward.reward_terms(**args)


def test_paper_weights_give_150():
    assert CFG.max_total == 150.0


def test_time_term():
    assert float(reward.time_reward(jnp.float32(0.0), CFG)) == 60.0
    assert float(reward.time_reward(jnp.float32(100.0), CFG)) == pytest.approx(50.0)
    assert float(reward.time_reward(jnp.float32(700.0), CFG)) == 0.0  # clipped at 0


def test_distance_term():
    d0 = jnp.float32(10.0)
    assert float(reward.distance_reward(d0, jnp.float32(6.0), CFG)) == pytest.approx(6.0)
    assert float(reward.distance_reward(d0, jnp.float32(0.0), CFG)) == 15.0
    assert float(reward.distance_reward(d0, jnp.float32(15.0), CFG)) == pytest.approx(-7.5)
    assert float(reward.distance_reward(d0, jnp.float32(30.0), CFG)) == -15.0  # clipped


def test_angle_term_uses_abs_theta():
    assert float(reward.angle_reward(jnp.float32(0.0), CFG)) == 15.0
    assert float(reward.angle_reward(jnp.float32(-math.pi / 2), CFG)) == pytest.approx(11.25)
    assert float(reward.angle_reward(jnp.float32(math.pi / 2), CFG)) == pytest.approx(11.25)
    assert float(reward.angle_reward(jnp.float32(math.pi), CFG)) == pytest.approx(7.5)


def test_gradual_counts_direct_switches_only():
    inc, dec, keep = (jnp.zeros(15).at[3].set(v) for v in (1.0, -1.0, 0.0))
    assert int(reward.direction_switches(dec, inc)) == 1  # increase -> decrease
    assert int(reward.direction_switches(inc, dec)) == 1  # decrease -> increase
    # increase -> keep -> decrease: the keep breaks it at each of the two transitions
    assert int(reward.direction_switches(keep, inc)) == 0
    assert int(reward.direction_switches(dec, keep)) == 0
    assert int(reward.direction_switches(inc, inc)) == 0
    two = jnp.zeros(15).at[0].set(1.0).at[5].set(-1.0).at[9].set(1.0)
    prev = jnp.zeros(15).at[0].set(-1.0).at[5].set(1.0).at[9].set(1.0)
    assert float(reward.gradual_reward(two, prev, CFG)) == 13.0
    assert float(reward.gradual_reward(jnp.ones(15), -jnp.ones(15), CFG)) == 0.0


def test_stability_term():
    inside = reward.stability_reward(jnp.array([0.2, -0.5]), SQUARE, SQUARE_MASK, CFG)
    outside = reward.stability_reward(jnp.array([1.2, 0.0]), SQUARE, SQUARE_MASK, CFG)
    assert float(inside) == 15.0
    assert float(outside) == 0.0
    # fewer than three contacting corners: no polygon, not stable
    two = np.arange(12) < 2
    assert float(reward.stability_reward(jnp.array([0.0, -1.0]), SQUARE, two, CFG)) == 0.0


def test_joint_angle_term():
    angles = jnp.zeros(15).at[0].set(-0.9).at[4].set(1.0).at[7].set(0.79)
    # threshold size 0.2 rad; -0.9 is half-way into the lower margin, 1.0 at the upper limit,
    # 0.79 inside the thresholds: 15 - (0.5 + 1.0)
    assert float(reward.joint_angle_reward(angles, RANGE, CFG)) == pytest.approx(13.5)
    assert float(reward.joint_angle_reward(jnp.zeros(15), RANGE, CFG)) == 15.0
    assert float(reward.joint_angle_reward(jnp.full(15, 5.0), RANGE, CFG)) == 0.0  # clipped


def test_joint_torque_term():
    torques = jnp.zeros(15).at[2].set(90.0).at[11].set(-100.0).at[12].set(79.0)
    # thresholds +-80 N m, size 20: 90 adds 0.5, -100 adds 1.0
    assert float(reward.joint_torque_reward(torques, EFFORT, CFG)) == pytest.approx(13.5)
    assert float(reward.joint_torque_reward(jnp.zeros(15), EFFORT, CFG)) == 15.0


def test_best_state_scales_to_exactly_plus_quarter():
    best = terms()
    assert {k: float(v) for k, v in best.items()} == {
        "time": 60.0,
        "distance": 15.0,
        "angle": 15.0,
        "gradual": 15.0,
        "stability": 15.0,
        "joint_angle": 15.0,
        "joint_torque": 15.0,
    }
    assert float(reward.total(best, jnp.bool_(False), CFG)) == 150.0
    assert float(reward.scaled_total(best, jnp.bool_(False), CFG)) == 0.25


def test_fall_scales_to_exactly_minus_quarter():
    for state in (terms(), terms(time_s=jnp.float32(300.0), distance=jnp.float32(20.0))):
        assert float(reward.total(state, jnp.bool_(True), CFG)) == -150.0
        assert float(reward.scaled_total(state, jnp.bool_(True), CFG)) == -0.25


def test_mid_state_hand_value():
    mid = terms(
        time_s=jnp.float32(100.0),  # 50
        distance=jnp.float32(6.0),  # 15 * 4 / 10 = 6
        angle=jnp.float32(-math.pi / 2),  # 11.25
        directions=jnp.zeros(15).at[0].set(1.0).at[1].set(-1.0),
        previous_directions=jnp.zeros(15).at[0].set(-1.0).at[1].set(1.0),  # 15 - 2 = 13
        com_xy=jnp.array([1.5, 0.0]),  # outside: 0
        walking_angles=jnp.zeros(15).at[0].set(-0.9).at[4].set(1.0),  # 13.5
        walking_torques=jnp.zeros(15).at[2].set(90.0).at[11].set(-100.0),  # 13.5
    )
    expected = {
        "time": 50.0,
        "distance": 6.0,
        "angle": 11.25,
        "gradual": 13.0,
        "stability": 0.0,
        "joint_angle": 13.5,
        "joint_torque": 13.5,
    }
    for name, value in expected.items():
        assert float(mid[name]) == pytest.approx(value, abs=1e-5), name
    # (50 + 6 + 11.25 + 13 + 0 + 13.5 + 13.5) * 0.25 / 150 = 107.25 / 600
    scaled = reward.scaled_total(mid, jnp.bool_(False), CFG)
    assert float(scaled) == pytest.approx(107.25 / 600, abs=1e-7)


def test_terms_are_vmappable_and_jittable():
    batch = 5
    fn = jax.jit(jax.vmap(lambda t, d: terms(time_s=t, distance=d)))
    out = fn(jnp.linspace(0, 100, batch), jnp.linspace(0, 10, batch))
    np.testing.assert_allclose(out["time"], 60 - 0.1 * np.linspace(0, 100, batch), rtol=1e-6)
    np.testing.assert_allclose(out["distance"], 15 * (1 - np.linspace(0, 1, batch)), atol=1e-5)


def test_progress_facing_reads_the_goal_bearing_of_the_step():
    """reward_terms hands Eq. 12's angle to the progress term: the same 0.25 m/s approach pays
    75 facing the goal and nothing backing towards it, while every other term is unchanged."""
    cfg = RewardConfig(progress=150.0, progress_speed=0.5, progress_facing=True)
    step = dict(distance=jnp.float32(4.995), previous_distance=jnp.float32(5.0), period=0.02)
    facing = terms(cfg=cfg, angle=jnp.float32(0.0), **step)
    backing = terms(cfg=cfg, angle=jnp.float32(math.pi), **step)
    assert float(facing["progress"]) == pytest.approx(75.0, rel=1e-4)
    assert float(backing["progress"]) == pytest.approx(0.0, abs=1e-4)
    assert float(facing["angle"]) == 15.0 and float(backing["angle"]) == 7.5
    for name in ("time", "distance", "gradual", "stability", "joint_angle", "joint_torque"):
        assert float(facing[name]) == float(backing[name])
