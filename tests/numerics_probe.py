"""The float32 arithmetic a training run's bits depend on, reduced to one sha256.

``python -m tests.numerics_probe`` prints the hash of a few small programs that exercise what
differs between machines even with the XLA CPU target pinned: fused multiply-adds, LAPACK's
Cholesky factorisation and triangular solve (jaxlib's CPU kernels call scipy's OpenBLAS, which
picks its kernels by the processor), matrix products of the shapes the tiny config's network
has (XLA hands those to Eigen, whose blocking follows the cache sizes), transcendental functions
and a long sum. Two machines whose probes agree compute these bit for bit alike;
``tests/test_refactor_invariance.py`` compares a training run's hash with its pin only where the
probe matches the machine that made the pin.
"""

from __future__ import annotations

import hashlib

import jax
import jax.numpy as jnp
import numpy as np

#: The mass matrix of the Atlas model is 36 x 36, and the tiny config's network takes 328 inputs
#: into 32 units; 8 is its minibatch, 4 its env batch.
DOFS, INPUTS, WIDTH, ROWS = 36, 328, 32, (4, 8)


def _inputs(seed: int = 0) -> dict[str, np.ndarray]:
    """Fixed float32 inputs, drawn by numpy so that they are the same bits everywhere."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((16, DOFS, DOFS)).astype(np.float32)
    return {
        "spd": (a @ a.transpose(0, 2, 1) + DOFS * np.eye(DOFS, dtype=np.float32)).astype(
            np.float32
        ),
        "rhs": rng.standard_normal((16, DOFS, 3)).astype(np.float32),
        "x": rng.standard_normal((max(ROWS), INPUTS)).astype(np.float32),
        "w": (rng.standard_normal((INPUTS, WIDTH)) / np.sqrt(INPUTS)).astype(np.float32),
        "grid": rng.uniform(-3, 3, 4096).astype(np.float32),
        "long": rng.standard_normal(100_000).astype(np.float32),
    }


@jax.jit
def _programs(inputs: dict) -> dict:
    g, x, w = inputs["grid"], inputs["x"], inputs["w"]
    factor = jnp.linalg.cholesky(inputs["spd"])
    return {
        "fma": g * g[::-1] + g[1:].sum() * 1e-3,
        "cholesky": factor,
        "solve": jax.scipy.linalg.cho_solve((factor, True), inputs["rhs"]),
        **{f"dot{rows}": x[:rows] @ w for rows in ROWS},
        "exp": jnp.exp(g),
        "log": jnp.log1p(jnp.abs(g)),
        "sin": jnp.sin(g * 3),
        "cos": jnp.cos(g * 3),
        "tanh": jnp.tanh(g),
        "atan2": jnp.arctan2(g, g[::-1]),
        "sqrt": jnp.sqrt(jnp.abs(g)),
        "pow": jnp.abs(g) ** 1.7,
        "sum": inputs["long"].sum(),
    }


def probe_sha256() -> str:
    """sha256 over every output of ``_programs``, in name order: its name and bytes."""
    out = jax.device_get(_programs(_inputs()))
    digest = hashlib.sha256()
    for name in sorted(out):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(out[name]).tobytes())
    return digest.hexdigest()


if __name__ == "__main__":
    print(probe_sha256())
