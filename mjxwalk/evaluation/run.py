"""One evaluation, as ``python -m mjxwalk.evaluate`` asks for it once its flags are checked.

``load_config`` reads a run's saved config and ``load_policy`` restores one of its checkpoints
(``Policy``); ``evaluate`` runs the trials (``evaluation.rollout``), prints the table and summary
and writes what the flags ask for (``evaluation.report``). A missing run folder, no checkpoint,
a damaged checkpoint or one that does not fit the config is a ``UserError``.
"""

from __future__ import annotations

import argparse
import dataclasses
import stat
from pathlib import Path
from typing import Any

import jax

from mjxwalk import checkpoint, memory, paths, phases, plots, render, rundir
from mjxwalk import config as config_lib
from mjxwalk.errors import UserError
from mjxwalk.evaluation import push as push_lib
from mjxwalk.evaluation import report as report_lib
from mjxwalk.evaluation import rollout as rollout_lib
from mjxwalk.jax_setup import enable_compilation_cache
from mjxwalk.policy import make_policy


def load_config(run_dir: str | Path, backend: str):
    """The run's saved config, resolved for ``backend``.

    Raises:
        UserError: The folder is missing or is not a run folder.
        ConfigError: ``config.yaml`` is not a valid config.
    """
    root = Path(run_dir)
    st = paths.probe(root, f"run folder {root}")
    if st is None:
        raise UserError(f"run folder {root} not found")
    if not stat.S_ISDIR(st.st_mode):
        raise UserError(f"run folder {root} is {paths.kind(st)}, not a folder")
    run = rundir.RunDir(root)
    if paths.probe(run.config_path, f"run folder {root}") is None:
        raise UserError(f"{root} is not a run folder: it has no config.yaml")
    cfg = config_lib.from_dict(rundir.saved_config(run))
    return trial_config(config_lib.resolve(cfg, backend))


def trial_config(cfg):
    """``cfg`` as the trials run it: a trial ends at its goal (``env.on_goal: end``) even where
    training went on past goals, so that every row is one goal's outcome."""
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, on_goal="end"))


@dataclasses.dataclass(frozen=True)
class Policy:
    """What a checkpoint gives the evaluation: the greedy policy of the run's config
    (``mjxwalk.policy.GreedyPolicy``, or any object with its ``env``, ``space`` and ``act``)
    and the learned parameters."""

    actor: Any
    params: dict
    step: int
    updates: int
    env_state_bytes: int = 0  # the memory one env's state takes (one trial holds one)


def load_policy(run_dir: str | Path, cfg, step: int | None, env=None) -> Policy:
    """Restores checkpoint ``step`` (the latest when None) of a run into its config's greedy
    policy (``mjxwalk.policy.make_policy``) on ``env`` (the phase's own when None): the
    parameters and counters alone, with no trainer, replay memory or optimiser built.

    Raises:
        UserError: No checkpoints, no such step, or a checkpoint that cannot be read into the
            config's state (damaged files, or a config that changed since, e.g. other widths).
    """
    run = rundir.RunDir(Path(run_dir))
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
        env = env if env is not None else phases.make_env(cfg)
        actor = make_policy(cfg, env)
        # Unsharded, on one device: a checkpoint holds whole arrays whatever the device count
        # it was written with, so any run's restores here. Only the parameters and counters
        # are read: no replay memory, and no env states, which a changed model (other contact
        # slots, say) would no longer fit.
        restored = checkpoint.restore_policy(ckpts, actor.abstract_params(), chosen)
    one_env = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    return Policy(
        actor=actor,
        params=restored["params"],
        step=chosen,
        updates=int(restored["updates"]),
        env_state_bytes=sum(memory.leaf_bytes(x) for x in jax.tree.leaves(one_env)),
    )


def evaluate(args: argparse.Namespace) -> int:
    """Runs the evaluation the flags ask for, printing as it goes. Returns the exit code.

    Args:
        args: ``mjxwalk.evaluate``'s checked flags.
    """
    backend = jax.default_backend()
    cfg = load_config(args.run_dir, backend)
    if args.safe_mode:
        cfg = dataclasses.replace(cfg, steps=dataclasses.replace(cfg.steps, safe_mode=True))
    cfg = with_goal_flags(cfg, args)
    run = rundir.RunDir(Path(args.run_dir))
    if args.plots:
        for path in (run.metrics_path, run.episodes_path):
            if not path.is_file():
                raise UserError(f"--plots needs {path}, which is missing")
    video = report_lib.open_video(cfg, backend) if args.video else None
    try:
        return _evaluate(args, cfg, run, video)
    finally:
        # a GL context left to the garbage collector at exit makes EGL print tracebacks
        if video is not None:
            video.renderer.close()


def with_goal_flags(cfg, args: argparse.Namespace):
    """``cfg`` with the goals ``--goal-distance`` and ``--goal-sight`` ask for, if any."""
    if args.goal_distance is not None:
        cfg = with_goal_distance(cfg, args.goal_distance)
    if args.goal_sight is not None:
        cfg = with_goal_sight(cfg, args.goal_sight)
    return cfg


def with_goal_sight(cfg, sight: float):
    """``cfg`` with the state seeing the goal at most ``sight`` m away (``--goal-sight``,
    ``env.goal_sight``): the same parameters, another input for goals farther away.

    Raises:
        UserError: The phase is not the low level, or ``sight`` is not beyond the goal radius.
    """
    if cfg.phase != "low_level":
        raise UserError(f"--goal-sight is for the low level only (the run's phase is {cfg.phase})")
    if sight <= cfg.env.goal_radius:
        raise UserError(
            f"--goal-sight {sight:g} m must exceed the run's goal radius"
            f" ({cfg.env.goal_radius:g} m)"
        )
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, goal_sight=sight))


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
    env = dataclasses.replace(cfg.env, goal_distance=distance)
    return trial_config(dataclasses.replace(cfg, env=env))


def check_trials_fit(episodes: int, env_state_bytes: int) -> None:
    """Refuses, before anything is compiled, trials whose env states alone cannot fit in
    memory (a lower bound, as ``mjxwalk.memory``'s: a refusal is certain, a pass no promise).

    Raises:
        UserError: ``--episodes N needs at least X of memory ...``.
    """
    need = episodes * env_state_bytes
    device = jax.devices()[0]
    have, where = memory.device_bytes(device), f"the device ({device.device_kind}) has"
    if have is None:
        have, where = memory.host_available_bytes(), "the host has"
    if have is not None and need > have:
        raise UserError(
            f"--episodes {episodes} needs at least {memory.format_bytes(need)} of memory for the"
            f" trials' states, but {where} {memory.format_bytes(have)} available; lower --episodes"
        )


def _evaluate(args: argparse.Namespace, cfg, run, video: report_lib.Video | None) -> int:
    enable_compilation_cache()
    policy = load_policy(run.root, cfg, args.step)
    check_trials_fit(args.episodes, policy.env_state_bytes)
    return evaluate_policy(args, cfg, run, policy, video)


def evaluate_policy(
    args: argparse.Namespace,
    cfg,
    run,
    policy: Policy,
    video: report_lib.Video | None = None,
    *,
    prog: str = "mjxwalk.evaluate",
    acting: str = "greedy policy",
) -> int:
    """The trials of a restored ``policy`` (its ``actor``: the greedy policy, or any object
    with its ``env``, ``space`` and ``act``): the table, the summary and what the flags ask for.
    ``mjxwalk.baselines.evaluate_ppo`` runs its policies through here too, so that both methods
    get the same trials and the same report. Returns the exit code."""
    env = policy.actor.env
    max_steps = rollout_lib.eval_steps(args.max_seconds, env.max_steps * env.period, env.period)
    every = render.frame_interval(env.substeps, env.dt)
    print(
        f"{prog}: run {run.root}, checkpoint {policy.step} ({policy.updates} updates),"
        f" phase {cfg.phase}, {acting}" + (", safe mode" if args.safe_mode else "")
    )
    print(
        f"{args.episodes} trials on {jax.devices()[0].platform}, seed {args.seed}, up to"
        f" {max_steps * env.period:g} s each ({max_steps} actions of {env.period:g} s)"
        + (f", goals {cfg.env.goal_distance:g} m away" if cfg.env.goal_distance > 0 else "")
        + (f", seen at most {cfg.env.goal_sight:g} m away" if cfg.env.goal_sight > 0 else ""),
        flush=True,
    )
    push_newtons = getattr(args, "push", 0.0) or 0.0
    try:
        rollout = rollout_lib.make_rollout(
            policy.actor, args.episodes, max_steps, every, push_newtons
        )
    except ValueError as err:  # a push longer than the env's command period
        raise UserError(f"--push {push_newtons:g} N on phase {cfg.phase}: {err}") from None
    # the video trial is an argument, not a constant, so every choice shares one program
    out = rollout_lib.run_trials(
        rollout, policy.params, jax.random.PRNGKey(args.seed), args.video_trial, max_steps
    )
    rows = report_lib.trial_rows(out, env.period)
    if push_newtons > 0:
        rows = report_lib.with_pushes(rows, out["push_start_step"], env.period)
    summary = report_lib.summarise(rows)
    bearings = report_lib.by_goal_bearing(rows)
    print(report_lib.format_table(rows))
    print(report_lib.format_summary(summary))
    print(report_lib.format_bearings(bearings), flush=True)
    if push_newtons > 0:
        print(report_lib.format_pushes(push_newtons, summary), flush=True)

    report = {
        "run_dir": str(run.root),
        "checkpoint": policy.step,
        "updates": policy.updates,
        "phase": cfg.phase,
        "train_seed": cfg.seed,
        "seed": args.seed,
        "episodes": args.episodes,
        "max_seconds": max_steps * env.period,
        "period_s": env.period,
        "safe_mode": bool(args.safe_mode),
        "goal_distance": cfg.env.goal_distance or None,
        "goal_sight": cfg.env.goal_sight or None,
        "trials": rows,
        "summary": summary,
        "by_goal_bearing": bearings,
        "push": push_newtons,
        "push_seconds": push_lib.PUSH_SECONDS if push_newtons > 0 else None,
        "push_gap_seconds": list(push_lib.GAP_SECONDS) if push_newtons > 0 else None,
        "plots": None,
        "video": None,
    }
    if args.plots:
        written = plots.write_plots(run.root, args.plots)
        report["plots"] = [str(p) for p in written]
        print(f"plots: {', '.join(map(str, written))}")
    if video is not None:
        report["video"] = report_lib.render_trial(args, video, out, rows, env, every, policy.step)
    if args.json:
        report_lib.write_json(args.json, report)
        print(f"json: {args.json}")
    return 0
