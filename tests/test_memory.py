"""The up-front memory check (``mjxwalk.memory``): its arithmetic, on stand-in devices."""

from __future__ import annotations

import types

import jax
import numpy as np
import pytest

from mjxwalk import memory
from mjxwalk.errors import UserError


def _device(limit, kind="H100"):
    stats = None if limit is None else {"bytes_limit": limit, "bytes_in_use": 0}
    return types.SimpleNamespace(memory_stats=lambda: stats, device_kind=kind)


def _state(env_bytes: int, replay_bytes: int, params_bytes: int):
    """A stand-in TrainState of float32 leaves with those sizes (each a multiple of 4)."""
    from flax import struct

    @struct.dataclass
    class State:
        params: dict
        env: jax.ShapeDtypeStruct
        replay: tuple
        window: None = None

    def leaf(n):
        return jax.ShapeDtypeStruct((n // 4,), np.float32)

    return State(
        params={"w": leaf(params_bytes)}, env=leaf(env_bytes), replay=(leaf(replay_bytes),)
    )


def test_the_state_is_sized_by_field_and_split_over_devices():
    size = memory.state_size(_state(800, 400, 40))
    assert size.parts == {"params": 40, "env": 800, "replay": 400, "window": 0}
    assert (size.sharded, size.replicated) == (1200, 40)
    assert size.per_device(1) == 1240 and size.per_device(4) == 340
    assert size.per_device(7) == 172 + 40  # the share rounds up
    assert size.largest(2) == "env 800 B, replay 400 B"


def test_typed_keys_count_their_raw_data():
    keys = jax.eval_shape(lambda: jax.random.split(jax.random.key(0), 5))
    assert memory.leaf_bytes(keys) == 5 * 2 * 4


@pytest.mark.parametrize(
    ("n", "expected"),
    [
        (0, "0 B"),
        (1023, "1023 B"),
        (1536, "1.5 KiB"),
        (3 * 2**30, "3.0 GiB"),
        (2**50, "1024.0 TiB"),
    ],
)
def test_format_bytes(n, expected):
    assert memory.format_bytes(n) == expected


def test_accelerators_are_checked_one_by_one():
    size = memory.state_size(_state(8000, 4000, 400))  # 12,000 sharded, 400 replicated
    assert memory.fit_problem(size, [_device(12_400)], None) is None
    assert memory.fit_problem(size, [_device(12_399)], None) == (
        "needs at least 12.1 KiB of device memory for its state (env 7.8 KiB, replay 3.9 KiB,"
        " params 400 B), but the device (H100) has 12.1 KiB"
    )
    # over 4 devices each holds a quarter of the batch and a copy of the parameters
    assert memory.fit_problem(size, [_device(3400)] * 4, None) is None
    assert "but each of 4 devices (H100) has" in memory.fit_problem(size, [_device(3399)] * 4, None)


def test_cpu_devices_share_the_hosts_memory():
    size = memory.state_size(_state(8000, 4000, 400))
    cpus = [_device(None, "cpu")] * 2
    assert memory.fit_problem(size, cpus, host_bytes=12_800) is None  # the batch + 2 copies
    assert memory.fit_problem(size, cpus, host_bytes=12_799) == (
        "needs at least 12.5 KiB of memory for its state (env 7.8 KiB, replay 3.9 KiB,"
        " params 400 B), but the host has 12.5 KiB available"
    )
    assert memory.fit_problem(size, cpus, host_bytes=None) is None  # nothing to compare with


def test_check_fits_is_one_line_naming_the_keys_to_lower():
    with pytest.raises(UserError) as caught:
        memory.check_fits(_state(8000, 4000, 400), [_device(1000)])
    message = str(caught.value)
    assert message.startswith("the run needs at least 12.1 KiB of device memory")
    assert message.endswith("; lower env.num_envs or train.replay_capacity")
    assert "\n" not in message


def test_the_host_reports_some_available_memory():
    available = memory.host_available_bytes()
    assert available is not None and available > 2**20
