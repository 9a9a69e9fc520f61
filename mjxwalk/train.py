"""``python -m mjxwalk.train --config configs/low_level.yaml``: train the paper's Q-learner.

The command line of the training run: it validates the config (``load_config``), builds the
command's one env and trainer and checks that its state fits (``build_trainer``), all before
anything is written, then claims the run folder and hands both to the host loop
(``mjxwalk.host_loop``), which runs jitted chunks of ``mjxwalk.trainer`` and between them prints
progress and writes ``metrics.jsonl``, ``episodes.jsonl``, TensorBoard events and orbax
checkpoints. Reaching ``train.total_updates``, Ctrl-C or SIGTERM saves a checkpoint and exits 0;
a stop before the first chunk (``mjxwalk.stopping``) exits 0 at once, leaving no new run folder.
``--resume`` continues from the latest one (``mjxwalk.rundir.resumed_config`` says what may
change). When the latest cannot be read (damaged files, or the empty step folder of a save cut
short), ``--resume`` stops with one line naming the newest checkpoint that reads; it never falls
back on its own, since that would drop the training after it without asking: move the broken
``checkpoints/N`` aside and resume again.

Run folder (``--run-dir``, default ``runs/<phase>-s<seed>-<time>``)::

    config.yaml       the resolved config
    metrics.jsonl     one JSON object per chunk
    episodes.jsonl    one line per finished episode (a uniform sample, capped per chunk)
    tb/               TensorBoard event files
    checkpoints/      orbax checkpoints, one per saved update count
    train.lock        locked while a trainer writes the folder (``mjxwalk.run_lock``)

The trainer spreads over every device JAX sees (``train.devices``, ``mjxwalk.parallel``). For a
multi-host run, start one process per host with ``--coordinator HOST:PORT --num-processes N
--process-id I`` (or ``$MJXWALK_COORDINATOR``, ``$MJXWALK_NUM_PROCESSES``,
``$MJXWALK_PROCESS_ID``) and the same ``--run-dir``; only process 0 writes the run folder.
"""

from __future__ import annotations

import argparse
import contextlib
import stat
from pathlib import Path

import jax

from mjxwalk import config as config_lib
from mjxwalk import parallel, paths, rundir, stopping
from mjxwalk.cli import (
    ArgumentParser,
    add_distributed_flags,
    add_override_flag,
    minutes,
    run_main,
)
from mjxwalk.config.schema import SEED_RANGE, Config
from mjxwalk.errors import UserError
from mjxwalk.jax_setup import cache_dir
from mjxwalk.run_lock import LOCK_NAME

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
# argparse's own usage line would show --config as optional: it is required unless resuming.
USAGE = """%(prog)s --config FILE [--set KEY=VALUE ...] [--run-dir DIR] [--overwrite] [--minutes M]
       %(prog)s --resume --run-dir DIR [--set KEY=VALUE ...] [--config FILE] [--minutes M]"""


#: What --help says of stopping, the folder's lock and the seed.
EPILOG = (
    "Stopping: Ctrl-C or SIGTERM while training saves a checkpoint after the current chunk and"
    " exits 0; a second Ctrl-C quits at once (exit 130). Before the first chunk (building the"
    " env and compiling, minutes on a CPU) the first Ctrl-C or SIGTERM stops at once and exits"
    " 0: a new run's folder is removed, a resumed run's folder is left for --resume. A trainer"
    f" locks its run folder ({LOCK_NAME}): a second one on it is refused. The seed (--set"
    f" seed=N) is an integer in {SEED_RANGE}."
)


def build_parser() -> ArgumentParser:
    """The command's flags."""
    parser = ArgumentParser(
        prog="mjxwalk.train", usage=USAGE, description=__doc__.splitlines()[0], epilog=EPILOG
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="YAML config file, or a name in configs/ (e.g. low_level.yaml); required, but for"
        " --resume, which takes the run's saved config",
    )
    add_override_flag(parser, "override one config value, e.g. --set env.num_envs=64 (repeatable)")
    parser.add_argument(
        "--run-dir", metavar="DIR", help="run folder (default: runs/<phase>-s<seed>-<time>)"
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue the run in --run-dir from its checkpoint"
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in an existing --run-dir (the old one is renamed, never deleted)",
    )
    parser.add_argument(
        "--minutes",
        type=minutes,
        metavar="M",
        help="stop after the first chunk that ends with M minutes of training done in this"
        " command (the chunks' own time: compiling, logs and saves apart), saving a checkpoint;"
        " train.total_updates still stops it first",
    )
    add_distributed_flags(parser)
    return parser


def parse_args(argv=None) -> argparse.Namespace:
    args = build_parser().parse_args(argv)
    if args.resume and args.overwrite:
        raise UserError(
            "--resume and --overwrite exclude each other: --resume continues the run in --run-dir,"
            " --overwrite starts a new one there"
        )
    return args


def config_path(name: str) -> Path:
    """A path as given, or else a bare name looked up in ``configs/``."""
    path = Path(name)
    if path.is_file() or path.parent != Path("."):
        return path
    for candidate in (CONFIG_DIR / name, CONFIG_DIR / f"{name}.yaml"):
        if candidate.is_file():
            return candidate
    return path


def load_config(args: argparse.Namespace, backend: str) -> Config:
    """The resolved config of the command, with the checks that need nothing built: the config
    itself, and for a writer the run folder's permissions. Nothing is written."""
    if not parallel.is_writer():
        # another process of a multi-host run: the same config, and no writes
        if not args.run_dir:
            raise UserError("a multi-host run needs --run-dir (the same on every process)")
        if args.resume:
            cfg = config_lib.from_dict(rundir.saved_config(args.run_dir), args.overrides)
        else:
            cfg = config_lib.load(config_path(args.config), args.overrides)
        return config_lib.resolve(cfg, backend)
    if args.resume:
        if not args.run_dir:
            raise UserError("--resume needs --run-dir, the run folder to continue")
        rundir.check_writable(args.run_dir, resume=True)
        given = config_path(args.config) if args.config else None
        return rundir.resumed_config(args.run_dir, args.overrides, given, backend)
    if not args.config:
        raise UserError("--config is required (e.g. --config configs/low_level.yaml)")
    if jax.process_count() > 1 and not args.run_dir:
        raise UserError("a multi-host run needs --run-dir (the same on every process)")
    cfg = config_lib.resolve(config_lib.load(config_path(args.config), args.overrides), backend)
    _check_demo_file(cfg)
    rundir.check_writable(run_root(args, cfg), resume=False, overwrite=args.overwrite)
    return cfg


def run_root(args: argparse.Namespace, cfg: Config) -> Path:
    """The run folder: ``--run-dir``, or the phase and seed's default under ``runs/``."""
    return Path(args.run_dir or rundir.default_run_dir(cfg.phase, cfg.seed))


def build_trainer(cfg: Config, make_env=None):
    """The command's one env and one trainer (``make_env(cfg)``, the phase's own env when
    None), sharded over the run's mesh: the memory check, init or restore, and the chunk all
    use them, so the env is built and ``init`` traced once. Refuses a batch that does not split
    over the devices, and a state that cannot fit in their memory (``check_memory``)."""
    # imported only now: the trainer's modules make device arrays, and --help needs none of it
    from mjxwalk import phases, trainer

    mesh = parallel.make_mesh(cfg)
    env = (make_env or phases.make_env)(cfg)
    trainer_ = trainer.make_train(cfg, env, mesh=mesh)
    check_memory(trainer_)
    return trainer_


def _claim(stop, root, *, resume: bool, overwrite: bool, cfg) -> rundir.Claim:
    """The run folder, claimed under ``stop``'s lock so that a stop cannot cut the claim in
    half, and undone by it if the run stops before training."""
    with stop.writing() if stop is not None else contextlib.nullcontext():
        claim = rundir.claim(
            root, resume=resume, overwrite=overwrite, config_dict=config_lib.to_dict(cfg)
        )
        if stop is not None:
            stop.on_stop(claim.undo)
    return claim


#: Seconds from the start to the first chunk with an empty compilation cache: the default config
#: (configs/low_level.yaml) on a 2-core Intel Xeon took 399 s of CPU time (building the env,
#: tracing, compiling init and the chunk), one core busy throughout: XLA compiled on one thread.
#: So an idle 2-core machine takes about as long; this one was shared with other work (1368 s).
CPU_STARTUP_S = 400


def startup_line() -> str:
    """The line printed as the start-up's minutes of building the env and compiling begin,
    which would otherwise pass in silence."""
    where = f"cached after in {cache_dir()}"
    if jax.default_backend() == "cpu":
        return (
            f"mjxwalk.train: compiling the training chunk; about {CPU_STARTUP_S} s on a 2-core"
            f" CPU for configs/low_level.yaml, {where}"
        )
    return f"mjxwalk.train: compiling the training chunk; {where}"


def check_memory(trainer_) -> None:
    """Refuses a run whose state cannot fit in the devices' memory (``mjxwalk.memory``),
    sized from the (global) shapes of the trainer's init: nothing is compiled or allocated."""
    from mjxwalk import memory

    abstract = trainer_.init_shapes(jax.random.PRNGKey(trainer_.cfg.seed))
    memory.check_fits(abstract, jax.devices()[: trainer_.plan.devices])


def _check_demo_file(cfg) -> None:
    """A missing ``shaping.demo_file`` is refused before the run folder is made."""
    demo_file = cfg.shaping.demo_file
    if not (cfg.shaping.enabled and demo_file):
        return
    where = "config.shaping.demo_file"
    st = paths.probe(demo_file, f"{where} {demo_file}")
    if st is None:
        raise UserError(f"{where}: demonstration file {demo_file} does not exist")
    if not stat.S_ISREG(st.st_mode):
        raise UserError(f"{where} {demo_file} is not a regular file: it is {paths.kind(st)}")


def main(argv=None, make_env=None) -> int:
    """The command. ``make_env(cfg)`` builds the env (the phase's own when None; the tests pass
    a toy env)."""
    args = parse_args(argv)
    # until training begins a SIGTERM or Ctrl-C stops at once, leaving no new run folder
    with stopping.RunStop("mjxwalk.train") as stop:
        return _train(args, make_env, stop)


def _train(args: argparse.Namespace, make_env, stop: stopping.RunStop) -> int:
    # before anything touches a device: a multi-host run must join first
    parallel.initialize_distributed(args.coordinator, args.num_processes, args.process_id)
    # imported only now: its modules make device arrays, and --help needs none of it
    from mjxwalk import host_loop

    cfg = load_config(args, jax.default_backend())
    if parallel.is_writer():
        print(startup_line(), flush=True)  # the checks above take a moment, the rest minutes
    trainer_ = build_trainer(cfg, make_env)
    if not parallel.is_writer():
        run = rundir.RunDir(Path(args.run_dir))
        return host_loop.train(trainer_, run, resume=args.resume, stop=stop, minutes=args.minutes)
    root = args.run_dir if args.resume else run_root(args, cfg)
    claim = _claim(stop, root, resume=args.resume, overwrite=args.overwrite, cfg=cfg)
    try:
        return host_loop.train(
            trainer_, claim.run, resume=args.resume, stop=stop, minutes=args.minutes
        )
    except BaseException:
        # an error before the first chunk (a checkpoint that cannot be restored, say) leaves
        # the folder as a stop then would: no new folder, a resumed one as it was
        with stop.writing():
            if not stop.training_began:
                claim.undo()
        raise
    finally:
        claim.release()


if __name__ == "__main__":
    run_main(main, "mjxwalk.train")
