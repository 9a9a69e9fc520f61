"""One trainer over several devices and hosts, on JAX's own runtime: a ``data`` mesh axis.

What is sharded and what is not (``Trainer.state_sharding``):

* the env batch (every leaf of ``TrainState.env``, leading axis ``env.num_envs``) and the replay
  memory (``TrainState.replay``: storage, and each env group's ring counters) are split over the
  ``data`` axis: device ``d`` of ``D`` holds envs ``[d E/D, (d+1) E/D)`` and the replay groups of
  those envs;
* parameters, the acting and target copies, the optimiser state, the key and the counters are
  replicated.

Each iteration, every device steps its own envs (``shard_map`` of the env's step), adds their
transitions to its own replay groups, and draws its own ``minibatch / D`` rows of every
minibatch from them (sample ``j`` of a minibatch comes from replay group ``j // (minibatch / G)``,
``mjxwalk.agent.replay.GroupedReplay``). The TD loss is the mean over the whole (global)
minibatch, so its gradient is the average of the devices' gradients: XLA inserts the all-reduce
(GSPMD), and every device applies the same update to its copy of the parameters. The effective
batch size of an update is ``train.minibatch`` whatever the device count; a device computes
``minibatch / D`` rows of it.

Random keys are drawn for global indices: env ``i`` acts and resets with row ``i`` of
``split(key, num_envs)``, and minibatch row ``j`` with the ``j``-th draw of the update's key
(JAX's partitionable threefry computes each device's rows locally). So a run with the same config
gives the same numbers, up to float summation order, on 1, 2 or 4 devices, or on 2 hosts of 2.

Multi-host runs call ``jax.distributed.initialize`` (``initialize_distributed``); the mesh then
spans every device of every process, and only process 0 writes metrics and checkpoints.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.experimental import multihost_utils

# replay_groups and check_divisible are the config's plan (mjxwalk.config.plan); named here too
from mjxwalk.config import Config, ConfigError, check_divisible, replay_groups
from mjxwalk.errors import UserError

__all__ = [
    "AXIS",
    "check_divisible",
    "device_count",
    "initialize_distributed",
    "is_writer",
    "make_mesh",
    "replay_groups",
    "to_host",
]

AXIS = "data"


def initialize_distributed(coordinator, num_processes, process_id) -> bool:
    """Joins a multi-process run when any of the three is given; returns whether it did.

    CPU devices exchange data through gloo (JAX's CPU collectives); GPUs use NCCL as usual.
    """
    if coordinator is None and num_processes is None and process_id is None:
        return False
    if None in (coordinator, num_processes, process_id):
        raise UserError("a multi-host run needs --coordinator, --num-processes and --process-id")
    if not 0 <= process_id < num_processes:
        raise UserError(f"--process-id must be in [0, {num_processes}), got {process_id}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=coordinator, num_processes=num_processes, process_id=process_id
    )
    return True


def device_count(cfg: Config) -> int:
    """The devices ``train.devices`` asks for, checked against those JAX sees."""
    available = jax.device_count()
    wanted = cfg.train.devices
    if wanted == "auto":
        return available
    if wanted > available:
        raise ConfigError(
            f"config.train.devices is {wanted}, but JAX sees {_count(available, 'device')}"
        )
    if jax.process_count() > 1 and wanted != available:
        raise ConfigError(
            f"config.train.devices must be 'auto' or {available} (every device of every"
            f" process) in a multi-host run, got {wanted}"
        )
    return wanted


def make_mesh(cfg: Config):
    """The 1-D ``data`` mesh over the config's devices (``train.devices``)."""
    n = device_count(cfg)
    check_divisible(cfg, n)
    return jax.sharding.Mesh(np.asarray(jax.devices()[:n]), (AXIS,))


def is_writer() -> bool:
    """Whether this process writes the run's outputs (process 0 of a multi-host run)."""
    return jax.process_index() == 0


def to_host(tree):
    """``tree`` as host numpy arrays, gathered from every process (a collective: every process
    calls it). In a single process the arrays are returned as they are."""
    if jax.process_count() == 1:
        return tree
    return multihost_utils.process_allgather(tree, tiled=True)


def _count(n: int, noun: str) -> str:
    """``1 device``, ``2 devices``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"
