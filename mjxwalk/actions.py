"""The low-level action code (Sec. 3.6.1): 15 two-bit fields in one ``uint32``.

Field ``i`` (bits ``2i`` and ``2i + 1``, lowest bits first) commands walking joint ``i`` in the
order of ``mjxwalk.atlas.WALKING_JOINT_NAMES`` (left leg hpz..akx, right leg hpz..akx, back bkz,
bky, bkx):

- ``0b00``: keep the joint's target;
- ``0b01``: increase it by a step (5% of the joint's range by default);
- ``0b10``: decrease it by a step;
- ``0b11``: invalid. It is decoded as keep, and ``invalid_fields`` counts it so that the metrics
  can report it. The paper leaves the value undefined.

Bits 30 and 31 are unused and ignored by ``decode``. The network sees the decoded values
{0, +1, -1} (keep, increase, decrease).

The code is shared knowledge, not an env's: the low-level env decodes it into servo targets, the
agent builds and scores codes, shaping converts demonstrations into them. So it stands beside
``atlas.py``, below all three.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxwalk.atlas import WALKING_JOINT_NAMES

#: Fields in a code: one per walking joint, 15.
NUM_JOINTS = len(WALKING_JOINT_NAMES)
#: Every action of the low-level space: 3 ** 15.
NUM_ACTIONS = 3**NUM_JOINTS
KEEP, INCREASE, DECREASE, INVALID = 0b00, 0b01, 0b10, 0b11

_SHIFTS = 2 * jnp.arange(NUM_JOINTS, dtype=jnp.uint32)


def fields(code: jax.Array) -> jax.Array:
    """The 15 two-bit fields of ``code`` (uint32, any leading shape) -> uint32 (..., 15)."""
    code = jnp.asarray(code, jnp.uint32)
    return (code[..., None] >> _SHIFTS) & jnp.uint32(0b11)


def decode(code: jax.Array) -> jax.Array:
    """uint32 code -> float32 (..., 15) joint directions in {0, +1, -1}; ``0b11`` reads as 0."""
    f = fields(code)
    return jnp.where(f == INCREASE, 1.0, jnp.where(f == DECREASE, -1.0, 0.0)).astype(jnp.float32)


def invalid_fields(code: jax.Array) -> jax.Array:
    """How many fields of ``code`` hold the invalid value ``0b11`` -> int32 (...)."""
    return jnp.sum(fields(code) == INVALID, axis=-1, dtype=jnp.int32)


def encode(values: jax.Array) -> jax.Array:
    """Joint directions (..., 15) in {0, +1, -1} (any numeric dtype) -> uint32 code (...).

    Positive values encode increase, negative ones decrease and zero keep, so ``encode(decode(c))``
    clears invalid fields and the unused top bits.
    """
    values = jnp.asarray(values)
    f = jnp.where(values > 0, INCREASE, jnp.where(values < 0, DECREASE, KEEP)).astype(jnp.uint32)
    return jnp.sum(f << _SHIFTS, axis=-1, dtype=jnp.uint32)


def random_code(key: jax.Array) -> jax.Array:
    """A uniformly random action of the 3 ** 15 valid ones, as a uint32 code."""
    values = jax.random.randint(key, (NUM_JOINTS,), -1, 2)
    return encode(values)
