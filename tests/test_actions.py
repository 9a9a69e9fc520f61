"""The low-level action code: bit layout pinned by fixed values, round trips, invalid fields."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk import actions


def values(**joints):
    v = np.zeros(actions.NUM_JOINTS, np.float32)
    for name, val in joints.items():
        v[int(name.removeprefix("j"))] = val
    return v


def test_fixed_codes_pin_the_bit_layout():
    assert int(actions.encode(values(j0=1))) == 1
    assert int(actions.encode(values(j1=-1))) == 8
    assert int(actions.encode(np.ones(15))) == 0x15555555
    assert int(actions.encode(-np.ones(15))) == 0x2AAAAAAA
    assert int(actions.encode(np.zeros(15))) == 0
    # joint 14 occupies bits 28 and 29
    assert int(actions.encode(values(j14=-1))) == 0b10 << 28


def test_decode_of_fixed_codes():
    np.testing.assert_array_equal(actions.decode(jnp.uint32(1)), values(j0=1))
    np.testing.assert_array_equal(actions.decode(jnp.uint32(8)), values(j1=-1))
    np.testing.assert_array_equal(actions.decode(jnp.uint32(0x15555555)), np.ones(15))
    np.testing.assert_array_equal(actions.decode(jnp.uint32(0x2AAAAAAA)), -np.ones(15))


def test_round_trip_on_random_actions_batched_and_jitted():
    rng = np.random.default_rng(0)
    v = rng.integers(-1, 2, size=(1000, 15)).astype(np.float32)
    codes = jax.jit(actions.encode)(v)
    assert codes.dtype == jnp.uint32
    np.testing.assert_array_equal(jax.jit(jax.vmap(actions.decode))(codes), v)
    np.testing.assert_array_equal(actions.encode(actions.decode(codes)), codes)
    # every code of a valid action stays below 2**30
    assert int(codes.max()) < 2**30


def test_invalid_fields_decode_as_keep_and_are_counted():
    code = jnp.uint32((0b11 << 0) | (0b01 << 2) | (0b11 << 20) | (0b10 << 28))
    np.testing.assert_array_equal(actions.decode(code), values(j1=1, j14=-1))
    assert int(actions.invalid_fields(code)) == 2
    assert int(actions.invalid_fields(jnp.uint32(0xFFFFFFFF))) == 15


def test_top_two_bits_are_ignored():
    base = actions.encode(values(j0=1, j7=-1))
    for top in (1 << 30, 1 << 31, 3 << 30):
        code = jnp.uint32(int(base) | top)
        np.testing.assert_array_equal(actions.decode(code), values(j0=1, j7=-1))
        assert int(actions.invalid_fields(code)) == 0


def test_random_code_is_valid_and_keyed():
    codes = jax.vmap(actions.random_code)(jax.random.split(jax.random.PRNGKey(3), 500))
    assert int(jnp.max(actions.invalid_fields(codes))) == 0
    assert int(codes.max()) < 2**30
    # 500 draws from 3**15 actions: all distinct with overwhelming probability
    assert len(np.unique(np.asarray(codes))) == 500
    # each joint takes all three values
    dec = np.asarray(actions.decode(codes))
    for j in range(15):
        assert set(np.unique(dec[:, j])) == {-1.0, 0.0, 1.0}
