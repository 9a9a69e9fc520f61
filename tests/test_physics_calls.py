"""``sim.physics_step`` and ``sim.physics_forward``, the jitted MJX calls the low-level env and
every reset trace once per process, compute bitwise what ``mjx.step`` and ``mjx.forward``
inline compute, in the form the env uses them (a scan of steps under vmap, then a forward)."""

from __future__ import annotations

import jax
import numpy as np
from mujoco import mjx

from mjxwalk import sim

STEPS = 3


def _physics(step, forward, model):
    def run(data):
        data, _ = jax.lax.scan(lambda d, _: (step(model, d), None), data, None, length=STEPS)
        return forward(model, data)

    return jax.jit(jax.vmap(run))


def test_jitted_calls_equal_the_inline_ones(mj_model, mjx_model, atlas_tables):
    start = sim.perturbed_stand(mj_model, mjx_model, atlas_tables, jax.random.PRNGKey(0), 2)
    # the servos pull towards a pose off the start, so the steps move the robot
    start = start.replace(ctrl=start.ctrl + 0.05)
    inline = _physics(mjx.step, mjx.forward, mjx_model)(start)
    called = _physics(sim.physics_step, sim.physics_forward, mjx_model)(start)
    moved = np.abs(np.asarray(inline.qpos) - np.asarray(start.qpos)).max()
    assert moved > 1e-6
    same = jax.tree.map(
        lambda a, b: np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True), inline, called
    )
    assert all(jax.tree.leaves(same)), [
        p for p, ok in jax.tree_util.tree_leaves_with_path(same) if not ok
    ]
