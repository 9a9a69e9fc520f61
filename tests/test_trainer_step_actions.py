"""The trainer with the high and mixed levels' six discrete actions: selection, the safeguard
under safe mode, and a chunk of training, on the toy ``PointEnv`` (compiles in seconds)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk import chunk_metrics
from mjxwalk import config as config_lib
from mjxwalk import trainer as trainer_lib

from .testing_envs import PointEnv, toy_config


def _trainer(**steps):
    """A trainer of 64 always-exploring envs, 4 iterations a chunk, with ``steps`` overridden."""
    raw = toy_config(
        env={"num_envs": 64},
        agent={"learning_rate": 0.01, "acting_refresh": 1},
        train={
            "iterations_per_chunk": 4,
            "replay_capacity": 256,
            "epsilon_start": 1.0,
            "epsilon_end": 1.0,
        },
        steps={"max_actions": 5, **steps},
    )
    cfg = config_lib.from_dict(raw)
    return trainer_lib.make_train(cfg, PointEnv(cfg))


def _after_action_4(trainer):
    """64 envs whose last action was 4: a 4 now is dangerous in ``PointEnv``."""
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    return state, state.env.replace(last_action=jnp.full(64, 4, jnp.int32))


def test_epsilon_one_without_safe_mode_executes_the_dangerous_draws_and_counts_them():
    trainer = _trainer()
    state, env = _after_action_4(trainer)
    act = jax.jit(lambda p, e, k: trainer.act(p, e, k, jnp.int32(0))[:3])
    action, explored, attempted = act(state.params, env, jax.random.PRNGKey(5))
    action, attempted = np.asarray(action), np.asarray(attempted)
    assert action.dtype == np.int32 and set(action.tolist()) <= set(range(6))
    np.testing.assert_array_equal(attempted, action == 4)
    assert 0 < attempted.sum() < 64  # uniform draws: about one in six
    assert np.asarray(explored).all()  # epsilon 1


def test_safe_mode_replaces_each_dangerous_action_by_the_best_safe_one():
    free, safe = _trainer(), _trainer(safe_mode=True)
    state, env = _after_action_4(safe)
    key = jax.random.PRNGKey(5)
    wanted, _, attempted_free = jax.jit(lambda e: free.act(state.params, e, key, 0)[:3])(env)
    action, _, attempted = jax.jit(lambda e: safe.act(state.params, e, key, 0)[:3])(env)
    wanted, action = np.asarray(wanted), np.asarray(action)
    # the same draws are judged the same; the dangerous ones are replaced, the rest kept
    np.testing.assert_array_equal(attempted, attempted_free)
    assert np.any(np.asarray(attempted)) and not np.any(action == 4)
    keep = ~np.asarray(attempted)
    np.testing.assert_array_equal(action[keep], wanted[keep])
    # the replacement is the argmax of Q over the five safe actions
    q = jax.vmap(
        lambda o: jax.vmap(
            lambda a: safe.network.apply(
                state.params, safe.policy.network_input(o[None])[0], jax.nn.one_hot(a, 6)
            )
        )(jnp.arange(6))
    )(env.obs)
    q = np.array(q)
    q[:, 4] = -np.inf
    np.testing.assert_array_equal(action[~keep], np.argmax(q, axis=1)[~keep])


def test_a_chunk_trains_with_one_hot_actions_and_counts_dangerous_attempts():
    trainer = _trainer()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(1))
    assert state.replay.storage.action.dtype == jnp.int32
    state, out = jax.jit(trainer.chunk)(state)
    metrics = chunk_metrics.summarise(out)
    assert int(state.updates) == 8 and metrics["chunk_updates"] == 8
    assert np.isfinite(metrics["loss"]) and np.isfinite(metrics["q_mean"])
    # 64 envs x 4 uniform actions reach every one of the six ids
    assert metrics["action_coverage"] == 1.0
    assert metrics["dangerous_attempts"] > 0
    rows = chunk_metrics.episodes(out)
    assert rows and all(r["dangerous_attempts"] <= r["actions"] for r in rows)
