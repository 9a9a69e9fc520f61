"""The starts the step generator fell from (issue 17) stay up, and fall again without the fix.

The high-level evaluation's starts of seed 0 (40 trials: ``Scene.start`` from
``split(split(PRNGKey(0))[0], 40)``, as ``mjxwalk.evaluation.rollout`` makes them):

- trials 1 and 4 fell at their first action, a right turn (5), from the start itself;
- after 200 physics steps (1 s) at the ``stand`` targets, trial 8 fell at every action and
  trial 18 at the right turn too (12-15 of the 40 fell at each action).

The cause: the standing robot rocks fore and aft, so a footstep starts with a CoM error of 1-2 cm,
and ``balance_shift`` fed it back at once, a jump of 3-4 cm in the planned pelvis at the first
control step. ``BalanceGains.start_blend`` blends that start error in. Each case runs under the
shipped gains and under ``start_blend=0`` (the feedback before the fix) in one program, so the
test also shows that the blend is what keeps them up.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from mjxwalk import config as config_lib
from mjxwalk.env import stepgen
from mjxwalk.env.step_level import StepLevelEnv
from tests.conftest import REPO

TRIALS = 40
#: (trial, physics steps held at the stand targets first, action)
CASES = ((1, 0, 5), (4, 0, 5), (8, 200, 0), (18, 200, 5))


@pytest.fixture(scope="module")
def outcome():
    """Per case and gains (shipped, then ``start_blend=0``): the largest torso tilt (degrees)
    and the lowest pelvis height (m) during the action."""
    cfg = config_lib.load(REPO / "configs" / "high_level.yaml")
    env = StepLevelEnv(cfg)
    reset_key, _ = jax.random.split(jax.random.PRNGKey(0))
    keys = jax.random.split(reset_key, TRIALS)[jnp.asarray([c[0] for c in CASES])]
    held = jnp.asarray([c[1] for c in CASES])
    actions = jnp.asarray([c[2] for c in CASES], jnp.int32)
    shipped = env.gains
    gains = jax.tree.map(
        lambda *x: jnp.asarray(x, jnp.float32),
        shipped,
        dataclasses.replace(shipped, start_blend=0.0),
    )
    most_held = max(c[1] for c in CASES)

    def one(key, n_held, action, gains):
        data = env.reset(key).data

        def hold(d, i):  # the stand targets stay in ctrl; cases that hold less stop early
            stepped = mjx.step(env.mjx_model, d)
            return jax.tree.map(lambda a, b: jnp.where(i < n_held, a, b), stepped, d), None

        data = jax.lax.scan(hold, data, jnp.arange(most_held))[0]
        _, trace = stepgen.rollout_action(
            env.mjx_model, env.gait, gains, env.bodies, data, action, env.substeps
        )
        tilt = jnp.degrees(jnp.arccos(jnp.clip(trace.torso_up_z, -1.0, 1.0)))
        return jnp.max(tilt), jnp.min(trace.pelvis_pos[:, 2])

    per_gains = jax.vmap(one, in_axes=(None, None, None, 0))
    tilt, low = jax.jit(jax.vmap(per_gains, in_axes=(0, 0, 0, None)))(keys, held, actions, gains)
    return np.asarray(tilt), np.asarray(low), cfg.env


def _by_case(values: np.ndarray) -> dict:
    return dict(zip(CASES, values.round(3).tolist(), strict=True))


def test_the_starts_that_fell_stay_up(outcome):
    tilt, low, env = outcome
    # Upright throughout: the torso within 10 degrees (the fall rule, fall_tilt_deg, is 60).
    assert (tilt[:, 0] < 10.0).all(), _by_case(tilt[:, 0])
    assert (low[:, 0] > env.fall_pelvis_z).all(), _by_case(low[:, 0])


def test_without_the_start_blend_they_fall(outcome):
    """Without the blend every case is jolted past 12 degrees (with it, 6 at most), and at least
    three fall: on jax 0.9.2's CPU, trials 1, 8 and 18. Trial 4 tilts to about 16 degrees and,
    in this batch of 8, recovers; in the evaluation's batch of 40 it fell (MJX's float32 sums
    differ with the batch's shape, and this case is on the edge)."""
    tilt, low, env = outcome
    assert (tilt[:, 1] > 12.0).all(), _by_case(tilt[:, 1])
    fell = (tilt[:, 1] > env.fall_tilt_deg) | (low[:, 1] < env.fall_pelvis_z)
    assert fell.sum() >= 3, _by_case(tilt[:, 1])
