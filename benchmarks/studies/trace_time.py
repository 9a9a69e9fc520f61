"""How long a low-level ablation row's programs take to trace (host time, holding the GIL).

For each row of ``low_level_ablation.py`` asked for, in one process and in order: building the
trainer, tracing and lowering its ``init`` and ``chunk``, and the evaluation's ``start`` and
rollout ``advance`` (``mjxwalk.evaluate``'s). No XLA compile: this is the part that threads
cannot share. Rows after the first of a process reuse whatever the process traced before.

    python benchmarks/studies/trace_time.py --rows 4,8 --json trace.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from benchmarks import low_level_ablation as ablation  # noqa: E402
from benchmarks.common import git_commit  # noqa: E402
from mjxwalk import config as config_lib  # noqa: E402
from mjxwalk import evaluation  # noqa: E402
from mjxwalk import trainer as trainer_lib  # noqa: E402


def row_times(overrides: list[str], num_envs: int, trials: int) -> dict:
    """Seconds to build and to trace and lower each of one row's four programs."""
    cfg = config_lib.load(ablation.PAPER, [*overrides, f"env.num_envs={num_envs}"])
    cfg = config_lib.resolve(cfg, jax.default_backend())
    out, t = {}, time.monotonic()
    trainer = trainer_lib.make_train(cfg)
    out["make_train"], t = time.monotonic() - t, time.monotonic()
    key = jax.random.PRNGKey(0)
    trainer.jit_init().lower(key)
    state = jax.eval_shape(trainer.jit_init(), key)
    out["init"], t = time.monotonic() - t, time.monotonic()
    trainer.jit_chunk().lower(state)
    out["chunk"] = time.monotonic() - t
    eval_trainer = trainer_lib.make_train(evaluation.with_goal_distance(cfg, 5.0))
    rollout = evaluation.make_rollout(eval_trainer, trials, 100, eval_trainer.env.substeps)
    t = time.monotonic()
    carry = jax.eval_shape(rollout.start, key, jnp.int32(0))
    out["eval_start"], t = time.monotonic() - t, time.monotonic()
    jax.jit(rollout.advance).lower(state.params, carry, jnp.int32(5))
    out["eval_advance"] = time.monotonic() - t
    out["total"] = sum(out.values())
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default="4,8", help="ablation row indices, in this order")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--json", help="write the rows here")
    args = parser.parse_args(argv)
    rows = ablation.all_rows()
    try:
        picked = [int(i) for i in args.rows.split(",")]
        chosen = [rows[i] for i in picked]
    except (ValueError, IndexError):
        parser.error(f"--rows takes indices 0 to {len(rows) - 1}, got {args.rows!r}")
    results = []
    for index, (name, overrides) in zip(picked, chosen, strict=True):
        times = row_times(overrides, args.num_envs, args.trials)
        print(f"row {index} ({name}): " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))
        results.append({"row": index, "name": name, "seconds": times})
    if args.json:
        report = {
            "device": jax.devices()[0].device_kind,
            "jax": jax.__version__,
            "python": platform.python_version(),
            "commit": git_commit(),
            "num_envs": args.num_envs,
            "trials": args.trials,
            "rows": results,
        }
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
