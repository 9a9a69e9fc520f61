"""What ``sim.physics_step`` and ``sim.physics_forward`` (MJX traced once per process) guarantee:
on the walk config, the evaluation's traced step (``step_traced``, a scan of blocks that records
poses) computes bitwise what the training step computes. With ``mjx.step`` inline XLA fused the
two scans differently: after 10 steps 52 of 118 state leaves differed (qpos by 5e-7), and trial
outcomes drifted apart within seconds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk import config as config_lib
from mjxwalk import render
from tests.conftest import REPO

STEPS, BATCH = 10, 4


def test_the_evaluations_traced_step_is_the_training_step_on_the_walk_config(mj_model, mjx_model):
    from mjxwalk.env.low_level import LowLevelEnv

    cfg = config_lib.load(REPO / "configs" / "low_level_walk.yaml", [f"env.num_envs={BATCH}"])
    env = LowLevelEnv(config_lib.resolve(cfg, "cpu"), mj_model, mjx_model)
    # what mjxwalk.evaluate records: at 50 Hz one block of all 4 sub-steps, a scan inside a scan
    # where the training step has one flat scan
    every = render.frame_interval(env.substeps, env.dt)
    assert (env.substeps, every) == (4, 4)
    start = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), BATCH))
    # every walking joint told to increase, so the robot moves
    action = jnp.full(BATCH, jnp.uint32(sum(1 << (2 * i) for i in range(15))))
    plain = jax.jit(jax.vmap(env.step))
    traced = jax.jit(jax.vmap(lambda s, a: env.step_traced(s, a, every)[0]))
    a = b = start
    for _ in range(STEPS):
        a, b = plain(a, action), traced(b, action)
    assert float(jnp.abs(a.data.qpos - start.data.qpos).max()) > 1e-3
    same = jax.tree.map(
        lambda x, y: np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True), a, b
    )
    differ = [
        jax.tree_util.keystr(p) for p, ok in jax.tree_util.tree_leaves_with_path(same) if not ok
    ]
    assert not differ, differ
