"""What every benchmark script records about where it ran: the device, versions and commit.

The scripts import it as ``benchmarks.common`` with the repository root on ``sys.path`` (each
script puts it there, to import ``mjxwalk`` from the checkout too), never through each other's
folders.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def git_commit() -> str | None:
    """The short commit of the checkout, with ``+dirty`` when tracked files differ from it;
    None outside a git checkout (or without git)."""
    run = {"cwd": REPO, "capture_output": True, "text": True, "check": True}
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], **run).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], **run
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


def run_header() -> dict:
    """The device (``platform:kind``), jax and mujoco versions and commit a JSON header starts
    with. JAX and MuJoCo are imported here, after the script has imported ``mjxwalk`` (which
    imports ``mujoco.mjx`` first, without the Warp noise)."""
    import jax
    import mujoco

    device = jax.devices()[0]
    return {
        "device": f"{device.platform}:{getattr(device, 'device_kind', '')}",
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "commit": git_commit(),
    }
