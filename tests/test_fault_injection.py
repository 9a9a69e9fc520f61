"""Fault injection (issue 19, part 4): a NaN env in a batch, and an update that would overflow.

``test_a_nan_env_restarts_alone_and_stays_out_of_the_memory``: one chunk of the tiny config with
64 envs on the CPU, run three times from one initial state by one compiled chunk program:

- **clean**: the initial state as it is;
- **nan**: env ``K``'s physics state (``qpos`` and ``qvel``) set to NaN;
- **marked**: env ``K``'s physics left finite, but its first transition flagged ``invalid`` by the
  test's ``MarkInvalid`` wrapper, and its step count put at the time limit, so that the env's own
  auto-reset starts its next episode with the same reset key as the NaN does.

*marked* is the run "without the NaN" in which env ``K``'s transition is kept out by the invalid
flag alone, with every number finite. Everything the learner sees must then be the same bits in
*nan* and *marked*: the replay memory, the parameters, the optimiser state and every env state.
Any NaN that leaked past the flag, into the memory, a minibatch, a loss or another env, would
make them differ. Against *clean*, the other 63 envs must be the same bits (the acting
parameters stay fixed within the chunk, so their actions and keys do not depend on learning),
the memory must hold *clean*'s transitions minus env ``K``'s first, and the parameters must
differ (the missing transition did matter, so the equality with *marked* is not trivially true).

``test_an_update_that_would_make_a_parameter_non_finite_is_skipped_and_counted``: the toy
``PointEnv`` with plain SGD at a learning rate of 1e38 (finite in float32) and a memory of
transitions whose reward is 1e6: the loss (about 1e12) and the gradient are finite, but
1e38 times the gradient is not. Before the guard checked the new parameters, such an update was
taken (``skipped`` False) and left parameters of +-inf.

Measured on the 2-core CPU (shared with other runs, load 3 to 7). The NaN test: with the
persistent compilation cache empty, 184 s (the compiles of ``init`` and of the 64-env chunk, most
of it); with it warm, about 60 s (tracing and loading the two programs 30 s or more, each chunk
run 3 s). The update test: 34 s cold (three small programs of the toy env), 3 s warm.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from mjxwalk import chunk_metrics
from mjxwalk import config as config_lib
from mjxwalk import trainer as trainer_lib
from mjxwalk.env import low_level

from .conftest import REPO, TINY_CONFIG
from .testing_envs import NUM_ACTIONS, PointEnv

TINY_HIGH = REPO / "tests" / "data" / "tiny_high.yaml"

NUM_ENVS = 64
K = 37  # the faulty env: any one will do; not the first or last, so slicing mistakes show
CHUNK_UPDATES = 4  # 2 iterations of 2 updates; the memory is warm after the first step


@struct.dataclass
class MarkedState(low_level.EnvState):
    mark_invalid: jax.Array  # () bool: flag the next step's transition invalid


class MarkInvalid:
    """``LowLevelEnv`` with one more state flag, ``mark_invalid``: a step from a state with the
    flag set returns the env's own transition, physics untouched, flagged ``invalid``, and clears
    the flag. Everything else is the wrapped env's, bit for bit (the wrapper only moves fields)."""

    def __init__(self, env: low_level.LowLevelEnv):
        self.env = env

    def __getattr__(self, name):  # the Env protocol's other members are the wrapped env's
        return getattr(self.env, name)

    @staticmethod
    def _wrap(state: low_level.EnvState, flag: jax.Array) -> MarkedState:
        fields = {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}
        return MarkedState(**fields, mark_invalid=flag)

    @staticmethod
    def _unwrap(state: MarkedState) -> low_level.EnvState:
        names = (f.name for f in dataclasses.fields(low_level.EnvState))
        return low_level.EnvState(**{name: getattr(state, name) for name in names})

    def reset(self, key: jax.Array) -> MarkedState:
        return self._wrap(self.env.reset(key), jnp.bool_(False))

    def step(self, state: MarkedState, action, attempted_dangerous=None) -> MarkedState:
        out = self.env.step(self._unwrap(state), action, attempted_dangerous)
        flagged = out.replace(invalid=out.invalid | state.mark_invalid)
        return self._wrap(flagged, jnp.zeros_like(state.mark_invalid))


def _leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def _same_bits(a, b) -> bool:
    """Whether two pytrees (or arrays) hold the same structure, dtypes, shapes and bytes."""
    if jax.tree.structure(a) != jax.tree.structure(b):
        return False
    return all(
        x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        for x, y in zip(_leaves(a), _leaves(b), strict=True)
    )


def _all_finite(tree) -> bool:
    return all(np.all(np.isfinite(x)) for x in _leaves(tree) if np.issubdtype(x.dtype, np.inexact))


@pytest.fixture(scope="module")
def three_runs(mj_model, mjx_model):
    """``{name: (state, summary)}`` after one chunk from the clean, nan and marked states."""
    cfg = config_lib.load(
        TINY_CONFIG,
        [
            f"env.num_envs={NUM_ENVS}",
            # room for both iterations' transitions, in one ring: slots in arrival order
            f"train.replay_capacity={2 * NUM_ENVS}",
            "train.replay_groups=1",
            # the acting parameters stay the initial ones for the whole chunk, so every env's
            # actions (and so the other envs' states) cannot depend on what was learned
            "agent.acting_refresh=64",
        ],
    )
    cfg = config_lib.resolve(cfg, "cpu")
    env = MarkInvalid(low_level.LowLevelEnv(cfg, mj_model, mjx_model))
    trainer = trainer_lib.make_train(cfg, env)
    start = jax.jit(trainer.init)(jax.random.PRNGKey(cfg.seed))
    chunk = trainer.jit_chunk(donate=False)  # one program for all three input states
    e = start.env
    inputs = {
        "clean": e,
        "nan": e.replace(
            data=e.data.replace(
                qpos=e.data.qpos.at[K].set(jnp.nan), qvel=e.data.qvel.at[K].set(jnp.nan)
            )
        ),
        "marked": e.replace(
            mark_invalid=e.mark_invalid.at[K].set(True),
            steps=e.steps.at[K].set(env.max_steps - 1),
        ),
    }
    runs = {}
    for name, env_state in inputs.items():
        state, out = chunk(start.replace(env=env_state))
        runs[name] = (jax.device_get(state), chunk_metrics.summarise(out))
    assert chunk._cache_size() == 1  # the three runs shared one compiled chunk
    return runs


def test_a_nan_env_restarts_alone_and_stays_out_of_the_memory(three_runs):
    (clean, m_clean), (nan, m_nan), (marked, m_marked) = (
        three_runs[name] for name in ("clean", "nan", "marked")
    )
    # counted once: the restarted env's next transition is valid again
    assert m_nan["invalid_transitions"] == 1
    assert m_marked["invalid_transitions"] == 1 and m_clean["invalid_transitions"] == 0
    for m in (m_clean, m_nan, m_marked):
        assert (m["chunk_updates"], m["skipped_updates_chunk"]) == (CHUNK_UPDATES, 0)
    assert _all_finite(nan)  # no NaN left anywhere: params, memory, env states, counters

    # only env K restarted: its episode is one step old, clean's two (no natural end there)
    assert int(clean.env.steps[K]) == 2 and int(nan.env.steps[K]) == 1
    others = np.arange(NUM_ENVS) != K
    for x, y in zip(_leaves(nan.env), _leaves(clean.env), strict=True):
        assert x[others].tobytes() == y[others].tobytes()

    # the memory: clean's transitions but env K's first, in arrival order
    assert (int(clean.replay.size), int(nan.replay.size)) == (2 * NUM_ENVS, 2 * NUM_ENVS - 1)
    for x, y in zip(_leaves(nan.replay.storage), _leaves(clean.replay.storage), strict=True):
        first, second = slice(0, NUM_ENVS - 1), slice(NUM_ENVS - 1, 2 * NUM_ENVS - 1)
        assert x[first].tobytes() == y[:NUM_ENVS][others].tobytes()
        assert x[second][others].tobytes() == y[NUM_ENVS:][others].tobytes()
    # env K's second transition is its new episode's first step (it reached the state env K is
    # in now), not clean's second step
    row = NUM_ENVS - 1 + K
    np.testing.assert_array_equal(nan.replay.storage.next_obs[row], nan.env.final_obs[K])
    np.testing.assert_array_equal(clean.replay.storage.next_obs[row + 1], clean.env.final_obs[K])
    assert not np.array_equal(nan.replay.storage.obs[row], clean.replay.storage.obs[row + 1])

    # the same bits as the run without the NaN whose env K transition was flagged out
    for part in ("params", "opt_state", "target_params", "acting_params", "replay", "env"):
        assert _same_bits(getattr(nan, part), getattr(marked, part)), part
    for counter in ("key", "updates", "iterations", "env_steps", "skipped_updates", "coverage"):
        assert _same_bits(getattr(nan, counter), getattr(marked, counter)), counter
    # and the one transition mattered: with it, clean learned other parameters
    assert not _same_bits(nan.params, clean.params)


def test_an_update_that_would_make_a_parameter_non_finite_is_skipped_and_counted():
    cfg = config_lib.load(
        TINY_HIGH,
        [
            "agent.optimizer=sgd",
            "agent.learning_rate=1.0e38",
            "steps.explorer=epsilon",  # annealing reads the step-level state PointEnv lacks
        ],
    )
    cfg = config_lib.resolve(cfg, "cpu")
    assert cfg.agent.grad_clip == 0  # a clip would bound the step
    trainer = trainer_lib.make_train(cfg, PointEnv(cfg))
    start = jax.jit(trainer.init)(jax.random.PRNGKey(cfg.seed))
    # a full memory of start-state transitions with a reward of 1e6: a large, finite TD error
    n = start.replay.capacity
    memory = start.replay.storage.replace(
        obs=jnp.tile(start.env.obs[:1], (n, 1)),
        next_obs=jnp.tile(start.env.obs[-1:], (n, 1)),
        action=jnp.arange(n, dtype=start.replay.storage.action.dtype) % NUM_ACTIONS,
        reward=jnp.full(n, 1e6, jnp.float32),
    )
    full = jnp.full_like(start.replay.group_size, n // start.replay.groups)
    start = start.replace(replay=start.replay.replace(storage=memory, group_size=full))

    # one update on these rows: the loss is finite, so only the check of the new parameters
    # can stop it
    batch = jax.tree.map(lambda x: x[: cfg.train.minibatch], memory)
    step = jax.jit(trainer.update_step)
    params, opt, skipped, aux = step(
        start.params, start.opt_state, start.target_params, batch, jax.random.PRNGKey(1)
    )
    assert np.isfinite(float(aux["cost"])) and float(aux["cost"]) > 1e11
    assert bool(skipped)
    assert _same_bits(params, start.params) and _same_bits(opt, start.opt_state)

    # a chunk: every update skipped, each one counted, the parameters as they were
    state, out = jax.jit(trainer.chunk)(start)
    m = chunk_metrics.summarise(out)
    updates = cfg.train.iterations_per_chunk * cfg.train.updates_per_iteration
    assert (m["chunk_updates"], m["skipped_updates_chunk"]) == (0, updates)
    assert (int(state.updates), int(state.skipped_updates)) == (0, updates)
    assert m["loss"] is None  # no update taken, so no mean loss
    for part in ("params", "target_params", "acting_params", "opt_state"):
        assert _same_bits(getattr(state, part), getattr(start, part)), part
    assert _all_finite(state.params)
