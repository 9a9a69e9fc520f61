"""The high-level env (``StepLevelEnv``) in MJX: its state vector, the tiered reward and the
safeguard count, on two envs taking real step-generator actions. One compiled program: the
batched step (reset is cheap next to it)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import config as config_lib
from mjxwalk import macro
from mjxwalk.env import step_reward
from mjxwalk.env.observe import slices_of
from mjxwalk.env.step_level import StepLevelEnv, high_level_layout

from .conftest import REPO

TINY_HIGH = REPO / "tests" / "data" / "tiny_high.yaml"
SLICES = slices_of(high_level_layout())


@pytest.fixture(scope="session")
def high_env(mj_model, mjx_model):
    import types

    cfg = config_lib.load(TINY_HIGH)
    env = StepLevelEnv(cfg, mj_model, mjx_model)
    reset = jax.jit(jax.vmap(env.reset))
    step = jax.jit(jax.vmap(env.step))
    start = reset(jax.random.split(jax.random.PRNGKey(7), 2))
    first = step(start, jnp.array([0, 3], jnp.int32))  # left forward; right beside the left
    second = step(first, jnp.array([0, 0], jnp.int32))  # left again (dangerous); left forward
    return types.SimpleNamespace(env=env, cfg=cfg, start=start, first=first, second=second)


def test_start_state_vector(high_env):
    s = high_env.start
    obs = np.asarray(s.obs)
    assert obs.shape == (2, high_env.env.observation_size) == (2, 23)
    np.testing.assert_allclose(obs[:, SLICES["goal_distance"]][:, 0], s.goal_distance)
    np.testing.assert_allclose(obs[:, SLICES["goal_angle"]][:, 0], s.goal_angle)
    # from the stand pose: standing, feet level, no past actions
    assert np.all(obs[:, SLICES["fallen"]] == 0)
    assert np.all(obs[:, SLICES["foot_in_front"]] == 0)
    assert np.all(obs[:, SLICES["action_history"]] == 0)
    np.testing.assert_array_equal(s.history, np.full((2, 3), macro.NO_ACTION))


def test_actions_keep_the_robot_up_and_set_the_foot_flags(high_env):
    first, env = high_env.first, high_env.env
    assert not np.any(np.asarray(first.terminal | first.invalid))
    obs = np.asarray(first.final_obs)
    # the flags from the feet and the pelvis heading, computed here independently
    feet = np.array(first.data.xpos)[:, env.atlas.foot_bodies, :2]
    heading = np.array(first.data.xmat)[:, env.atlas.pelvis_body, :2, 0]
    heading /= np.linalg.norm(heading, axis=-1, keepdims=True)
    lead = np.sum((feet[:, 0] - feet[:, 1]) * heading, axis=-1)
    tol = 0.25 * env.gait.step_length
    expected = np.stack([lead > tol, lead < -tol], axis=-1).astype(np.float32)
    np.testing.assert_array_equal(obs[:, SLICES["foot_in_front"]], expected)
    # env 0 stepped forward with the left foot: it leads; env 1 brought its right foot beside
    np.testing.assert_array_equal(expected, [[1.0, 0.0], [0.0, 0.0]])
    assert lead[0] == pytest.approx(env.gait.step_length, abs=0.06)
    history = obs[:, SLICES["action_history"]].reshape(2, 3, 6)
    np.testing.assert_array_equal(history[:, 0], np.eye(6)[[0, 3]])
    assert np.all(history[:, 1:] == 0)


def test_reward_is_the_tiered_reward_of_the_measured_change(high_env):
    s0, s1, cfg = high_env.start, high_env.first, high_env.cfg
    env = high_env.env
    for i in range(2):
        expected, _ = step_reward.tiered_reward(
            s0.goal_angle[i],
            s1.goal_angle[i],
            s0.goal_distance[i],
            s1.goal_distance[i],
            s1.info.fell[i],
            s1.info.reached_goal[i],
            angle_threshold=math.radians(cfg.steps.angle_threshold_deg),
            max_turn=env.gait.turn_angle,
            max_advance=0.5 * env.gait.step_length,
        )
        assert float(s1.reward[i]) == pytest.approx(cfg.reward.scale * float(expected), abs=1e-6)
        assert float(s1.metrics["reward/tiered"][i]) == pytest.approx(float(expected), abs=1e-6)


def test_the_safeguard_counts_the_same_leg_twice(high_env):
    second = high_env.second
    np.testing.assert_array_equal(second.metrics["dangerous_attempts"], [1, 0])
    np.testing.assert_array_equal(second.info.dangerous, [1, 0])
    np.testing.assert_array_equal(second.info.steps, [2, 2])
    np.testing.assert_array_equal(high_env.first.info.dangerous, [0, 0])


def test_mixed_level_state_is_the_low_level_state_with_the_macro_history(mj_model, mjx_model):
    from mjxwalk.env import observe

    cfg = config_lib.load(TINY_HIGH, ["phase=mixed_level"])
    env = StepLevelEnv(cfg, mj_model, mjx_model)
    state = jax.jit(env.reset)(jax.random.PRNGKey(3))
    assert env.observation_size == observe.low_level_size(0) + 18 == 196
    features = env.scene.measure(state.data, state.goal)
    low = observe.low_level_observation(features, jnp.zeros((0, 15)))
    np.testing.assert_allclose(state.obs[: low.shape[0]], low, rtol=1e-6, atol=1e-6)
    assert np.all(np.asarray(state.obs[low.shape[0] :]) == 0)  # no past actions yet
    assert env.observation_scale().shape == (196,)
