"""The greedy policy (``mjxwalk.policy``) is the trainer's greedy acting, built without a trainer.

On the toy env (``tests.testing_envs.PointEnv``, which has a safeguard): the policy's parameter
template is the trainer's init's, and its action, with and without the safeguard, equals the
trainer's ``act`` with exploration off, the choice the evaluation made before it had a policy of
its own. A checkpoint then restores into the template for evaluation, to the trained bits.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import checkpoint, config, trainer
from mjxwalk.policy import make_policy

from .testing_envs import PointEnv, toy_config


def _toy(safe_mode: bool):
    cfg = config.resolve(config.from_dict(toy_config()), "cpu")
    return dataclasses.replace(cfg, steps=dataclasses.replace(cfg.steps, safe_mode=safe_mode))


@pytest.mark.parametrize("safe_mode", [False, True])
def test_the_policy_acts_as_the_trainer_does_without_exploring(safe_mode):
    cfg = _toy(safe_mode)
    env = PointEnv(cfg)
    trainer_ = trainer.make_train(cfg, env)
    state = jax.jit(trainer_.init)(jax.random.PRNGKey(3))
    policy = make_policy(cfg, env)
    # the restore template (parameters and counters) is the trainer's state's, leaf for leaf
    template = {"params": policy.abstract_params(), **checkpoint.COUNTERS}
    layout = lambda tree: jax.tree.map(lambda a: (a.shape, a.dtype), tree)  # noqa: E731
    assert layout(template) == layout(checkpoint.policy_tree(state))
    # env states where the last action was 4 or 5, so that the safeguard has work to do
    envs = state.env.replace(last_action=jnp.arange(cfg.env.num_envs, dtype=jnp.int32) % 6)
    key = jax.random.PRNGKey(11)
    theirs = jax.jit(lambda p, s: trainer_.act(p, s, key, jnp.int32(0), explore_on=False))(
        state.params, envs
    )
    ours = jax.jit(lambda p, s: policy.act(p, s, key))(state.params, envs)
    for name in theirs._fields:
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name), err_msg=name)
    if safe_mode:
        # the safeguard replaced every attempted dangerous action by an allowed one
        allowed = jax.vmap(env.allowed)(envs)
        assert bool(jnp.all(allowed[jnp.arange(cfg.env.num_envs), ours.action]))
    with pytest.raises(ValueError, match="does not explore"):
        policy.act(state.params, envs, key, explore_on=True)


def test_a_checkpoint_restores_into_the_policy_template(tmp_path):
    cfg = _toy(False)
    env = PointEnv(cfg)
    trainer_ = trainer.make_train(cfg, env)
    state = jax.jit(trainer_.init)(jax.random.PRNGKey(5)).replace(updates=jnp.int32(7))
    with checkpoint.Checkpoints(tmp_path / "ckpt") as ckpts:
        checkpoint.save_state(ckpts, state, cfg)
    with checkpoint.Checkpoints(tmp_path / "ckpt", read_only=True) as ckpts:
        restored = checkpoint.restore_policy(ckpts, make_policy(cfg, env).abstract_params(), 7)
    assert int(restored["updates"]) == 7
    jax.tree.map(np.testing.assert_array_equal, restored["params"], state.params)
    assert set(restored) == set(checkpoint.POLICY_FIELDS)
