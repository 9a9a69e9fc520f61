"""Throughput by stage: bare physics, the low-level env on top of it, and the training chunk.

For each batch size, in one process on the default JAX device:

- **bare**: ``sim.rollout`` of the Atlas scene for one command period of physics steps (100 at
  2 Hz and dt = 5 ms), from the env's reset states (``stand`` with jittered joints) with the
  servos holding the keyframe.
  Reported as physics steps/s and as the "bare env steps/s" they would allow (physics steps/s /
  sub-steps): the ceiling for the env.
- **env**: ``jax.jit(jax.vmap(env.step))`` of ``LowLevelEnv`` from ``jax.vmap(env.reset)``
  states, every joint told to keep (action code 0), ``--env-steps`` steps per timed call
  (dispatched back to back, one host sync per call). Reported as env steps/s, its
  physics-steps equivalent, and env / bare: the share of the time left to physics once the
  observation, the reward and the auto-reset (computed every step, taken or not) are added.
- **training**: ``Trainer.chunk`` for the same batch (greedy selection with 45 Q-evaluations per
  env, epsilon-greedy, env steps, replay writes and ``train.updates_per_iteration`` TD updates
  per iteration), ``--env-steps`` iterations per call. Reported as training env steps/s,
  updates/s, and training / bare: the cost of learning on top of physics.
- **baseline**: the paper's architecture (Sec. 3.3.3.1): one env, a Python loop, one update per
  transition, every call synchronous (``measure_baseline``), once per run. The last column,
  training / paper loop, is the vectorised trainer's speed-up over it, from the same run.

Each program is compiled once (timed apart; with the persistent cache on, a cached program shows
its load time) and warmed up by stepping ``--settle-s`` of simulated time (a settled robot steps
faster than a fresh one, so both stages are timed on equally settled states). Then the stages of
one batch are timed ``--repeats`` times each, round-robin (so that a shared machine's drifting
load hits every stage alike); the median call gives the rates, timed after
``block_until_ready``.

    python benchmarks/updates_per_second.py                          # CPU: batch 256
    python benchmarks/updates_per_second.py --batch-sizes 4096,16384,32768 --json ups.json
    python benchmarks/updates_per_second.py --set sim.contacts=feet --env-steps 8
    python benchmarks/updates_per_second.py --quick                  # a smoke run (tests)
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import json
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import run_header  # noqa: E402
from mjxwalk import atlas as atlas_lib  # noqa: E402
from mjxwalk import config as config_lib  # noqa: E402
from mjxwalk import sim  # noqa: E402
from mjxwalk.cli import add_override_flag, run_main  # noqa: E402
from mjxwalk.env.low_level import LowLevelEnv  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

PROG = "updates_per_second"
DEFAULT_CONFIG = REPO / "configs" / "low_level.yaml"


@dataclasses.dataclass
class Stage:
    """One compiled, warmed-up stage of one batch, ready to be timed."""

    call: Callable[[], None]  # one timed call; returns once its results are ready
    info: dict  # compile times and the like, known before timing
    rates: Callable[[float], dict]  # the median seconds of a call -> its throughput figures
    checks: Callable[[], dict] = dict  # figures read from the state after the timed calls


def time_interleaved(stages: dict[str, Stage], repeats: int) -> dict[str, dict]:
    """Times ``repeats`` calls of every stage, round-robin, and returns each stage's figures.

    Round-robin, not stage after stage: on a shared machine the load drifts over minutes, and the
    stages' ratios are the point; interleaving lets every stage see the same drift.
    """
    times = {name: [] for name in stages}
    results = {}
    for _ in range(repeats):
        for name, stage in stages.items():
            if name in results:  # failed earlier
                continue
            try:
                t0 = time.perf_counter()
                stage.call()
                times[name].append(time.perf_counter() - t0)
            except Exception as err:  # out of memory at run time ends that stage only
                results[name] = _error(err)
    for name, stage in stages.items():
        if name in results:
            continue
        median = statistics.median(times[name])
        results[name] = {
            **stage.info,
            "seconds_per_call": median,
            "spread": (max(times[name]) - min(times[name])) / median,
            **stage.rates(median),
            **stage.checks(),
        }
    return results


def reset_batch(env: LowLevelEnv, cfg: config_lib.Config, batch: int):
    """``jax.vmap(env.reset)`` states of ``batch`` episodes, and the compile time of the reset."""
    keys = jax.random.split(jax.random.PRNGKey(cfg.seed), batch)
    t0 = time.perf_counter()
    reset = jax.jit(jax.vmap(env.reset)).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    return jax.block_until_ready(reset(keys)), compile_s


def settle_calls(env: LowLevelEnv, settle_s: float, periods_per_call: int) -> int:
    """Untimed calls that bring a stage's states to at least ``settle_s`` of simulated time.

    Both stages are settled alike because a settled robot steps faster than a fresh one: under
    ``vmap`` the solver stops once every copy has converged, which at small batches happens
    earlier once the start-pose jitter has been worked off (about 10% on a CPU at batch 16).
    """
    return max(1, math.ceil(settle_s / (env.period * periods_per_call) - 1e-9))


def prepare_bare(env: LowLevelEnv, cfg: config_lib.Config, batch: int, settle_s: float) -> Stage:
    """Bare physics: one command period of ``mjx.step`` for the batch, under fixed controls.

    It starts from the env stage's reset states, so that both stages step the same robots.
    """
    atlas, n = env.atlas, env.substeps
    data = reset_batch(env, cfg, batch)[0].data
    jax.block_until_ready(data)
    t0 = time.perf_counter()
    run = sim.rollout.lower(
        env.mjx_model, data, n, sim.trace_interval(n), atlas.pelvis_body, atlas.torso_body
    ).compile()
    compile_s = time.perf_counter() - t0
    box = {"data": data}

    def call():
        # Thread the state through, so every call steps on from where the last one ended.
        box["data"], box["trace"] = run(env.mjx_model, box["data"])
        jax.block_until_ready(box["trace"])

    for _ in range(settle_calls(env, settle_s, 1)):  # warm-up
        call()

    def rates(seconds):
        physics = batch * n / seconds
        return {"physics_steps_per_s": physics, "env_steps_per_s": physics / n}

    return Stage(
        call=call,
        info={"compile_s": compile_s},
        rates=rates,
        checks=lambda: {"finite": bool(np.all(np.asarray(box["trace"]["finite"])))},
    )


def prepare_env(
    env: LowLevelEnv, cfg: config_lib.Config, batch: int, env_steps: int, settle_s: float
) -> Stage:
    """The low-level env: ``env_steps`` batched all-keep steps per call."""
    state, reset_compile_s = reset_batch(env, cfg, batch)

    keep = jnp.zeros(batch, jnp.uint32)
    # ``jax.jit(jax.vmap(env.step))``, the program the tests and the trainer's collection use, so
    # the persistent cache serves it. One call = ``env_steps`` dispatches with no host sync in
    # between (JAX dispatches asynchronously), so the host overhead is one sync per call.
    t0 = time.perf_counter()
    step = jax.jit(jax.vmap(env.step)).lower(state, keep).compile()
    compile_s = time.perf_counter() - t0
    box = {"state": state}

    def call():
        s = box["state"]
        for _ in range(env_steps):
            s = step(s, keep)
        box["state"] = jax.block_until_ready(s)

    for _ in range(settle_calls(env, settle_s, env_steps)):  # warm-up
        call()

    def rates(seconds):
        rate = batch * env_steps / seconds
        return {"env_steps_per_s": rate, "physics_steps_per_s": rate * env.substeps}

    def checks():
        # Falls are reset in place at the same cost, so they do not change the timing; counted to
        # show the batch was standing, as the bare rollout's was.
        final = box["state"]
        return {
            "done_last_step": int(np.sum(np.asarray(final.done))),
            "invalid_last_step": int(np.sum(np.asarray(final.invalid))),
        }

    return Stage(
        call=call,
        info={"reset_compile_s": reset_compile_s, "compile_s": compile_s},
        rates=rates,
        checks=checks,
    )


def measure_training(
    env: LowLevelEnv, cfg: config_lib.Config, batch: int, env_steps: int, settle_s: float
) -> Stage | None:
    """The whole training chunk: ``env_steps`` iterations of greedy selection (45 Q-evaluations
    per env), exploration, env steps, replay writes and ``train.updates_per_iteration`` TD updates
    (each with the greedy builder on the minibatch's next states), in one jitted scan.

    The trainer is built for this batch and ``iterations_per_chunk = env_steps``; the warm-up calls
    fill the replay memory past ``train.min_replay`` so that every timed call updates.
    """
    from mjxwalk import trainer as trainer_lib

    run_cfg = dataclasses.replace(
        cfg,
        env=dataclasses.replace(cfg.env, num_envs=batch),
        train=dataclasses.replace(cfg.train, iterations_per_chunk=env_steps),
    )
    trainer = trainer_lib.make_train(run_cfg, env)
    state = jax.block_until_ready(jax.jit(trainer.init)(jax.random.PRNGKey(cfg.seed)))
    t0 = time.perf_counter()
    run = jax.jit(trainer.chunk, donate_argnums=0).lower(state).compile()
    compile_s = time.perf_counter() - t0
    box = {"state": state, "updates": 0}

    def call():
        before = int(box["state"].updates)
        box["state"], _ = run(box["state"])
        box["updates"] = int(jax.block_until_ready(box["state"].updates)) - before

    warm = max(
        settle_calls(env, settle_s, env_steps),
        math.ceil((cfg.train.min_replay + 1) / (batch * env_steps)) + 1,
    )
    for _ in range(warm):
        call()

    def rates(seconds):
        rate = batch * env_steps / seconds
        return {
            "env_steps_per_s": rate,
            "physics_steps_per_s": rate * env.substeps,
            "updates_per_s": box["updates"] / seconds,
            "updates_per_call": box["updates"],
        }

    def checks():
        final = box["state"]
        return {
            "skipped_updates": int(final.skipped_updates),
            "minibatch": cfg.train.minibatch,
            "updates_per_iteration": cfg.train.updates_per_iteration,
        }

    return Stage(call=call, info={"compile_s": compile_s}, rates=rates, checks=checks)


def measure_baseline(env: LowLevelEnv, cfg: config_lib.Config, steps: int, repeats: int) -> dict:
    """The architecture the paper implies (Sec. 3.3.3.1): one env, a Python loop, one update per
    transition in arrival order, no replay, every call synchronous.

    Each step selects an action with the 45-evaluation builder and epsilon-greedy, steps the one
    env, then takes one TD update on that single transition, waiting for each result before the
    next call (the paper's ROS services were synchronous too). The same jitted pieces as the
    trainer, so the ratio to the training stage is the gain from vectorising and scanning alone.
    Returns env steps/s (= updates/s) as the median of ``repeats`` loops of ``steps`` steps.
    """
    from mjxwalk import trainer as trainer_lib

    run_cfg = dataclasses.replace(
        cfg,
        env=dataclasses.replace(cfg.env, num_envs=1),
        train=dataclasses.replace(cfg.train, mode="paper", iterations_per_chunk=1),
    )
    trainer = trainer_lib.make_train(run_cfg, env)
    ts = jax.block_until_ready(jax.jit(trainer.init)(jax.random.PRNGKey(cfg.seed)))
    t0 = time.perf_counter()

    def act(params, obs, key, updates):
        greedy_key, explore_key = jax.random.split(key)
        action, _, _ = trainer.greedy(params, obs[None], greedy_key)
        action, _ = trainer.explorer(explore_key, action[0], updates)
        return action

    act = jax.jit(act)
    step = jax.jit(env.step)
    update = jax.jit(trainer.update_step)
    state = jax.tree.map(lambda x: x[0], ts.env)
    params, opt_state = ts.params, ts.opt_state
    key = jax.random.PRNGKey(cfg.seed + 1)

    def loop(n):
        nonlocal state, params, opt_state, key
        for i in range(n):
            key, act_key, update_key = jax.random.split(key, 3)
            action = act(params, state.obs, act_key, jnp.int32(i))
            after = step(state, action)
            batch = jax.tree.map(
                lambda x: x[None], trainer_lib.make_transition(state, action, after)
            )
            params, opt_state, _, _ = update(params, opt_state, params, batch, update_key)
            jax.block_until_ready(params)
            state = after

    # Two warm-up steps: the first compiles the three pieces, the second their variants for the
    # state as ``step`` returns it (its leaves' weak types differ from the reset batch's).
    loop(2)
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        loop(steps)
        times.append(time.perf_counter() - t0)
    median = statistics.median(times)
    return {
        "compile_s": compile_s,
        "seconds_per_call": median,
        "steps_per_call": steps,
        "env_steps_per_s": steps / median,
        "updates_per_s": steps / median,
    }


# --- driver -----------------------------------------------------------------------------------


def parse_args(argv=None) -> argparse.Namespace:
    cpu = jax.default_backend() == "cpu"
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument(
        "--batch-sizes",
        default="256" if cpu else "4096,16384,32768",
        help="comma-separated batch sizes (default: 256 on CPU, 4096,16384,32768 otherwise)",
    )
    parser.add_argument(
        "--env-steps", type=int, default=4, help="env steps per timed call of the env stage"
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed calls per measurement")
    parser.add_argument(
        "--settle-s",
        type=float,
        default=4.0,
        help="simulated seconds every stage steps, untimed, before timing (default 4)",
    )
    parser.add_argument(
        "--config", type=Path, default=DEFAULT_CONFIG, help="YAML config (configs/low_level.yaml)"
    )
    add_override_flag(
        parser, "override one config value, e.g. --set sim.contacts=feet (repeatable)"
    )
    parser.add_argument(
        "--no-cache", action="store_true", help="compile afresh (no persistent compilation cache)"
    )
    parser.add_argument(
        "--baseline-steps",
        type=int,
        default=8,
        help="env steps per timed loop of the paper-style baseline (one env; 0 skips it)",
    )
    parser.add_argument(
        "--stages",
        default="bare,env,training",
        help="comma-separated stages to run (bare, env, training); on a GPU each compiles for"
        " minutes, so a time-limited call may take them one at a time",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run: batch 4, 2 env steps per call, 1 repeat, 1 s settling, 2 baseline steps",
    )
    parser.add_argument(
        "--serial-compile",
        action="store_true",
        help="compile the stages one after another (default: in parallel threads; compile times"
        " are then measured while the others compile too)",
    )
    parser.add_argument("--json", type=Path, help="also write the header and rows to this file")
    args = parser.parse_args(argv)
    if args.quick:
        args.batch_sizes, args.env_steps, args.repeats = "4", 2, 1
        args.settle_s, args.baseline_steps = 1.0, 2
    try:
        args.batch_sizes = [int(b) for b in args.batch_sizes.split(",")]
    except ValueError:
        parser.error(f"--batch-sizes must be comma-separated integers, got {args.batch_sizes!r}")
    if any(b < 1 for b in args.batch_sizes) or args.env_steps < 1 or args.repeats < 1:
        parser.error("batch sizes, --env-steps and --repeats must be positive")
    if args.baseline_steps < 0:
        parser.error("--baseline-steps must be >= 0")
    args.stages = [name.strip() for name in args.stages.split(",") if name.strip()]
    unknown = sorted(set(args.stages) - {"bare", "env", "training"})
    if unknown or not args.stages:
        parser.error(f"--stages takes bare, env and training, got {unknown or 'none'}")
    if not 0 <= args.settle_s <= 600:
        parser.error(f"--settle-s must be in [0, 600], got {args.settle_s}")
    return args


COLUMNS = (
    # (title, row group, key, format)
    ("batch", None, "batch", "{:,}"),
    ("bare compile s", "bare", "compile_s", "{:.1f}"),
    ("bare physics steps/s", "bare", "physics_steps_per_s", "{:,.0f}"),
    ("bare env steps/s", "bare", "env_steps_per_s", "{:,.1f}"),
    ("env compile s", "env", "compile_s", "{:.1f}"),
    ("env steps/s", "env", "env_steps_per_s", "{:,.1f}"),
    ("env physics-equiv steps/s", "env", "physics_steps_per_s", "{:,.0f}"),
    ("env / bare", "env", "vs_bare", "{:.2f}"),
    ("training env steps/s", "training", "env_steps_per_s", "{:,.1f}"),
    ("updates/s", "training", "updates_per_s", "{:,.1f}"),
    ("training / bare", "training", "vs_bare", "{:.2f}"),
    ("training / paper loop", "training", "vs_baseline", "{:,.0f}"),
)


def _cell(row: dict, group: str | None, key: str, fmt: str) -> str:
    source = row if group is None else row.get(group)
    if not source:
        return "—"
    if "error" in source:
        return "error"
    value = source.get(key)
    return "—" if value is None else fmt.format(value)


def print_table(rows: list[dict]) -> None:
    print("| " + " | ".join(title for title, *_ in COLUMNS) + " |")
    print("| " + " | ".join("---:" for _ in COLUMNS) + " |")
    for row in rows:
        print("| " + " | ".join(_cell(row, *spec[1:]) for spec in COLUMNS) + " |")
    for row in rows:
        for group in ("bare", "env", "training"):
            if row.get(group) and "error" in row[group]:
                print(f"batch {row['batch']} {group}: {row[group]['error']}")


def _error(err: Exception) -> dict:
    return {"error": f"{type(err).__name__}: {str(err).splitlines()[0][:160]}"}


def measure_batch(
    batch: int,
    preparers: dict[str, Callable[[int], Stage | None]],
    repeats: int,
    parallel: bool = True,
) -> dict:
    """One row: every stage compiled and warmed up, then timed round-robin.

    A function of its own so that the batch's device buffers go when it returns, before the next
    (larger) batch is allocated.
    """
    row: dict = {"batch": batch}
    stages = {}

    def prepare_one(name: str):
        try:
            return preparers[name](batch)
        except Exception as err:  # an out-of-memory batch ends that stage, not the run
            return _error(err)

    print(f"batch {batch}: compiling and warming up {', '.join(preparers)} ...", flush=True)
    # XLA compiles with the GIL released, so the stages' compiles overlap in threads: on a GPU
    # host each takes minutes of one CPU core. Only the timing below must run one stage at a time.
    workers = len(preparers) if parallel else 1
    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        prepared = dict(zip(preparers, pool.map(prepare_one, preparers), strict=True))
    for name, stage in prepared.items():
        if isinstance(stage, dict) or stage is None:
            row[name] = stage
        else:
            stages[name] = stage
    print(f"batch {batch}: timing {', '.join(stages) or 'nothing'} ...", flush=True)
    row.update(time_interleaved(stages, repeats))
    bare_rate = (row.get("bare") or {}).get("env_steps_per_s")
    for name in ("env", "training"):
        figures = row.get(name)
        if figures and bare_rate and "env_steps_per_s" in figures:
            figures["vs_bare"] = figures["env_steps_per_s"] / bare_rate
    return row


def main(argv=None) -> int:
    args = parse_args(argv)
    cfg = config_lib.load(args.config, args.overrides)
    if not args.no_cache:
        enable_compilation_cache()
    mj_model, mjx_model = atlas_lib.load_mjx_model(contacts=cfg.sim.contacts)
    env = LowLevelEnv(cfg, mj_model, mjx_model)
    header = {
        **run_header(),
        "config": str(args.config),
        "overrides": args.overrides,
        "contacts": cfg.sim.contacts,
        "substeps": env.substeps,
        "dt": env.dt,
        "env_steps_per_call": args.env_steps,
        "repeats": args.repeats,
        "settle_s": args.settle_s,
        "compilation_cache": not args.no_cache,
        "parallel_compile": not args.serial_compile,
        "host": platform.node(),
    }
    print(" ".join(f"{k}={v}" for k, v in header.items()), flush=True)
    rows = []
    preparers = {
        "bare": lambda b: prepare_bare(env, cfg, b, args.settle_s),
        "env": lambda b: prepare_env(env, cfg, b, args.env_steps, args.settle_s),
        "training": lambda b: measure_training(env, cfg, b, args.env_steps, args.settle_s),
    }
    preparers = {name: fn for name, fn in preparers.items() if name in args.stages}
    baseline = None
    if args.baseline_steps:
        print("baseline: one env, a Python loop, one update per transition ...", flush=True)
        try:
            baseline = measure_baseline(env, cfg, args.baseline_steps, args.repeats)
        except Exception as err:
            baseline = _error(err)
    for batch in args.batch_sizes:
        row = measure_batch(batch, preparers, args.repeats, parallel=not args.serial_compile)
        rate = (baseline or {}).get("env_steps_per_s")
        if rate and row.get("training") and "env_steps_per_s" in row["training"]:
            row["training"]["vs_baseline"] = row["training"]["env_steps_per_s"] / rate
        rows.append(row)
        # each row as soon as it is measured, so a run cut short still reports what it finished
        print(f"batch {batch}: {json.dumps(row)}", flush=True)
        if args.json:
            args.json.write_text(json.dumps({"header": header, "baseline": baseline, "rows": rows}))
    print_table(rows)
    if baseline is not None:
        if "error" in baseline:
            print(f"baseline: {baseline['error']}")
        else:
            print(
                f"baseline (paper loop, 1 env, 1 update per transition): "
                f"{baseline['env_steps_per_s']:,.2f} env steps/s = updates/s"
            )
    if args.json:
        payload = {"header": header, "baseline": baseline, "rows": rows}
        args.json.write_text(json.dumps(payload, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    run_main(main, PROG)
