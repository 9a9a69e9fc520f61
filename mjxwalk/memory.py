"""Whether a training run's state fits in device memory, estimated before anything is made.

A run whose replay memory or env batch cannot fit would otherwise fail only once the state is
allocated, after the compile, as an out-of-memory abort with no message (``std::bad_alloc`` on a
CPU). ``check_fits`` sizes the state from its shapes alone (``jax.eval_shape`` of the trainer's
``init``: no physics is compiled and nothing of that size is allocated) and compares it with what
the devices have. The estimate is a lower bound (the state alone, without the chunk's working
memory), so a refusal is certain and a pass is no promise.
"""

from __future__ import annotations

import dataclasses
import os

import jax
import numpy as np

from mjxwalk.errors import UserError

#: The TrainState fields with the env batch or the replay slots as their leading axis: a mesh
#: splits these over its devices and replicates the rest (``Trainer.state_sharding``).
SHARDED_FIELDS = ("env", "replay", "window")
_GIB = 2**30


@dataclasses.dataclass(frozen=True)
class StateSize:
    """The bytes of a training state: ``parts`` per TrainState field, and which are sharded."""

    parts: dict[str, int]

    @property
    def sharded(self) -> int:
        return sum(v for k, v in self.parts.items() if k in SHARDED_FIELDS)

    @property
    def replicated(self) -> int:
        return sum(v for k, v in self.parts.items() if k not in SHARDED_FIELDS)

    def per_device(self, devices: int) -> int:
        """The bytes each of ``devices`` devices holds: its share of the batch, and a copy of
        the rest (rounded up: a shard cannot be smaller than its share)."""
        return -(-self.sharded // devices) + self.replicated

    def largest(self, count: int = 3) -> str:
        """The ``count`` largest parts, for the message: ``env 55.9 TiB, replay 1.2 GiB``."""
        top = sorted(self.parts.items(), key=lambda kv: -kv[1])[:count]
        return ", ".join(f"{name} {format_bytes(size)}" for name, size in top if size)


def leaf_bytes(leaf) -> int:
    """The bytes of one abstract (or real) array leaf; a typed PRNG key counts its raw data."""
    shape, dtype = tuple(leaf.shape), leaf.dtype
    if jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
        raw = jax.eval_shape(jax.random.key_data, jax.ShapeDtypeStruct(shape, dtype))
        shape, dtype = raw.shape, raw.dtype
    return int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize


def state_size(abstract) -> StateSize:
    """The size of a TrainState (``jax.eval_shape`` of ``Trainer.init``), field by field."""
    parts = {}
    for field in dataclasses.fields(abstract):
        leaves = [x for x in jax.tree.leaves(getattr(abstract, field.name)) if hasattr(x, "dtype")]
        parts[field.name] = sum(leaf_bytes(x) for x in leaves)
    return StateSize(parts)


def format_bytes(n: int) -> str:
    """``n`` bytes in binary units: ``512 B``, ``1.5 KiB``, ``55.9 TiB``."""
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if value < 1024 or unit == "TiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def host_available_bytes() -> int | None:
    """The host's available memory: ``MemAvailable`` of ``/proc/meminfo`` (free memory plus
    the caches the kernel can drop), else the free pages; None where neither can be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def device_bytes(device) -> int | None:
    """The memory one accelerator may use (``memory_stats()['bytes_limit']``), or None where
    the backend does not say (a CPU device reports no memory stats)."""
    try:
        stats = device.memory_stats()
    except Exception:  # noqa: BLE001 - backends without stats raise various errors
        return None
    limit = (stats or {}).get("bytes_limit")
    return int(limit) if limit else None


def fit_problem(size: StateSize, devices: list, host_bytes: int | None) -> str | None:
    """Why ``size`` cannot fit on ``devices``, or None when it may.

    Accelerators are checked one by one (each holds its share, ``per_device``); CPU devices
    share the host's memory, so their shares and copies together are checked against
    ``host_bytes``. A device that reports no limit is not checked.
    """
    n = len(devices)
    need = size.per_device(n)
    limits = [device_bytes(d) for d in devices]
    if all(limit is not None for limit in limits):
        have = min(limits)
        if need > have:
            kind = devices[0].device_kind
            each = f"each of {n} devices" if n > 1 else "the device"
            return (
                f"needs at least {format_bytes(need)} of device memory for its state"
                f" ({size.largest()}), but {each} ({kind}) has {format_bytes(have)}"
            )
        return None
    if host_bytes is None:
        return None
    need = size.sharded + size.replicated * n
    if need > host_bytes:
        return (
            f"needs at least {format_bytes(need)} of memory for its state ({size.largest()}),"
            f" but the host has {format_bytes(host_bytes)} available"
        )
    return None


def check_fits(abstract, devices: list, host_bytes: int | None = None) -> None:
    """Refuses a run whose state cannot fit in memory, in one line.

    Args:
        abstract: The run's TrainState, abstract (``jax.eval_shape`` of ``Trainer.init``).
        devices: The devices the run uses (``jax.devices()[:n]``).
        host_bytes: The host's available memory, for CPU devices; read from the system when
            None.

    Raises:
        UserError: It cannot fit; the message names what is biggest and what to lower.
    """
    if host_bytes is None:
        host_bytes = host_available_bytes()
    problem = fit_problem(state_size(abstract), devices, host_bytes)
    if problem is not None:
        raise UserError(f"the run {problem}; lower env.num_envs or train.replay_capacity")
