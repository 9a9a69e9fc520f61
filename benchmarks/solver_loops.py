"""The MJX Newton/CG solver's outer loop with a fixed trip count, for measurement only.

mujoco-mjx 3.17.0 (``mujoco/mjx/_src/solver.py``, ``solve``) runs its iterations in a
``jax.lax.while_loop`` whose condition is "fewer than ``opt.iterations`` iterations, and the cost
still improving by ``opt.tolerance``" (with ``opt.iterations == 1`` it calls the body once, with no
loop). Nothing in ``mjx.Model.opt`` asks for a fixed trip count: ``opt.tolerance = 0`` makes every
copy run all ``opt.iterations`` iterations, but the loop stays a data-dependent ``while``, and on a
GPU XLA copies each iteration's condition to the host to decide whether to go on (one
device-to-host copy and stream sync per iteration). ``disableflags`` has no bit for it either.
The line search is already a fixed-length ``lax.scan`` over ``opt.ls_iterations`` with a
``lax.cond`` inside (under ``vmap``: a select).

Under ``vmap`` a ``while_loop`` with a batched condition already runs the body for the whole batch
and keeps each copy's old state once that copy is done, until every copy is. So the same solver
with a fixed trip count computes the same numbers: ``opt.iterations`` passes of
``cond(x) ? body(x) : x``. Two forms, chosen per trace:

- ``"fixed"``: a ``lax.fori_loop`` with static bounds (a scan: an XLA while loop whose trip count
  is known at compile time, which XLA's GPU runtime can run without asking the host);
- ``"unroll"``: the same passes written out, so the program has no solver loop at all (more code,
  and XLA may fuse across iterations).

Nothing here forks MJX: ``solver_loop(mode, iterations)`` swaps ``jax.lax.while_loop`` for the
duration of a trace (``jit(...).lower(...)``), and only for the loop whose body is MJX's solver
body; every other while loop is passed through. A function already traced under another mode
must be re-jitted (see ``physics.py``), or JAX's trace cache would hand back the old program.
"""

from __future__ import annotations

import contextlib

import jax

MODES = ("while", "fixed", "unroll")
_SOLVER_MODULE = "mujoco.mjx._src.solver"


def _is_solver_body(body_fun) -> bool:
    return getattr(body_fun, "__module__", "") == _SOLVER_MODULE and (
        getattr(body_fun, "__qualname__", "").startswith("solve.")
    )


@contextlib.contextmanager
def solver_loop(mode: str, iterations: int):
    """Within the block, MJX's solver loop runs ``iterations`` passes in the form ``mode``.

    Yields a list that counts the solver loops replaced, so a caller can check that the swap hit
    (zero means this MJX version built its solver differently, and the row measures nothing new).
    """
    if mode not in MODES:
        raise ValueError(f"solver loop mode must be one of {MODES}, got {mode!r}")
    replaced: list[int] = []
    if mode == "while":
        yield replaced
        return
    original = jax.lax.while_loop

    def while_loop(cond_fun, body_fun, init_val):
        if not _is_solver_body(body_fun):
            return original(cond_fun, body_fun, init_val)
        replaced.append(iterations)

        def one_pass(val):
            # cond_fun includes MJX's own "niter < opt.iterations" test, so a copy that
            # converged early keeps its state exactly as the while loop would.
            return jax.lax.cond(cond_fun(val), body_fun, lambda v: v, val)

        if mode == "unroll":
            for _ in range(iterations):
                init_val = one_pass(init_val)
            return init_val
        return jax.lax.fori_loop(0, iterations, lambda _, v: one_pass(v), init_val)

    jax.lax.while_loop = while_loop
    try:
        yield replaced
    finally:
        jax.lax.while_loop = original
