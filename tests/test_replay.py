"""The replay ring buffer: masked adds, wrap-around, saturation, sampling, and jit."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk.agent import replay


def _example():
    return {
        "x": jnp.int32(0),
        "obs": jnp.zeros(2, jnp.float32),
        "code": jnp.uint32(0),
        "terminal": jnp.bool_(False),
    }


def _rows(xs):
    """A batch whose every leaf is derived from x, so a row's leaves can be checked together."""
    if isinstance(xs, jax.Array):  # traced inside a scan
        x = xs.astype(jnp.int32)
        return {
            "x": x,
            "obs": jnp.stack([x, -x], axis=1).astype(jnp.float32),
            "code": (x.astype(jnp.uint32) << 3) | jnp.uint32(0x80000000),
            "terminal": x % 2 == 1,
        }
    # Built in numpy so that each new batch shape costs no eager compilation.
    x = np.asarray(list(xs), np.int32)
    return {
        "x": jnp.asarray(x),
        "obs": jnp.asarray(np.stack([x, -x], axis=1).astype(np.float32)),
        "code": jnp.asarray((x.astype(np.uint32) << 3) | np.uint32(0x80000000)),
        "terminal": jnp.asarray(x % 2 == 1),
    }


def _assert_rows_consistent(tree):
    x = np.asarray(tree["x"])
    np.testing.assert_array_equal(tree["obs"], np.stack([x, -x], axis=1))
    np.testing.assert_array_equal(tree["code"], (x.astype(np.uint32) << 3) | 0x80000000)
    np.testing.assert_array_equal(tree["terminal"], x % 2 == 1)


def test_init_shapes_and_validation():
    state = replay.init(_example(), 5)
    assert state.capacity == 5
    assert state.storage["obs"].shape == (5, 2) and state.storage["code"].dtype == jnp.uint32
    assert state.storage["terminal"].dtype == jnp.bool_
    assert int(state.insert_index) == 0 and int(state.size) == 0
    assert state.insert_index.dtype == jnp.int32 and state.size.dtype == jnp.int32
    with pytest.raises(ValueError, match="at least 1, got 0"):
        replay.init(_example(), 0)
    with pytest.raises(ValueError, match="no array leaves"):
        replay.init({}, 4)


def test_masked_adds_wrap_and_saturate_exactly():
    state = replay.init(_example(), 5)
    add = jax.jit(replay.add)

    state = add(state, _rows([10, 11, 12, 13]), jnp.array([True, False, True, True]))
    np.testing.assert_array_equal(state.storage["x"], [10, 12, 13, 0, 0])
    assert (int(state.insert_index), int(state.size)) == (3, 3)

    # Slots 3, 4, then wraps to 0.
    state = add(state, _rows([20, 21, 22]), jnp.array([True, True, True]))
    np.testing.assert_array_equal(state.storage["x"], [22, 12, 13, 20, 21])
    assert (int(state.insert_index), int(state.size)) == (1, 5)

    # Nothing kept: nothing changes.
    before = state
    state = add(state, _rows([90, 91]), jnp.array([False, False]))
    jax.tree.map(np.testing.assert_array_equal, state, before)

    # B = 8 > capacity, 7 kept: only the last 5 kept (33..37) survive, from slot 1 + 2 = 3 on.
    keep = jnp.array([True, False, True, True, True, True, True, True])
    state = add(state, _rows(range(30, 38)), keep)
    np.testing.assert_array_equal(state.storage["x"], [35, 36, 37, 33, 34])
    assert (int(state.insert_index), int(state.size)) == (3, 5)
    _assert_rows_consistent(state.storage)


def test_write_slots_never_target_a_slot_twice():
    # XLA leaves duplicate scatter indices unordered (the CPU happens to apply the last one), so
    # a batch with more kept rows than slots must give each slot to at most one row.
    mask = jnp.array([True, False] + [True] * 10)
    slots = np.asarray(replay.write_slots(jnp.int32(2), mask, 4))
    # 11 kept rows: the last 4 (ranks 7..10, rows 8..11) go to slots (2 + rank) % 4.
    np.testing.assert_array_equal(slots, [4] * 8 + [1, 2, 3, 0])
    written = slots[slots < 4]
    assert len(written) == len(set(written.tolist())) == 4


def _reference_ring(capacity, batches):
    """One transition at a time into a Python list ring."""
    slots, index, size = [0] * capacity, 0, 0
    for xs, mask in batches:
        for x, keep in zip(xs, mask, strict=True):
            if keep:
                slots[index] = x
                index = (index + 1) % capacity
                size = min(size + 1, capacity)
    return slots, index, size


@pytest.mark.parametrize("capacity", [1, 3, 7, 16])
def test_add_matches_one_at_a_time_reference(capacity):
    rng = np.random.default_rng(capacity)
    add = jax.jit(replay.add)
    state = replay.init(_example(), capacity)
    batches, next_x = [], 1
    # One batch shape (so one compilation), larger than the ring; the masks vary from keeping
    # nothing to keeping everything.
    batch = 2 * capacity + 3
    for keep_rate in (0.0, 0.1, 0.5, 1.0, 0.3, 0.05, 0.9, 0.6, 0.2, 0.0, 0.7, 0.4):
        xs = list(range(next_x, next_x + batch))
        next_x += batch
        mask = rng.random(batch) < keep_rate
        batches.append((xs, mask))
        state = add(state, _rows(xs), jnp.asarray(mask))
        slots, index, size = _reference_ring(capacity, batches)
        np.testing.assert_array_equal(state.storage["x"], slots)
        assert (int(state.insert_index), int(state.size)) == (index, size)
    _assert_rows_consistent(state.storage)


def test_counters_stay_in_range_under_scan():
    def body(state, i):
        xs = 7 * i + jnp.arange(7)
        state = replay.add(state, _rows(xs), xs % 3 != 0)
        return state, (state.insert_index, state.size)

    state, (index, size) = jax.jit(lambda s: jax.lax.scan(body, s, jnp.arange(1000)))(
        replay.init(_example(), 5)
    )
    assert int(np.min(index)) >= 0 and int(np.max(index)) < 5
    assert int(size[0]) == 4 and int(np.max(size)) == 5 and int(size[-1]) == 5
    # 7000 rows, those not divisible by 3 kept; the last five kept: 6992, 6994, 6995, 6997, 6998.
    kept = [x for x in range(7000) if x % 3 != 0]
    slots, ref_index, _ = _reference_ring(5, [(kept, [True] * len(kept))])
    np.testing.assert_array_equal(state.storage["x"], slots)
    assert int(state.insert_index) == ref_index


def test_sample_only_returns_written_rows():
    state = replay.init(_example(), 8)
    add = jax.jit(replay.add)
    state = add(state, _rows([7, 8, 9, 10]), jnp.array([True, True, False, True]))
    sample = jax.jit(replay.sample, static_argnums=2)
    batch = sample(state, jax.random.PRNGKey(0), 600)
    assert batch["x"].shape == (600,) and batch["obs"].shape == (600, 2)
    assert batch["code"].dtype == jnp.uint32
    assert set(np.asarray(batch["x"]).tolist()) == {7, 8, 10}  # never an unwritten zero slot
    _assert_rows_consistent(batch)
    counts = np.bincount(np.asarray(batch["x"]), minlength=11)[[7, 8, 10]]
    assert counts.min() > 150  # roughly uniform: 200 each expected

    # Once full and wrapped, every slot is fair game.
    state = add(state, _rows(range(20, 30)), jnp.ones(10, bool))
    batch = sample(state, jax.random.PRNGKey(1), 2000)
    assert set(np.asarray(batch["x"]).tolist()) == set(range(22, 30))
    # Different keys, different minibatches.
    other = sample(state, jax.random.PRNGKey(2), 2000)
    assert not np.array_equal(batch["x"], other["x"])


def test_can_sample_and_bad_inputs():
    state = replay.init(_example(), 10)
    assert not bool(replay.can_sample(state, 1))
    state = replay.add(state, _rows([1, 2, 3]), jnp.ones(3, bool))
    assert bool(replay.can_sample(state, 3)) and not bool(replay.can_sample(state, 4))
    assert bool(jax.jit(replay.can_sample, static_argnums=1)(state, 2))

    with pytest.raises(ValueError, match="batch_size"):
        replay.sample(state, jax.random.PRNGKey(0), 0)
    wrong_dtype = dict(_rows([1]), x=jnp.array([1.0]))
    with pytest.raises(AssertionError, match="dtype"):
        replay.add(state, wrong_dtype, jnp.array([True]))
    with pytest.raises(AssertionError):
        replay.add(state, _rows([1, 2]), jnp.array([1, 1]))  # an int mask, not bool
    with pytest.raises(ValueError, match="leading axis"):
        replay.add(state, dict(_rows([1, 2]), x=jnp.int32(1)), jnp.array([True, True]))
