"""``python -m mjxwalk.evaluate --run-dir DIR``: the greedy policy of a trained run, in trials.

    python -m mjxwalk.evaluate --run-dir DIR [--step N] [--episodes N] [--seed S]
        [--max-seconds S] [--json FILE] [--plots DIR] [--video FILE] [--video-trial K]
        [--safe-mode]

It restores a checkpoint of the run (the latest, or ``--step N``) with the run's saved
``config.yaml`` and nothing else, and runs ``--episodes`` trials in parallel on the device, each
from a fresh start pose towards a fresh random goal on the ``env.goal_square``. The agent acts
greedily (no exploration) with the learned parameters. A trial is the first episode of its env:
it ends when the robot falls, reaches the goal, hits the time limit, when its physics goes
non-finite, or when ``--max-seconds`` of simulated time have passed (``cut``). All trials run
together in jitted ``lax.while_loop`` segments, with a progress line after each, that stop once
every trial has ended; what an env does after its first episode is masked out.

It prints one row per trial, the columns of the paper's Figure 13 extended (reached goal,
dangerous actions attempted, fell and when, actions performed, final distance to the goal,
episode reward, how the trial ended) and a summary line; ``--json`` writes the same numbers.
``--plots`` draws the run's training curves (``mjxwalk.plots``), ``--video`` renders one trial
(``mjxwalk.render``). A missing run folder, no checkpoint, a damaged checkpoint or one that does
not fit the config is a one-line error with exit code 2.

Every phase evaluates: high, mixed and low. The reward column is the learner's (the scaled sum,
as in ``episodes.jsonl``). "Dangerous" counts the actions the safeguard judged dangerous
(Sec. 3.3.2.7: the same leg twice in a row at the high and mixed levels; a walking joint moved
further past its Eq. 15 threshold at the low level). Without ``--safe-mode`` they are executed;
with it each is replaced by the best safe action by Q, as the paper's physical trials did
(Sec. 4.2).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from mjxwalk.cli import UserError, run_main

if TYPE_CHECKING:  # the CLI imports JAX only once the flags are checked
    from mjxwalk.trainer import Trainer

DEFAULT_EPISODES = 10
DEFAULT_SEED = 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad flag is a ``UserError``: one line and exit 2 through ``run_main``,
    like every other mistake (argparse would also print the whole usage)."""

    def error(self, message: str):
        raise UserError(message)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = _Parser(prog="mjxwalk.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", required=True, help="the run folder to evaluate")
    parser.add_argument(
        "--step", type=_non_negative_int, help="checkpoint to load (default: the latest)"
    )
    parser.add_argument(
        "--episodes",
        type=_positive_int,
        default=DEFAULT_EPISODES,
        help=f"trials run in parallel (default {DEFAULT_EPISODES})",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=DEFAULT_SEED,
        help=f"seed of the start poses, goals and greedy joint orders (default {DEFAULT_SEED})",
    )
    parser.add_argument(
        "--max-seconds",
        type=_positive_float,
        help="cap on each trial's simulated time (default: the config's env.episode_seconds)",
    )
    parser.add_argument(
        "--goal-distance",
        type=_positive_float,
        metavar="D",
        help="put every trial's goal exactly D m from its start, in a uniformly random direction"
        " (default: the config's goals, on its env.goal_square)",
    )
    parser.add_argument("--json", metavar="FILE", help="write the table and summary as JSON")
    parser.add_argument("--plots", metavar="DIR", help="write training-curve PNGs into DIR")
    parser.add_argument(
        "--video",
        metavar="FILE",
        help="render one trial to an MP4 (25-40 fps, real time; about 0.07 s a frame on a CPU)",
    )
    parser.add_argument(
        "--video-trial",
        type=_non_negative_int,
        default=0,
        help="the trial --video renders (default 0)",
    )
    parser.add_argument(
        "--safe-mode",
        action="store_true",
        help="replace dangerous actions by the best safe one (the safeguard; counted either way)",
    )
    return parser.parse_args(argv)


def check_args(args: argparse.Namespace) -> None:
    """The checks between flags, before anything is loaded.

    Raises:
        UserError: A flag combination that cannot work.
    """
    if args.video_trial >= args.episodes:
        raise UserError(
            f"--video-trial {args.video_trial} is out of range: there are {args.episodes} trials"
            f" (0 to {args.episodes - 1})"
        )


# ---------------------------------------------------------------------------------------------
# Loading


def load_config(run_dir: str | Path, backend: str):
    """The run's saved config, resolved for ``backend``.

    Raises:
        UserError: The folder is missing or is not a run folder.
        ConfigError: ``config.yaml`` is not a valid config.
    """
    from mjxwalk import config as config_lib
    from mjxwalk import rundir

    root = Path(run_dir)
    if not root.is_dir():
        raise UserError(f"run folder {root} not found")
    run = rundir.RunDir(root)
    if not run.config_path.is_file():
        raise UserError(f"{root} is not a run folder: it has no config.yaml")
    cfg = config_lib.from_dict(rundir.saved_config(run))
    return config_lib.resolve(cfg, backend)


@dataclasses.dataclass(frozen=True)
class Policy:
    """What a checkpoint gives the evaluation: the trainer of the run's config and the learned
    parameters."""

    trainer: Trainer
    params: dict
    step: int
    updates: int


@contextlib.contextmanager
def _quiet_absl():
    """Keeps absl's (orbax's) Python-logging warnings off stderr inside the block."""
    logger = logging.getLogger("absl")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def load_policy(run_dir: str | Path, cfg, step: int | None, env=None) -> Policy:
    """Restores checkpoint ``step`` (the latest when None) of a run into its config's state.

    Raises:
        UserError: No checkpoints, no such step, or a checkpoint that cannot be read into the
            config's state (damaged files, or a config that changed since, e.g. other widths).
    """
    import jax

    from mjxwalk import checkpoint, rundir, trainer

    run = rundir.RunDir(Path(run_dir))
    with _quiet_absl():
        # orbax logs two warnings for every read-only manager, which is what evaluation wants
        ckpts = checkpoint.Checkpoints(run.checkpoints_dir, read_only=True)
    with ckpts:
        steps = ckpts.all_steps()
        if not steps:
            raise UserError(f"no checkpoints in {run.checkpoints_dir}")
        if step is not None and step not in steps:
            raise UserError(
                f"checkpoint step {step} not found in {run.checkpoints_dir}"
                f" (available: {', '.join(map(str, steps))})"
            )
        chosen = steps[-1] if step is None else step
        # Unsharded, on one device: a checkpoint holds whole arrays whatever the device count
        # it was written with, so any run's restores here.
        trainer_ = trainer.make_train(cfg, env)
        abstract = jax.eval_shape(trainer_.init, jax.random.PRNGKey(cfg.seed))
        # only the parameters and counters: no replay memory to read, and env states that a
        # changed model (other contact slots, say) would no longer fit
        with _quiet_absl():  # the partial read opens a second read-only manager
            state = trainer.restore_policy(ckpts, abstract, chosen)
    return Policy(trainer=trainer_, params=state.params, step=chosen, updates=int(state.updates))


# ---------------------------------------------------------------------------------------------
# The trials (device side)


def eval_steps(max_seconds: float | None, episode_seconds: float, period: float) -> int:
    """Env steps a trial may last: ``--max-seconds`` (default ``episode_seconds``) in whole
    command periods, never past the env's own time limit."""
    seconds = episode_seconds if max_seconds is None else min(max_seconds, episode_seconds)
    return max(1, math.ceil(seconds / period - 1e-9))


#: How many progress lines a long evaluation prints: the loop runs in this many segments.
PROGRESS_SEGMENTS = 10


@dataclasses.dataclass(frozen=True)
class Rollout:
    """The trials as three pure functions, so the host can report progress between segments.

    ``start(key, video_trial) -> carry`` resets the trials; ``advance(params, carry, until) ->
    carry`` steps them until env step ``until`` or until every trial has ended;
    ``result(carry) -> dict`` reads the outcome. Segments end the same as one loop would: each
    env step's key is ``fold_in(act_key, t)``, whatever segment it falls in.
    """

    start: Callable
    advance: Callable
    result: Callable


def make_rollout(trainer, num_trials: int, max_steps: int, every: int) -> Rollout:
    """The ``Rollout`` of ``num_trials`` trials of at most ``max_steps`` env steps.

    Every trial steps with ``step_traced`` so that the program, and so the table, is the same
    with or without ``--video``; only ``video_trial``'s poses are kept, (max_steps,
    substeps // every, nq), a few MB at the 10-minute limit.

    ``result`` returns a dict of arrays: ``ended``, ``steps``, ``fell``, ``reached_goal``,
    ``truncated``, ``invalid``, ``total_return``, ``distance``, ``dangerous`` (the first
    episode's outcome, (N,)); ``goal`` (N, 2) and ``start_distance`` (N,); ``qpos0`` and
    ``trace`` of the video trial; ``iterations`` (env steps the loop ran); ``first_action``.
    """
    import jax
    import jax.numpy as jnp

    env = trainer.env
    frames = env.substeps // every

    def outcome_of(state):
        return {
            "ended": state.terminal | state.truncated | state.invalid,
            "steps": state.info.steps,
            "fell": state.info.fell,
            "reached_goal": state.info.reached_goal,
            "truncated": state.truncated,
            "invalid": state.invalid,
            "total_return": state.info.total_return,
            "distance": state.info.distance,
            "dangerous": state.info.dangerous,
        }

    def start(key, video_trial):
        reset_key, act_key = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(reset_key, num_trials))
        nq = state.data.qpos.shape[-1]
        return {
            "t": jnp.int32(0),
            "state": state,
            "outcome": outcome_of(state),
            "trace": jnp.zeros((max_steps, frames, nq), state.data.qpos.dtype),
            "first_action": jnp.zeros(num_trials, trainer.space.dtype),
            "act_key": act_key,
            "video_trial": video_trial,
            "goal": state.goal,
            "start_distance": state.start_distance,
            "qpos0": state.data.qpos[video_trial],
        }

    def advance(params, carry, until):
        def cond(c):
            return (c["t"] < jnp.minimum(until, max_steps)) & ~jnp.all(c["outcome"]["ended"])

        def body(c):
            t, state = c["t"], c["state"]
            key = jax.random.fold_in(c["act_key"], t)
            acted = trainer.act(params, state, key, t, explore_on=False)
            action, attempted = acted.action, acted.attempted
            state, qpos = jax.vmap(lambda s, a, d: env.step_traced(s, a, every, d))(
                state, action, attempted
            )
            # A trial's outcome is frozen at its first end; after it the env plays its next
            # episode (auto-reset), which no row reports.
            frozen = c["outcome"]["ended"]
            outcome = jax.tree.map(
                lambda old, new: jnp.where(frozen, old, new), c["outcome"], outcome_of(state)
            )
            return {
                **c,
                "t": t + 1,
                "state": state,
                "outcome": outcome,
                "trace": c["trace"].at[t].set(qpos[c["video_trial"]]),
                "first_action": jnp.where(t == 0, action, c["first_action"]),
            }

        return jax.lax.while_loop(cond, body, carry)

    def result(carry):
        return {
            **carry["outcome"],
            "goal": carry["goal"],
            "start_distance": carry["start_distance"],
            "qpos0": carry["qpos0"],
            "trace": carry["trace"],
            "iterations": carry["t"],
            "first_action": carry["first_action"],
        }

    return Rollout(start=start, advance=advance, result=result)


def run_trials(rollout: Rollout, params, key, video_trial: int, max_steps: int, log=print):
    """Runs the trials to their end in ``PROGRESS_SEGMENTS`` jitted segments, logging the
    compile time and, between segments, how far the trials have got. Returns ``result`` as
    NumPy arrays."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    began = time.monotonic()
    carry = jax.jit(rollout.start)(key, jnp.int32(video_trial))
    advance = jax.jit(rollout.advance).lower(params, carry, jnp.int32(0)).compile()
    log(f"compiled in {time.monotonic() - began:.1f} s", flush=True)
    began = time.monotonic()
    segment = max(1, math.ceil(max_steps / PROGRESS_SEGMENTS))
    while True:
        until = min(int(carry["t"]) + segment, max_steps)
        carry = advance(params, carry, jnp.int32(until))
        done, ended = int(carry["t"]), np.asarray(carry["outcome"]["ended"])
        if done >= max_steps or ended.all():
            break
        log(
            f"  {done}/{max_steps} actions: {int(ended.sum())}/{ended.size} trials ended"
            f" ({time.monotonic() - began:.0f} s)",
            flush=True,
        )
    return jax.tree.map(np.asarray, rollout.result(carry))


# ---------------------------------------------------------------------------------------------
# The table (host side, pure)

COLUMNS = (
    # (header, row key, format)
    ("trial", "trial", "{}"),
    ("reached goal", "reached_goal", "yes/no"),
    ("dangerous", "dangerous_attempts", "{}"),
    ("fell", "fell", "yes/no"),
    ("fell at (s)", "fall_time_s", "{:.2f}"),
    ("actions", "actions", "{}"),
    ("final distance (m)", "final_distance", "{:.3f}"),
    ("reward", "return", "{:.4f}"),
    ("end", "end", "{}"),
)


def _number(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def trial_rows(out: dict, period: float) -> list[dict]:
    """One JSON-ready dict per trial from the rollout's host arrays.

    ``end`` says how the first episode ended: ``fell``, ``goal``, ``time limit`` (the env's),
    ``invalid`` (non-finite physics) or ``cut`` (stopped by ``--max-seconds``). A fall is
    detected at the end of a command period, so ``fall_time_s`` is ``actions * period``.
    """
    rows = []
    for i in range(len(out["steps"])):
        fell, reached = bool(out["fell"][i]), bool(out["reached_goal"][i])
        invalid, truncated = bool(out["invalid"][i]), bool(out["truncated"][i])
        actions = int(out["steps"][i])
        if fell:
            end = "fell"
        elif reached:
            end = "goal"
        elif truncated:
            end = "time limit"
        elif invalid:
            end = "invalid"
        else:
            end = "cut"
        rows.append(
            {
                "trial": i,
                "reached_goal": reached,
                "dangerous_attempts": int(out["dangerous"][i]),
                "fell": fell,
                "fall_time_s": actions * period if fell else None,
                "actions": actions,
                "time_s": actions * period,
                # an invalid step's distance is zeroed by the env: not a measurement
                "final_distance": None if invalid else _number(out["distance"][i]),
                "return": _number(out["total_return"][i]),
                "end": end,
                "goal": [_number(v) for v in out["goal"][i]],
                "start_distance": _number(out["start_distance"][i]),
                # the action taken in the trial's first state (a uint32 code at the low level,
                # an id at the others): the tests re-derive it from the checkpoint
                "first_action": int(out["first_action"][i]),
            }
        )
    return rows


def _mean(values: Sequence[float]) -> float | None:
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def summarise(rows: Sequence[dict]) -> dict:
    """Totals over the trials: goal rate, falls, mean actions before a fall (over the trials
    that fell; None when none did) and the means of actions, reward and final distance."""
    n = len(rows)
    goals = sum(r["reached_goal"] for r in rows)
    falls = [r for r in rows if r["fell"]]
    return {
        "trials": n,
        "goals": goals,
        "goal_rate": goals / n if n else None,
        "falls": len(falls),
        "fall_rate": len(falls) / n if n else None,
        "actions_before_fall_mean": _mean([r["actions"] for r in falls]),
        "actions_mean": _mean([r["actions"] for r in rows]),
        # rows from reports written before time_s existed have none: no mean then
        "seconds_to_goal_mean": _mean([r.get("time_s") for r in rows if r["reached_goal"]]),
        "return_mean": _mean([r["return"] for r in rows]),
        "final_distance_mean": _mean([r["final_distance"] for r in rows]),
        "dangerous_attempts": sum(r["dangerous_attempts"] for r in rows),
    }


def _cell(value, fmt: str) -> str:
    if value is None:
        return "-"
    if fmt == "yes/no":
        return "yes" if value else "no"
    return fmt.format(value)


def format_table(rows: Sequence[dict]) -> str:
    """The rows as a fixed-width text table; columns are at least two spaces apart, so a
    reader can split on runs of spaces."""
    cells = [[_cell(r[key], fmt) for _, key, fmt in COLUMNS] for r in rows]
    headers = [h for h, _, _ in COLUMNS]
    widths = [max([len(h)] + [len(c[j]) for c in cells]) for j, h in enumerate(headers)]
    left = {"end"}  # text reads better left-aligned; numbers and yes/no line up on the right

    def line(values):
        parts = [
            v.ljust(w) if h in left else v.rjust(w)
            for v, w, h in zip(values, widths, headers, strict=True)
        ]
        return "  ".join(parts).rstrip()

    return "\n".join([line(headers)] + [line(c) for c in cells])


def format_summary(summary: dict) -> str:
    """The one summary line."""

    def num(value, fmt):
        return "-" if value is None else fmt.format(value)

    return (
        f"summary: {summary['trials']} trials, goal rate"
        f" {num(summary['goal_rate'], '{:.2f}')} ({summary['goals']}/{summary['trials']}),"
        f" fell {summary['falls']}/{summary['trials']}, mean actions before fall"
        f" {num(summary['actions_before_fall_mean'], '{:.2f}')}, mean reward"
        f" {num(summary['return_mean'], '{:.4f}')}, mean final distance"
        f" {num(summary['final_distance_mean'], '{:.3f}')} m,"
        f" dangerous actions {summary['dangerous_attempts']}"
    )


# ---------------------------------------------------------------------------------------------
# The CLI


def _write_json(path: str | Path, report: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")


@dataclasses.dataclass(frozen=True)
class _Video:
    renderer: object  # mujoco.Renderer
    model: object  # the visual mujoco.MjModel
    gl: str
    goal_radius: float
    gpu: bool  # JAX runs on a GPU, so the GL backend is most likely hardware too


def _open_video(cfg, backend: str) -> _Video:
    """The renderer, made before the trials run, so a machine that cannot render says so at
    once rather than after the rollout."""
    from mjxwalk import atlas, render

    render.check_video_packages()
    gl = render.gl_backend(backend)
    # the visual model, so the robot looks like itself; its qpos layout is the MJX model's
    model = atlas.load_model(contacts=cfg.sim.contacts, visual=True)
    renderer = render.make_renderer(model, gl)
    return _Video(renderer, model, gl, cfg.env.goal_radius, gpu=backend == "gpu")


def evaluate(args: argparse.Namespace) -> int:
    """Runs the evaluation the flags ask for, printing as it goes. Returns the exit code."""
    import jax

    from mjxwalk import rundir

    backend = jax.default_backend()
    cfg = load_config(args.run_dir, backend)
    if args.safe_mode:
        cfg = dataclasses.replace(cfg, steps=dataclasses.replace(cfg.steps, safe_mode=True))
    if args.goal_distance is not None:
        cfg = with_goal_distance(cfg, args.goal_distance)
    run = rundir.RunDir(Path(args.run_dir))
    if args.plots:
        for path in (run.metrics_path, run.episodes_path):
            if not path.is_file():
                raise UserError(f"--plots needs {path}, which is missing")
    video = _open_video(cfg, backend) if args.video else None
    try:
        return _evaluate(args, cfg, run, video)
    finally:
        # a GL context left to the garbage collector at exit makes EGL print tracebacks
        if video is not None:
            video.renderer.close()


def with_goal_distance(cfg, distance: float):
    """``cfg`` with every goal ``distance`` m from the start (``--goal-distance``).

    Raises:
        UserError: ``distance`` is not beyond the run's goal radius.
    """
    if distance <= cfg.env.goal_radius:
        raise UserError(
            f"--goal-distance {distance:g} m must exceed the run's goal radius"
            f" ({cfg.env.goal_radius:g} m)"
        )
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, goal_distance=distance))


def _evaluate(args: argparse.Namespace, cfg, run, video: _Video | None) -> int:
    import jax

    from mjxwalk import render
    from mjxwalk.jax_setup import enable_compilation_cache

    enable_compilation_cache()
    policy = load_policy(run.root, cfg, args.step)
    env = policy.trainer.env
    max_steps = eval_steps(args.max_seconds, env.max_steps * env.period, env.period)
    every = render.frame_interval(env.substeps, env.dt)
    print(
        f"mjxwalk.evaluate: run {run.root}, checkpoint {policy.step} ({policy.updates} updates),"
        f" phase {cfg.phase}, greedy policy" + (", safe mode" if args.safe_mode else "")
    )
    print(
        f"{args.episodes} trials on {jax.devices()[0].platform}, seed {args.seed}, up to"
        f" {max_steps * env.period:g} s each ({max_steps} actions of {env.period:g} s)"
        + (f", goals {cfg.env.goal_distance:g} m away" if cfg.env.goal_distance > 0 else ""),
        flush=True,
    )
    rollout = make_rollout(policy.trainer, args.episodes, max_steps, every)
    # the video trial is an argument, not a constant, so every choice shares one program
    out = run_trials(
        rollout, policy.params, jax.random.PRNGKey(args.seed), args.video_trial, max_steps
    )
    rows = trial_rows(out, env.period)
    summary = summarise(rows)
    print(format_table(rows))
    print(format_summary(summary), flush=True)

    report = {
        "run_dir": str(run.root),
        "checkpoint": policy.step,
        "updates": policy.updates,
        "phase": cfg.phase,
        "seed": args.seed,
        "episodes": args.episodes,
        "max_seconds": max_steps * env.period,
        "period_s": env.period,
        "safe_mode": bool(args.safe_mode),
        "goal_distance": cfg.env.goal_distance or None,
        "trials": rows,
        "summary": summary,
        "plots": None,
        "video": None,
    }
    if args.plots:
        from mjxwalk import plots

        written = plots.write_plots(run.root, args.plots)
        report["plots"] = [str(p) for p in written]
        print(f"plots: {', '.join(map(str, written))}")
    if video is not None:
        report["video"] = _render_trial(args, video, out, rows, env, every, policy.step)
    if args.json:
        _write_json(args.json, report)
        print(f"json: {args.json}")
    return 0


def _render_trial(args, video: _Video, out: dict, rows, env, every: int, step: int) -> dict:
    """Writes the ``--video-trial`` MP4 and returns its JSON record."""
    from mjxwalk import render

    k = args.video_trial
    poses = render.trial_frames(out["qpos0"], out["trace"], rows[k]["actions"])
    fps = 1.0 / (every * env.dt)
    frames = render.write_video(
        args.video,
        video.renderer,
        video.model,
        poses,
        fps,
        rows[k]["goal"],
        video.goal_radius,
        env.atlas.pelvis_body,
        title=f"trial {k}, checkpoint {step}",
        # a GPU renders shadows for free; software GL spends most of each frame on them
        shadows=video.gpu,
    )
    print(
        f"video: {args.video} (trial {k}, {frames} frames at {fps:g} fps, MUJOCO_GL={video.gl};"
        " the time is burned into each frame)"
    )
    return {
        "path": str(args.video),
        "trial": k,
        "frames": frames,
        "fps": fps,
        "seconds": (frames - 1) / fps,
        "mujoco_gl": video.gl,
    }


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    check_args(args)
    return evaluate(args)


if __name__ == "__main__":
    run_main(main, "mjxwalk.evaluate")
