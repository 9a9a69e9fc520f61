"""The low-level ablation (issue 16): the paper's config, then one walking ingredient at a time.

Every variant runs in this one process (one process per GPU: several side by side each ran 4.5x
slower). Their programs compile in threads, since XLA compiles outside the GIL, and the rows
train one after another as soon as their programs are ready, so later rows compile while earlier
ones train. Each trains for the same wall-clock budget, and each policy is
evaluated greedily on the same trials: goals exactly ``--goal-distance`` m away in uniformly
random directions, from the same start poses (the same seed). Rows are cumulative: row k is row
k - 1 plus one ingredient, and the last row is configs/low_level_walk.yaml itself. The rows
after it (``BEYOND``) are candidates measured against the walk config in the same run.

    python benchmarks/low_level_ablation.py --seconds 40 --json ablation.json        # a GPU
    python benchmarks/low_level_ablation.py --quick                                  # CPU smoke

``--only 9,8`` runs rows 9 and 8, in that order. ``--updates N`` trains every row to N updates
instead of for ``--seconds``: on a machine whose cores the later rows' compiles share with the
rows training, a wall-clock budget buys the first rows fewer updates.

``--save-runs DIR`` keeps each trained row as a run folder (``DIR/row9`` ...: its config, its
chunks' metrics.jsonl and a checkpoint), so that a row worth going on with continues under
``python -m mjxwalk.train --resume --run-dir DIR/row9`` rather than starting again.

Each row reports the training it got in the budget (updates, env steps), how long episodes
lasted before a fall (in actions and seconds, over the last third of its chunks), and the
evaluation: goals reached, falls, and mean seconds survived.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import git_commit  # noqa: E402
from mjxwalk import checkpoint, evaluation, host_loop, metrics_log, rundir  # noqa: E402
from mjxwalk import config as config_lib  # noqa: E402
from mjxwalk import trainer as trainer_lib  # noqa: E402
from mjxwalk.errors import UserError  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

PAPER = REPO / "configs" / "low_level.yaml"
WALK = REPO / "configs" / "low_level_walk.yaml"

#: The walk config's keys, grouped by ingredient in the order they are added. A row of the
#: ladder is the paper's config plus the keys of every ingredient up to it, each at the walk
#: config's value, or at the value written after ``=`` where the ladder passed through another.
INGREDIENTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("paper", ()),
    (
        "+50 Hz stand offsets",
        (
            "env.control_hz",
            "env.step_fraction",
            "env.command_base",
            "env.history",
            "env.episode_seconds",
            "env.goal_square",
            "train.iterations_per_chunk",
        ),
    ),
    ("+progress reward, goal bootstrap", ("reward.progress", "env.goal_terminal")),
    # the walk config's discount was 0.97 until session 13 made it 0.99 (the last row): the
    # rows between keep 0.97, as they were measured
    ("+discount 0.97", ("agent.gamma=0.97",)),
    ("+factorised value", ("agent.value",)),
    ("+3-step double Q", ("agent.n_step", "agent.double_q", "agent.target_refresh")),
    (
        "+LayerNorm, Adam, 512x512",
        (
            "agent.layer_norm",
            "agent.optimizer",
            "agent.learning_rate",
            "agent.grad_clip",
            "agent.hidden",
        ),
    ),
    (
        "+large batches, 16 updates a step",
        (
            "train.minibatch",
            "train.updates_per_iteration",
            "train.replay_capacity",
            "train.min_replay",
            "agent.acting_refresh",
        ),
    ),
    (
        "+epsilon 0.5 -> 0.05",
        ("train.epsilon_start", "train.epsilon_end", "train.epsilon_decay_updates"),
    ),
    ("+body-frame state", ("env.observation_frame",)),
    # the body frame falls at a median 3.7 s; gamma 0.97 at 50 Hz looks 0.67 s ahead
    # (1 / (1 - gamma) steps), 0.99 looks 2 s ahead: long enough to see a fall coming
    ("+discount 0.99 (walk config)", ("agent.gamma",)),
)


#: Rows past the ladder: the walk config (its last row) plus one more ingredient each, literal
#: ``key=value`` overrides, so that a candidate is measured against the walk config in one run
#: (``--only 10,11``).
BEYOND: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("walk config +progress facing the goal", ("reward.progress_facing=true",)),
    ("walk config +next goal on reaching one", ("env.on_goal=next",)),
    (
        "walk config +next goal +progress facing",
        ("env.on_goal=next", "reward.progress_facing=true"),
    ),
)


def _assignment(walk: dict, key: str) -> str:
    """``key=value``: as written, or at the walk config's value."""
    return key if "=" in key else f"{key}={json.dumps(_get(walk, key))}"


def _get(raw: dict, dotted: str):
    node = raw
    for key in dotted.split("."):
        node = node[key]
    return node


#: The paper's 2 Hz row runs 5 iterations a chunk, not 50 (26 s of GPU at 4,096 envs): chunks only
#: group iterations for the host, so learning is the same; the 50 Hz rows set it back.
PAPER_CHUNK = "train.iterations_per_chunk=5"


def ladder(rows: int | None = None) -> list[tuple[str, list[str]]]:
    """``(name, overrides on the paper's config)`` for each cumulative row."""
    import yaml

    walk = yaml.safe_load(WALK.read_text())
    out, keys = [], []
    for name, added in INGREDIENTS[: rows or len(INGREDIENTS)]:
        keys = keys + list(added)
        out.append((name, [PAPER_CHUNK, *(_assignment(walk, k) for k in keys)]))
    return out


def all_rows() -> list[tuple[str, list[str]]]:
    """The whole ladder, then the ``BEYOND`` rows on top of its last (the walk config)."""
    rows = ladder()
    walk = rows[-1][1]
    return rows + [(name, [*walk, *added]) for name, added in BEYOND]


def build(name: str, cfg) -> dict:
    """A row's trainer, its initial state and its compiled chunk."""
    began = time.monotonic()
    trainer = trainer_lib.make_train(cfg)
    state = trainer.jit_init()(jax.random.PRNGKey(cfg.seed))
    chunk = trainer.jit_chunk().lower(state).compile()
    return {
        "name": name,
        "cfg": cfg,
        "trainer": trainer,
        "state": state,
        "chunk": chunk,
        "compile_train_s": time.monotonic() - began,
    }


def within_budget(elapsed: float, updates: int, seconds: float | None, budget: int | None) -> bool:
    """Whether a row trains another chunk: under ``budget`` updates when one is set, else under
    ``seconds`` of wall time."""
    if budget is not None:
        return updates < budget
    return elapsed < seconds


def train(row: dict, seconds: float | None, log=print, updates: int | None = None) -> dict:
    """Chunks until ``seconds`` of wall time have passed, or, with ``updates``, until the row
    has made that many (``within_budget``); the last third's episodes summarised. Each chunk's
    metrics.jsonl line (``host_loop.chunk_record``) is kept in ``row["records"]``."""
    trainer, chunk, state = row["trainer"], row["chunk"], row["state"]
    began, summaries = time.monotonic(), []
    while within_budget(time.monotonic() - began, int(state.updates), seconds, updates):
        tic = time.monotonic()
        state, out = chunk(state)
        jax.block_until_ready(state.updates)
        summaries.append(host_loop.chunk_record(trainer, state, out, time.monotonic() - tic))
    elapsed = time.monotonic() - began
    row["records"] = summaries
    late = summaries[len(summaries) - max(1, len(summaries) // 3) :]
    falls = sum(s["episodes_chunk"] * (s["fall_rate"] or 0.0) for s in late)
    fall_actions = sum(
        s["episodes_chunk"] * (s["fall_rate"] or 0.0) * (s["actions_before_fall_mean"] or 0.0)
        for s in late
    )
    episodes = sum(s["episodes_chunk"] for s in late)
    goals = sum(s["episodes_chunk"] * (s["goal_rate"] or 0.0) for s in late)
    # every goal reached, also those an episode went on past (env.on_goal: next)
    goals_reached = sum(s["goals_reached_chunk"] for s in late)
    period = 1.0 / row["cfg"].env.control_hz
    before_fall = fall_actions / falls if falls else None
    row["state"] = state
    result = {
        "train_seconds": elapsed,
        "chunks": len(summaries),
        "updates": int(state.updates),
        "env_steps": trainer_lib.u64_value(state.env_steps),
        "late_episodes": int(round(episodes)),
        "late_goal_rate": goals / episodes if episodes else None,
        "late_goals_per_episode": goals_reached / episodes if episodes else None,
        "late_actions_before_fall": before_fall,
        "late_seconds_before_fall": before_fall * period if before_fall is not None else None,
    }
    log(f"  {row['name']}: {result}", flush=True)
    return result


def save_run(row: dict, folder: Path) -> Path:
    """The trained row as a run folder that ``mjxwalk.train --resume`` continues and
    ``mjxwalk.evaluate`` reads: its resolved config, its chunks' metrics and a checkpoint of its
    state (without the replay memory and env states, which a resumed run refills)."""
    cfg = row["cfg"]
    run = rundir.prepare(folder, resume=False, overwrite=False, config_dict=config_lib.to_dict(cfg))
    metrics = metrics_log.JsonlWriter(run.metrics_path)
    for record in row["records"]:
        metrics.write(record)
    metrics.close()
    ckpts = checkpoint.Checkpoints(run.checkpoints_dir, keep=1)
    checkpoint.save_state(ckpts, row["state"], cfg)
    ckpts.close()
    return run.root


def compile_eval(cfg, trials: int, seconds: float, distance: float, seed: int) -> dict:
    """The row's evaluation rollout (``mjxwalk.evaluate``'s) at ``distance`` m, compiled now
    from the parameters' shapes alone, so that it compiles beside the training programs and
    while the rows ahead train."""
    began = time.monotonic()
    cfg = evaluation.with_goal_distance(cfg, distance)
    trainer = trainer_lib.make_train(cfg)
    env = trainer.env
    max_steps = evaluation.eval_steps(seconds, env.max_steps * env.period, env.period)
    rollout = evaluation.make_rollout(trainer, trials, max_steps, env.substeps)
    carry = jax.jit(rollout.start)(jax.random.PRNGKey(seed), jnp.int32(0))
    until = jnp.int32(max_steps)
    params = trainer.abstract_state(jax.random.PRNGKey(cfg.seed)).params
    advance = jax.jit(rollout.advance).lower(params, carry, until).compile()
    return {
        "rollout": rollout,
        "advance": advance,
        "carry": carry,
        "until": until,
        "period": env.period,
        "compile_eval_s": time.monotonic() - began,
    }


def run_eval(row: dict, ev: dict) -> dict:
    """The trials to their end in one call; the summary of ``mjxwalk.evaluate``."""
    carry = ev["advance"](row["state"].params, ev["carry"], ev["until"])
    out = jax.tree.map(np.asarray, ev["rollout"].result(carry))
    rows = evaluation.trial_rows(out, ev["period"])
    summary = evaluation.summarise(rows)
    summary["seconds_survived_mean"] = float(np.mean([r["time_s"] for r in rows]))
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    budget = parser.add_mutually_exclusive_group()
    budget.add_argument(
        "--seconds",
        type=float,
        default=40.0,
        help="training budget per row, wall-clock seconds (default 40)",
    )
    budget.add_argument(
        "--updates",
        type=int,
        help="train every row to this many updates instead (equal work, where rows share the"
        " machine with the compiles of the rows after them); a row stops at the chunk that"
        " reaches it",
    )
    parser.add_argument("--rows", type=int, help="only the first ROWS rows of the ladder")
    parser.add_argument(
        "--only",
        help="comma-separated row indices, run in that order (default: all; 11 on are BEYOND's)",
    )
    parser.add_argument("--trials", type=int, default=100, help="evaluation trials per row")
    parser.add_argument("--eval-seconds", type=float, default=20.0, help="cap on each trial")
    parser.add_argument("--goal-distance", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], help="added to every row")
    parser.add_argument("--threads", type=int, default=8, help="programs compiled at once")
    parser.add_argument("--json", help="write the rows here")
    parser.add_argument(
        "--save-runs", metavar="DIR", help="keep each trained row as a run folder DIR/row<index>"
    )
    parser.add_argument("--quick", action="store_true", help="a tiny CPU smoke run")
    args = parser.parse_args(argv)
    if args.quick:
        args.set += [
            "env.num_envs=4",
            "agent.hidden=[16, 16]",
            "train.minibatch=8",
            "train.min_replay=8",
            "train.replay_capacity=256",
            "train.iterations_per_chunk=2",
            "train.updates_per_iteration=1",
        ]
        args.trials, args.eval_seconds, args.seconds = 4, 1.0, 1.0
    if args.updates is not None:  # the budget is the updates; no wall-clock one
        args.seconds = None
    if args.updates is not None and args.updates < 1:
        parser.error(f"--updates must be at least 1, got {args.updates}")
    if args.seconds is not None and not args.seconds > 0:
        parser.error(f"--seconds must be positive, got {args.seconds:g}")
    every = ladder(args.rows) if args.rows else all_rows()
    try:
        picked = pick_rows(args.only, len(every))
    except UserError as err:
        parser.error(str(err))
    if args.save_runs:
        # What checkpoints keep and where a run stops are the run's, not the recipe's: no replay
        # memory or env states, and the walk config's budget (the paper's 20,000 updates, which
        # the ablation does not stop at, would end a resumed row at once). Neither changes a row.
        args.set += [
            "train.save_replay=false",
            "train.save_env_state=false",
            f"train.total_updates={config_lib.load(WALK).train.total_updates}",
        ]
        for index in picked:  # refused before anything compiles, never overwritten
            folder = Path(args.save_runs) / f"row{index}"
            if folder.exists():
                parser.error(f"--save-runs: {folder} already exists; name another folder")
            try:
                rundir.check_writable(folder, resume=False)
            except UserError as err:
                parser.error(f"--save-runs: {err}")
    enable_compilation_cache()
    backend = jax.default_backend()
    variants = [every[i] for i in picked]
    each = f"{args.updates} updates" if args.updates else f"{args.seconds:g} s"
    print(f"{len(variants)} rows on {jax.devices()[0].device_kind}, {each} each", flush=True)

    began = time.monotonic()
    pool = concurrent.futures.ThreadPoolExecutor(args.threads)

    configs = [
        (name, config_lib.resolve(config_lib.load(PAPER, [*overrides, *args.set]), backend))
        for name, overrides in variants
    ]
    # Every training program first, then every evaluation: a row trains as soon as its own
    # chunk is ready, and its evaluation compiles meanwhile.
    builds = [pool.submit(build, name, cfg) for name, cfg in configs]
    evals = [
        pool.submit(
            compile_eval, cfg, args.trials, args.eval_seconds, args.goal_distance, args.seed
        )
        for _, cfg in configs
    ]
    results, compile_s = [], 0.0
    for index, built, compiled in zip(picked, builds, evals, strict=True):
        row = built.result()
        compile_s = time.monotonic() - began
        print(
            f"{row['name']}: ready at {compile_s:.0f} s (train program"
            f" {row['compile_train_s']:.0f} s)",
            flush=True,
        )
        trained = train(row, args.seconds, updates=args.updates)
        ev = compiled.result()
        t0 = time.monotonic()
        evaluated = run_eval(row, ev)
        print(f"  evaluated in {time.monotonic() - t0:.0f} s: {evaluated}", flush=True)
        saved = None
        if args.save_runs:
            saved = str(save_run(row, Path(args.save_runs) / f"row{index}"))
            print(f"  saved as {saved}", flush=True)
        results.append(
            {
                "index": index,
                "row": row["name"],
                "num_envs": int(row["cfg"].env.num_envs),
                "control_hz": row["cfg"].env.control_hz,
                "compile_train_s": row["compile_train_s"],
                "compile_eval_s": ev["compile_eval_s"],
                **trained,
                "eval": evaluated,
                # the process's wall time when this row was done (its budget's share: compiles
                # beside other rows, its training, its evaluation and the rows run before it)
                "done_at_s": time.monotonic() - began,
                "run_dir": saved,
            }
        )
        del row["chunk"], row["state"]  # free its buffers before the next row trains
        if args.json:  # after every row, so a run cut short keeps the rows it finished
            write_report(args, backend, compile_s, results)
    pool.shutdown()
    print(format_table(results))
    return 0


def pick_rows(only: str | None, count: int) -> list[int]:
    """The row indices ``--only`` names, in its order (every row when None)."""
    if not only:
        return list(range(count))
    try:
        picked = [int(i) for i in only.split(",")]
    except ValueError:
        raise UserError(f"--only: {only!r} is not a comma-separated list of row indices") from None
    bad = [i for i in picked if not 0 <= i < count]
    if bad:
        raise UserError(f"--only: no row {bad[0]}; the rows are 0 to {count - 1}")
    if len(set(picked)) != len(picked):
        raise UserError(f"--only: {only!r} names a row twice")
    return picked


def write_report(args, backend: str, compile_s: float, results: list[dict]) -> None:
    report = {
        "device": jax.devices()[0].device_kind,
        "backend": backend,
        "jax": jax.__version__,
        "python": platform.python_version(),
        "commit": git_commit(),
        "seconds_per_row": args.seconds,  # None when the budget is --updates
        "updates_per_row": args.updates,
        "seconds_until_last_row_ready": compile_s,
        "goal_distance": args.goal_distance,
        "eval_trials": args.trials,
        "eval_seconds": args.eval_seconds,
        "extra_overrides": args.set,
        "rows": results,
    }
    Path(args.json).write_text(json.dumps(report, indent=2) + "\n")


def format_table(results: list[dict]) -> str:
    def num(v, fmt):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)

    lines = [
        "| row | updates | env steps | s before fall (train) | goals | falls | s survived |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        e = r["eval"]
        lines.append(
            f"| {r['row']} | {r['updates']:,} | {r['env_steps']:,} |"
            f" {num(r['late_seconds_before_fall'], '{:.2f}')} | {e['goals']}/{e['trials']} |"
            f" {e['falls']} | {num(e['seconds_survived_mean'], '{:.2f}')} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
