"""The host loop around the jitted chunk: progress, metrics, checkpoints and signals.

``train(trainer, run, resume)`` takes the command's trainer (``mjxwalk.train.build_trainer``),
restores the run's latest checkpoint or initialises a fresh state, compiles the chunk once and
then runs it until ``train.total_updates``, Ctrl-C or SIGTERM. Between chunks it prints
progress and writes ``metrics.jsonl`` (``chunk_record``), ``episodes.jsonl``, TensorBoard events
and, every ``train.checkpoint_every`` chunks and at the end, an orbax checkpoint. In a
multi-host run every process runs the loop in step and only process 0 writes
(``mjxwalk.parallel.is_writer``). The command line (``python -m mjxwalk.train``) is
``mjxwalk.train``.
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils

from mjxwalk import checkpoint, chunk_metrics, log_cut, metrics_log, parallel, stopping, trainer
from mjxwalk.errors import UserError
from mjxwalk.jax_setup import enable_compilation_cache
from mjxwalk.shaping import demo_set
from mjxwalk.shaping.explorer import Shaping

#: Chunks in a row whose every update was skipped as non-finite before the run gives up.
STALLED_CHUNKS = 10


class _Nowhere:
    """The writers and progress display of a process that writes nothing (multi-host, not 0)."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info) -> None:
        return None


def _agreed(flag: bool) -> bool:
    """``flag`` as process 0 has it, in a multi-host run (every process leaves the loop after
    the same chunk); this process's own otherwise."""
    if jax.process_count() == 1:
        return flag
    return bool(multihost_utils.broadcast_one_to_all(np.asarray(flag)))


def _stop_agreed(stop) -> bool:
    """Whether to stop: this process's signal, or in a multi-host run process 0's."""
    return _agreed(stop.requested)


def train(trainer_: trainer.Trainer, run, resume: bool, stop=None, minutes=None) -> int:
    """The host loop of ``trainer_`` (``mjxwalk.train.build_trainer``: the command's one env and
    trainer, without shaping; the run's shaping is added here, since its demonstrations may be
    recorded into the run folder). ``stop`` is the command's ``stopping.RunStop``
    (``stopping.LoopStop``, the loop's stop requests alone, when None): the start-up's writes to
    the run folder happen under its ``writing``, and its ``begin_training`` comes just before the
    first chunk. ``minutes`` (``--minutes``) ends the run after the first chunk that brings the
    chunks' own seconds in this command to that many minutes."""
    stop = stop if stop is not None else stopping.LoopStop()
    enable_compilation_cache()
    cfg = trainer_.cfg
    t = cfg.train
    writer = parallel.is_writer()
    say = print if writer else (lambda *a, **k: None)
    devices = trainer_.plan.devices
    hosts = f" on {jax.process_count()} hosts" if jax.process_count() > 1 else ""
    say(
        f"mjxwalk.train: phase {cfg.phase}, {cfg.env.num_envs} envs on {devices}"
        f" {jax.devices()[0].platform} device(s) ({jax.devices()[0].device_kind}){hosts},"
        f" run folder {run.root}"
    )
    if cfg.shaping.enabled:
        trainer_ = trainer_.with_shaping(_shaping(cfg, run, trainer_.env, say, stop))
    ckpts = None
    if writer:
        with stop.writing():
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
    if resume and writer:
        # The killed run may have logged updates after its last checkpoint; this run logs them
        # again, so they move aside first (mjxwalk.log_cut).
        with stop.writing():
            notes = log_cut.cut_logs(run, int(state.updates))
        for note in notes:
            say(note)

    start = time.monotonic()
    chunk = compile_chunk(trainer_, state)
    compile_s = time.monotonic() - start

    # from here on a stop ends the loop with a checkpoint; the writers below make the logs
    stop.begin_training()
    if writer:
        metrics_file = metrics_log.JsonlWriter(run.metrics_path)
        episodes_file = metrics_log.JsonlWriter(run.episodes_path)
        board = metrics_log.TensorBoardWriter(run.tb_dir)
        progress_display = metrics_log.Progress(t.total_updates)
    else:
        metrics_file = episodes_file = board = progress_display = _Nowhere()
    chunks_done = stalled = 0
    trained_s, budget_s = 0.0, None if minutes is None else 60.0 * minutes
    over_budget = False
    with stop.training(), progress_display as progress:
        progress.compile_done(compile_s)
        while int(state.updates) < t.total_updates and not over_budget and not _stop_agreed(stop):
            tic = time.monotonic()
            state, out = chunk(state)
            jax.block_until_ready(state.updates)
            seconds = time.monotonic() - tic
            trained_s += seconds
            # process 0's clock decides, so that every process of a multi-host run stops alike
            over_budget = budget_s is not None and _agreed(trained_s >= budget_s)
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
                # Every event up to the checkpoint reaches the disk before it: a resumed run
                # cuts the later ones (mjxwalk.log_cut), and nothing of its own update is lost.
                board.flush()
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
        board.flush()
        checkpoint.save_state(ckpts, state, cfg)
    if stop.requested:
        why = "stop requested"
    elif int(state.updates) >= t.total_updates:
        why = "budget reached"
    elif over_budget:
        why = f"time budget reached ({trained_s / 60:.1f} of {minutes:g} min training)"
    else:
        why = "stop requested"  # by process 0 of a multi-host run
    say(
        f"{why}: {int(state.updates)} updates, {trainer.u64_value(state.env_steps)} env steps;"
        f" checkpoint {int(state.updates)} saved in {run.checkpoints_dir}"
    )
    for closer in (metrics_file, episodes_file, board, ckpts):
        if closer is not None:
            closer.close()
    return 0


def compile_chunk(trainer_, state):
    """The chunk compiled for ``state``'s shapes: the longest step of the start-up."""
    return trainer_.jit_chunk().lower(state).compile()


def _shaping(cfg, run, env, say, stop):
    """The shaping explorer of the run: its demonstration set is read from ``shaping.demo_file``,
    or from the run folder's ``demos.npz``, which is recorded first when it is missing."""
    s = cfg.shaping
    path = Path(s.demo_file) if s.demo_file else run.demos_path
    if path.is_file() or s.demo_file:
        demos = demo_set.load(path, cfg)
        say(f"shaping with the {len(demos.codes)} demonstrations of {path}")
    else:
        demos = demo_set.build(cfg, say, low=env)  # the run's own env records them
        if parallel.is_writer():
            with stop.writing():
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
