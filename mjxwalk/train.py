"""``python -m mjxwalk.train --config configs/low_level.yaml``: train the paper's Q-learner.

The host loop around ``mjxwalk.trainer``: it validates the config, prepares the run folder, runs
jitted chunks, and between them prints progress and writes ``metrics.jsonl``, ``episodes.jsonl``,
TensorBoard events and orbax checkpoints. Reaching ``train.total_updates``, Ctrl-C or SIGTERM
saves a checkpoint and exits 0; ``--resume`` continues from the latest one.

Run folder (``--run-dir``, default ``runs/<phase>-s<seed>-<time>``)::

    config.yaml       the resolved config
    metrics.jsonl     one JSON object per chunk
    episodes.jsonl    one line per finished episode (a uniform sample, capped per chunk)
    tb/               TensorBoard event files
    checkpoints/      orbax checkpoints, one per saved update count

The trainer spreads over every device JAX sees (``train.devices``, ``mjxwalk.parallel``). For a
multi-host run, start one process per host with ``--coordinator HOST:PORT --num-processes N
--process-id I`` (or ``$MJXWALK_COORDINATOR``, ``$MJXWALK_NUM_PROCESSES``,
``$MJXWALK_PROCESS_ID``) and the same ``--run-dir``; only process 0 writes the run folder.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mjxwalk import config as config_lib
from mjxwalk.cli import add_override_flag, run_main
from mjxwalk.errors import UserError

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
#: Keys that may differ between a run's saved config and the one given with --resume.
RESUMABLE_CHANGES = ("train.total_updates", "train.devices")
#: Chunks in a row whose every update was skipped as non-finite before the run gives up.
STALLED_CHUNKS = 10


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="mjxwalk.train", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--config", help="YAML config file, or a name in configs/ (e.g. low_level.yaml)"
    )
    add_override_flag(parser, "override one config value, e.g. --set env.num_envs=64 (repeatable)")
    parser.add_argument("--run-dir", help="run folder (default: runs/<phase>-s<seed>-<time>)")
    parser.add_argument(
        "--resume", action="store_true", help="continue the run in --run-dir from its checkpoint"
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in an existing --run-dir (the old one is renamed, never deleted)",
    )
    from mjxwalk import parallel

    parallel.add_distributed_flags(parser)
    return parser.parse_args(argv)


def config_path(name: str) -> Path:
    """A path as given, or else a bare name looked up in ``configs/``."""
    path = Path(name)
    if path.is_file() or path.parent != Path("."):
        return path
    for candidate in (CONFIG_DIR / name, CONFIG_DIR / f"{name}.yaml"):
        if candidate.is_file():
            return candidate
    return path


def load_config(args: argparse.Namespace, backend: str):
    """The resolved config and the run folder, with every check done before anything is
    written."""
    from mjxwalk import parallel, rundir

    if not parallel.is_writer():
        # another process of a multi-host run: the same config, and no writes
        if not args.run_dir:
            raise UserError("a multi-host run needs --run-dir (the same on every process)")
        if args.resume:
            cfg = config_lib.from_dict(rundir.saved_config(args.run_dir), args.overrides)
        else:
            cfg = config_lib.load(config_path(args.config), args.overrides)
        return config_lib.resolve(cfg, backend), rundir.RunDir(Path(args.run_dir))
    if args.resume:
        if not args.run_dir:
            raise UserError("--resume needs --run-dir, the run folder to continue")
        if not Path(args.run_dir).is_dir():
            raise UserError(f"cannot resume {args.run_dir}: no such folder")
        saved = rundir.saved_config(args.run_dir)
        for assignment in args.overrides:
            key = assignment.split("=", 1)[0].strip()
            if key not in RESUMABLE_CHANGES:
                raise UserError(
                    f"--set {key} cannot change on --resume (only {', '.join(RESUMABLE_CHANGES)})"
                )
        cfg = config_lib.from_dict(saved, args.overrides)
        if args.config:
            given = config_lib.resolve(
                config_lib.load(config_path(args.config), args.overrides), backend
            )
            changed = [
                k
                for k in rundir.config_mismatch(config_lib.to_dict(cfg), config_lib.to_dict(given))
                if k not in RESUMABLE_CHANGES
            ]
            if changed:
                raise UserError(
                    f"--config differs from the run's saved config in {', '.join(changed)};"
                    " resume without --config, or start a new run"
                )
            cfg = given
        cfg = config_lib.resolve(cfg, backend)
        parallel.check_divisible(cfg, parallel.device_count(cfg))
        return cfg, rundir.prepare(
            args.run_dir, resume=True, overwrite=False, config_dict=config_lib.to_dict(cfg)
        )
    if not args.config:
        raise UserError("--config is required (e.g. --config configs/low_level.yaml)")
    import jax

    if jax.process_count() > 1 and not args.run_dir:
        raise UserError("a multi-host run needs --run-dir (the same on every process)")
    cfg = config_lib.resolve(config_lib.load(config_path(args.config), args.overrides), backend)
    parallel.check_divisible(cfg, parallel.device_count(cfg))
    root = args.run_dir or rundir.default_run_dir(cfg.phase, cfg.seed)
    return cfg, rundir.prepare(
        root, resume=False, overwrite=args.overwrite, config_dict=config_lib.to_dict(cfg)
    )


class _Nowhere:
    """The writers and progress display of a process that writes nothing (multi-host, not 0)."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info) -> None:
        return None


def _stop_agreed(stop) -> bool:
    """Whether to stop: this process's signal, or in a multi-host run process 0's, so that every
    process leaves the loop after the same chunk."""
    import jax

    if jax.process_count() == 1:
        return stop.requested
    import numpy as np
    from jax.experimental import multihost_utils

    return bool(multihost_utils.broadcast_one_to_all(np.asarray(stop.requested)))


def train(cfg, run, resume: bool, make_env=None) -> int:
    """The host loop. ``make_env(cfg)`` builds the env (the phase's own when None; the tests
    pass a toy env)."""
    import jax

    from mjxwalk import checkpoint, chunk_metrics, metrics_log, parallel, trainer
    from mjxwalk.jax_setup import enable_compilation_cache

    enable_compilation_cache()
    t = cfg.train
    writer = parallel.is_writer()
    say = print if writer else (lambda *a, **k: None)
    mesh = parallel.make_mesh(cfg)
    hosts = f" on {jax.process_count()} hosts" if jax.process_count() > 1 else ""
    say(
        f"mjxwalk.train: phase {cfg.phase}, {cfg.env.num_envs} envs on {mesh.size}"
        f" {jax.devices()[0].platform} device(s) ({jax.devices()[0].device_kind}){hosts},"
        f" run folder {run.root}"
    )
    env = make_env(cfg) if make_env is not None else None
    shaping = _shaping(cfg, run, env, say) if cfg.shaping.enabled else None
    trainer_ = trainer.make_train(cfg, env, mesh=mesh, shaping=shaping)
    ckpts = None
    if writer:
        ckpts = checkpoint.Checkpoints(run.checkpoints_dir, keep=t.keep_checkpoints)
    elif resume and run.checkpoints_dir.is_dir():
        ckpts = checkpoint.Checkpoints(run.checkpoints_dir, read_only=True)
    abstract = trainer_.abstract_state(jax.random.PRNGKey(cfg.seed))
    if resume and ckpts is not None and ckpts.latest_step() is not None:
        state = checkpoint.restore_state(ckpts, abstract, trainer_, cfg)
        say(f"resumed from checkpoint {ckpts.latest_step()} ({int(state.updates)} updates)")
    else:
        if resume:
            say("no checkpoint in the run folder yet; starting it from the beginning")
        state = trainer_.jit_init()(jax.random.PRNGKey(cfg.seed))

    start = time.monotonic()
    chunk = trainer_.jit_chunk().lower(state).compile()
    compile_s = time.monotonic() - start

    if writer:
        metrics_file = metrics_log.JsonlWriter(run.metrics_path)
        episodes_file = metrics_log.JsonlWriter(run.episodes_path)
        board = metrics_log.TensorBoardWriter(run.tb_dir)
        progress_display = metrics_log.Progress(t.total_updates)
    else:
        metrics_file = episodes_file = board = progress_display = _Nowhere()
    chunks_done = stalled = 0
    with metrics_log.StopSignal() as stop, progress_display as progress:
        progress.compile_done(compile_s)
        while int(state.updates) < t.total_updates and not _stop_agreed(stop):
            tic = time.monotonic()
            state, out = chunk(state)
            jax.block_until_ready(state.updates)
            seconds = time.monotonic() - tic
            chunks_done += 1
            record = chunk_record(trainer_, state, out, seconds)
            metrics_file.write(record)
            for row in chunk_metrics.episodes(out):
                episodes_file.write({"update": record["update"], **row})
            board.scalars(record, record["update"])
            progress.update(
                {
                    **record,
                    "episode_reward": record["episode_return_mean"],
                    "actions_before_fall": record["actions_before_fall_mean"],
                }
            )
            if chunks_done % t.checkpoint_every == 0:
                checkpoint.save_state(ckpts, state, cfg)
            stalled = (
                stalled + 1
                if record["skipped_updates_chunk"] and not record["chunk_updates"]
                else 0
            )
            if stalled >= STALLED_CHUNKS:
                checkpoint.save_state(ckpts, state, cfg)
                raise UserError(
                    f"training diverged: every update of the last {STALLED_CHUNKS} chunks had a"
                    f" non-finite loss or gradient (checkpoint {int(state.updates)} saved);"
                    " lower agent.learning_rate or set agent.grad_clip"
                )
        checkpoint.save_state(ckpts, state, cfg)
    stopped = stop.requested or int(state.updates) < t.total_updates
    why = "stop requested" if stopped else "budget reached"
    say(
        f"{why}: {int(state.updates)} updates, {trainer.u64_value(state.env_steps)} env steps;"
        f" checkpoint {int(state.updates)} saved in {run.checkpoints_dir}"
    )
    for closer in (metrics_file, episodes_file, board, ckpts):
        if closer is not None:
            closer.close()
    return 0


def _shaping(cfg, run, env, say):
    """The shaping explorer of the run: its demonstration set is read from ``shaping.demo_file``,
    or from the run folder's ``demos.npz``, which is recorded first when it is missing."""
    import jax.numpy as jnp

    from mjxwalk import parallel
    from mjxwalk.shaping import demo_set
    from mjxwalk.shaping.explorer import Shaping

    s = cfg.shaping
    path = Path(s.demo_file) if s.demo_file else run.demos_path
    if path.is_file() or s.demo_file:
        demos = demo_set.load(path, cfg)
        say(f"shaping with the {len(demos.codes)} demonstrations of {path}")
    else:
        demos = demo_set.build(cfg, say)
        if parallel.is_writer():
            demo_set.save(path, demos)
            say(f"  saved as {path}")
    if not demos.lengths.any():
        raise UserError(
            f"every demonstration in {path} fell at its first command; nothing to shape with"
            " (a finer env.step_fraction and a faster env.control_hz help)"
        )
    return Shaping(
        codes=jnp.asarray(demos.codes),
        goals=jnp.asarray(demos.goals),
        lengths=jnp.asarray(demos.lengths),
        probability=s.probability,
        per=s.per,
        mutation=s.mutation,
    )


def chunk_record(trainer_, state, out, seconds: float) -> dict:
    """The metrics.jsonl line of one chunk."""
    from mjxwalk import chunk_metrics, trainer

    summary = chunk_metrics.summarise(out)
    env_steps_chunk = trainer_.cfg.train.iterations_per_chunk * trainer_.num_envs
    return {
        "update": int(state.updates),
        "env_steps": trainer.u64_value(state.env_steps),
        "episodes": trainer.u64_value(state.episodes),
        "skipped_updates": int(state.skipped_updates),
        **summary,
        "chunk_seconds": seconds,
        "updates_per_s": summary["chunk_updates"] / seconds,
        "env_steps_per_s": env_steps_chunk / seconds,
    }


def main(argv=None, make_env=None) -> int:
    args = parse_args(argv)
    from mjxwalk import parallel

    parallel.initialize_distributed(args.coordinator, args.num_processes, args.process_id)
    import jax

    cfg, run = load_config(args, jax.default_backend())
    return train(cfg, run, resume=args.resume, make_env=make_env)


if __name__ == "__main__":
    run_main(main, "mjxwalk.train")
