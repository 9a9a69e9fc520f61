"""Which MJX implementation steps the physics (``sim.impl``), and whether it can run here.

``jax`` is MJX's JAX implementation, which runs on any JAX device. ``warp`` is MJX-Warp (MuJoCo
Warp's CUDA kernels called from JAX), which needs the ``warp-lang`` package and an NVIDIA GPU.
MJX itself would also run Warp's kernels on the CPU, but only as a slow debugging path (its
first step compiles every kernel for the host, minutes on a small machine), so a config that asks
for Warp on anything but a CUDA device is refused rather than run at a crawl.
"""

from __future__ import annotations

import jax

from mjxwalk.errors import ConfigError

IMPLS = ("jax", "warp")
#: The install line for MJX-Warp: mujoco-mjx's own ``warp`` extra pins the warp-lang release
#: that its bundled MuJoCo Warp was built against.
WARP_INSTALL = 'pip install "mujoco-mjx[warp]"'


def warp_installed() -> bool:
    """Whether MJX found ``warp-lang`` when it was imported (``mujoco.mjx.warp``)."""
    from mujoco.mjx import warp as mjx_warp

    return bool(mjx_warp.WARP_INSTALLED)


def cuda_device() -> bool:
    """Whether JAX's default device is an NVIDIA (CUDA) GPU, the only kind MJX-Warp runs fast on."""
    try:
        return jax.devices()[0] in jax.devices("cuda")
    except RuntimeError:  # no CUDA backend in this process (a CPU, or another GPU maker's)
        return False


def check(impl: str, where: str = "config.sim.impl") -> None:
    """Raises ``ConfigError`` (one line, naming ``where``) if ``impl`` cannot run on this machine.

    The schema has already checked that ``impl`` is one of ``IMPLS``.
    """
    if impl != "warp":
        return
    if not warp_installed():
        raise ConfigError(f"{where} is 'warp', but warp-lang is not installed ({WARP_INSTALL})")
    if not cuda_device():
        device = jax.devices()[0]
        raise ConfigError(
            f"{where} is 'warp', which needs an NVIDIA GPU, but JAX's default device is "
            f"{device.platform} ({device.device_kind}); use 'jax' there"
        )
