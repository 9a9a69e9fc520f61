"""Process-wide JAX set-up shared by the CLIs, the benchmarks and the tests.

The persistent compilation cache turns the ~30 s MJX compiles on a CPU into a one-time cost per
machine: later processes that compile the same program load it from disk.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

CACHE_ENV = "MJXWALK_JAX_CACHE"


def cache_dir() -> Path:
    """Where compiled programs are kept: ``$MJXWALK_JAX_CACHE``, else ``~/.cache/mjxwalk/jax``."""
    override = os.environ.get(CACHE_ENV)
    if override:
        return Path(override).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mjxwalk" / "jax"


def enable_compilation_cache(path: Path | None = None) -> Path:
    """Turns on JAX's persistent compilation cache for this process (compiles over 1 s)."""
    path = Path(path) if path is not None else cache_dir()
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    # Only programs that took a while to compile: caching every tiny eager op costs more disk reads
    # than it saves.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
