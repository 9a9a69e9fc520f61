"""Experience replay (Appendix A's replay memory D of capacity N) as a ring buffer on the device.

A transition is any pytree of arrays (e.g. ``{"obs", "action", "reward", "terminal",
"next_obs"}``); the buffer stores one array per leaf with a leading ``capacity`` axis, preallocated
by ``init``. ``add`` writes a batch of transitions from the vectorised environments, skipping the
rows whose mask is False, and ``sample`` draws a minibatch uniformly with replacement, as the DQN of
Appendix A does. All functions are pure and jit-able; the state is a frozen pytree.

Why hand-written rather than flashbax: the trainer steps thousands of environments at once and
some of their rows are not real transitions (a copy that was just reset, for instance), so ``add``
must drop rows by a mask without leaving gaps in the ring. A flat item buffer with a masked add is
about a hundred lines, and writing it avoids another dependency that would have to be pinned
against our ``jax<0.10`` (flashbax is not installed here).
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ReplayState:
    """The buffer: ``storage`` leaves have leading axis ``capacity``.

    Attributes:
        storage: pytree shaped like one transition with a leading ``capacity`` axis.
        insert_index: int32 (), the slot the next transition goes to, in ``[0, capacity)``.
        size: int32 (), how many slots hold transitions; saturates at ``capacity``.
    """

    storage: chex.ArrayTree
    insert_index: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        """The number of slots (static: read off the storage shapes)."""
        return jax.tree_util.tree_leaves(self.storage)[0].shape[0]


def init(example_transition: chex.ArrayTree, capacity: int) -> ReplayState:
    """An empty buffer for transitions shaped like ``example_transition``.

    Args:
        example_transition: one unbatched transition (a pytree of arrays); only its shapes and
            dtypes are used, so ``jax.eval_shape`` output also works.
        capacity: number of transitions held (a Python int).

    Returns:
        A ``ReplayState`` with zeroed storage, ``insert_index`` 0 and ``size`` 0.

    Raises:
        ValueError: ``capacity`` < 1, or the transition has no array leaves.
    """
    capacity = int(capacity)
    if capacity < 1:
        raise ValueError(f"replay capacity must be at least 1, got {capacity}")
    leaves = jax.tree_util.tree_leaves(example_transition)
    if not leaves:
        raise ValueError("the example transition has no array leaves to store")
    storage = jax.tree.map(
        lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.result_type(x)), example_transition
    )
    return ReplayState(
        storage=storage,
        insert_index=jnp.zeros((), jnp.int32),
        size=jnp.zeros((), jnp.int32),
    )


def _batch_size(transitions: chex.ArrayTree) -> int:
    leaves = jax.tree_util.tree_leaves(transitions)
    sizes = {leaf.shape[0] if leaf.ndim else None for leaf in leaves}
    if len(sizes) != 1 or None in sizes:
        raise ValueError(f"every leaf of the added transitions needs one leading axis B; {sizes}")
    return sizes.pop()


def write_slots(insert_index: jax.Array, mask: jax.Array, capacity: int) -> jax.Array:
    """The slot each row of a masked add goes to, or ``capacity`` (out of range) to drop it.

    The k-th kept row goes to ``(insert_index + k) % capacity``. Of more than ``capacity`` kept
    rows only the last ``capacity`` get a slot, so no slot is targeted twice.

    Args:
        insert_index: int32 (), the buffer's next slot.
        mask: bool (B,), the rows to keep.
        capacity: the ring size.

    Returns:
        int32 (B,).
    """
    chex.assert_rank(mask, 1)
    chex.assert_type(mask, bool)
    keep = mask.astype(jnp.int32)
    rank = jnp.cumsum(keep) - 1  # 0, 1, ... over the kept rows, in order
    num_kept = jnp.sum(keep)
    # Only the last `capacity` kept rows survive the call; earlier ones would be overwritten.
    write = mask & (rank >= num_kept - capacity)
    # Dropped rows aim one past the end; the scatter's mode="drop" discards them.
    return jnp.where(write, (insert_index + rank) % capacity, capacity).astype(jnp.int32)


def add(state: ReplayState, transitions: chex.ArrayTree, mask: jax.Array) -> ReplayState:
    """Writes the rows of ``transitions`` whose ``mask`` is True, in row order, into the ring.

    The k-th kept row goes to slot ``(insert_index + k) % capacity``, so kept rows land
    contiguously (wrapping at the end) and dropped rows leave no gaps. The oldest transitions are
    overwritten once the ring is full.

    B may exceed the capacity. When more than ``capacity`` rows are kept in one call, only the
    last ``capacity`` of them are written, which leaves exactly what adding them one at a time
    would leave; this also keeps every slot written at most once per call, since XLA does not
    define which of two scatters to one slot wins.

    Args:
        state: the buffer.
        transitions: pytree like the stored transition with a leading axis B on every leaf; the
            dtypes must match the storage (no silent casts).
        mask: bool (B,), True for the rows to keep.

    Returns:
        The new buffer state.
    """
    capacity = state.capacity
    batch = _batch_size(transitions)
    chex.assert_shape(mask, (batch,))
    chex.assert_type(mask, bool)
    chex.assert_trees_all_equal_dtypes(
        transitions, state.storage, custom_message="added transitions must match storage dtypes"
    )
    chex.assert_trees_all_equal_shapes(
        jax.tree.map(lambda x: x[0], transitions), jax.tree.map(lambda x: x[0], state.storage)
    )

    slots = write_slots(state.insert_index, mask, capacity)
    num_kept = jnp.sum(mask, dtype=jnp.int32)
    storage = jax.tree.map(
        lambda buf, rows: buf.at[slots].set(rows, mode="drop"), state.storage, transitions
    )
    # num_kept <= B, so neither sum can overflow int32 for any batch that fits in memory.
    insert_index = ((state.insert_index + num_kept) % capacity).astype(jnp.int32)
    size = jnp.minimum(state.size + num_kept, capacity).astype(jnp.int32)
    return state.replace(storage=storage, insert_index=insert_index, size=size)


def can_sample(state: ReplayState, batch_size: int) -> jax.Array:
    """Whether the buffer holds at least ``batch_size`` transitions (the learning warm-up rule).

    Sampling is with replacement, so this is a policy (do not learn from a handful of
    transitions), not a requirement of ``sample``; pass a larger ``batch_size`` for a longer
    warm-up. Returns a bool array of shape ().
    """
    return state.size >= batch_size


def sample(state: ReplayState, key: jax.Array, batch_size: int) -> chex.ArrayTree:
    """A minibatch drawn uniformly, with replacement, from the filled slots.

    Args:
        state: the buffer; check ``can_sample`` first. From an empty buffer this returns copies
            of slot 0 (zeros) rather than failing, as a jitted program cannot raise.
        key: PRNG key.
        batch_size: rows to draw (a Python int, static).

    Returns:
        A pytree like the stored transition with leading axis ``batch_size``.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be at least 1, got {batch_size}")
    # The filled slots are always [0, size): the ring fills from slot 0 and only wraps when full.
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))
    return jax.tree.map(lambda buf: buf[idx], state.storage)


# --- the grouped buffer: one ring per env group, for sharding over devices -------------------


@struct.dataclass
class GroupedReplay:
    """``G`` rings of ``capacity / G`` slots in one flat storage, one ring per env group.

    Env ``e`` of a batch of ``E`` belongs to group ``e // (E / G)``, and its transitions go to that
    group's ring, slots ``[g * capacity / G, (g + 1) * capacity / G)`` of ``storage``. A minibatch
    of ``M`` rows takes rows ``[g * M / G, (g + 1) * M / G)`` from group ``g``: global sample ``j``
    comes from group ``j // (M / G)``, uniformly over that group's filled slots. The layout does
    not depend on how many devices hold it: with the leading axis sharded over ``D`` devices
    (``D`` divides ``G``), device ``d`` holds groups ``[d * G / D, (d + 1) * G / D)`` whole, adds
    its own envs' transitions and draws its own part of every minibatch, with no communication.
    With ``G = 1`` this is exactly the single ring of ``init``/``add``/``sample``.

    Attributes:
        storage: pytree of arrays with leading axis ``capacity`` (group-major).
        insert_index: int32 (G,), each ring's next slot, in ``[0, capacity / G)``.
        group_size: int32 (G,), each ring's filled slots.
    """

    storage: chex.ArrayTree
    insert_index: jax.Array
    group_size: jax.Array

    @property
    def capacity(self) -> int:
        return jax.tree_util.tree_leaves(self.storage)[0].shape[0]

    @property
    def groups(self) -> int:
        return self.insert_index.shape[0]

    @property
    def size(self) -> jax.Array:
        """int32 (): the transitions held over all groups."""
        return jnp.sum(self.group_size, dtype=jnp.int32)


def init_grouped(example_transition: chex.ArrayTree, capacity: int, groups: int) -> GroupedReplay:
    """An empty grouped buffer of ``groups`` rings (``groups`` must divide ``capacity``)."""
    if groups < 1 or capacity % groups:
        raise ValueError(f"{groups} replay groups do not divide the capacity {capacity}")
    ring = init(example_transition, capacity)
    return GroupedReplay(
        storage=ring.storage,
        insert_index=jnp.zeros(groups, jnp.int32),
        group_size=jnp.zeros(groups, jnp.int32),
    )


def add_grouped(
    state: GroupedReplay, transitions: chex.ArrayTree, mask: jax.Array
) -> GroupedReplay:
    """``add`` for each group: rows ``[g * B / G, (g + 1) * B / G)`` go to ring ``g``.

    Works on any contiguous run of groups with their rows (a device's shard), since no group
    reads another's rows or slots. ``B`` must divide by ``G``.
    """
    groups, capacity = state.groups, state.capacity
    batch = _batch_size(transitions)
    if batch % groups:
        raise ValueError(f"a batch of {batch} rows does not split over {groups} replay groups")
    chex.assert_shape(mask, (batch,))
    chex.assert_type(mask, bool)
    chex.assert_trees_all_equal_dtypes(
        transitions, state.storage, custom_message="added transitions must match storage dtypes"
    )
    per_ring = capacity // groups
    masks = mask.reshape(groups, batch // groups)
    local = jax.vmap(write_slots, in_axes=(0, 0, None))(state.insert_index, masks, per_ring)
    offset = (jnp.arange(groups, dtype=jnp.int32) * per_ring)[:, None]
    slots = jnp.where(local == per_ring, capacity, local + offset).reshape(batch)
    storage = jax.tree.map(
        lambda buf, rows: buf.at[slots].set(rows, mode="drop"), state.storage, transitions
    )
    kept = jnp.sum(masks, axis=1, dtype=jnp.int32)
    return state.replace(
        storage=storage,
        insert_index=((state.insert_index + kept) % per_ring).astype(jnp.int32),
        group_size=jnp.minimum(state.group_size + kept, per_ring).astype(jnp.int32),
    )


def sample_indices(state: GroupedReplay, key: jax.Array, batch_size: int) -> jax.Array:
    """int32 (G, batch_size / G): the slot, within its group's ring, of every minibatch row.

    Row ``j`` of the minibatch is element ``(j // (M / G), j % (M / G))``; its random bits
    depend only on ``key`` and ``j`` (JAX's partitionable threefry), so each device can draw its
    own rows and the draw does not depend on the device count.
    """
    groups = state.groups
    if batch_size < 1 or batch_size % groups:
        raise ValueError(f"a minibatch of {batch_size} does not split over {groups} replay groups")
    high = jnp.maximum(state.group_size, 1)[:, None]
    return jax.random.randint(key, (groups, batch_size // groups), 0, high)


def gather(state: GroupedReplay, indices: jax.Array) -> chex.ArrayTree:
    """The transitions at ``indices`` (G, K) from ``sample_indices``, as (G * K,) rows.

    Like ``add_grouped``, works on any contiguous run of groups (a device's shard)."""
    groups = state.groups
    per_ring = state.capacity // groups
    flat = (indices + (jnp.arange(groups, dtype=jnp.int32) * per_ring)[:, None]).reshape(-1)
    return jax.tree.map(lambda buf: buf[flat], state.storage)


def sample_grouped(state: GroupedReplay, key: jax.Array, batch_size: int) -> chex.ArrayTree:
    """A minibatch with ``batch_size / G`` rows from each group (with ``G = 1``, ``sample``)."""
    return gather(state, sample_indices(state, key, batch_size))
