"""``python -m mjxwalk.export --run-dir RUN --out policies/NAME``: a trained run's policy, to ship.

    python -m mjxwalk.export --run-dir RUN [--step N] --out policies/NAME --device TEXT
        --commit SHA [--trained TEXT]

It reads the parameters and counters of checkpoint N of the run (the latest by default) and
writes a policy folder (``mjxwalk.policy_folder``): the run's config, a checkpoint of the
parameters and counters alone (a few MB; no optimiser state, replay memory or env states), and
a README whose four lines say how it was trained (``--trained``, by default the config beside
it), on what (``--device``, e.g. "one H100"), for how long (the updates, env steps and chunk
time of the run's ``metrics.jsonl`` up to that checkpoint) and at which commit (``--commit``,
the commit the run trained at). Then ``mjxwalk.evaluate --run-dir policies/NAME --json
policies/NAME/evaluation.json`` adds the evaluation it produced.

``--out`` must not exist: nothing is ever overwritten. The folder is written under a temporary
name and renamed when complete, so a failed export leaves nothing behind. A missing run, no or
a damaged checkpoint, an invalid config or a bad flag is a one-line error with exit code 2.
(Whether the config still fits the parameters is the evaluation's to check.)
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
from collections.abc import Sequence
from pathlib import Path

from mjxwalk.cli import ArgumentParser, run_main
from mjxwalk.errors import UserError
from mjxwalk.paths import check_output_folder

PROG = "mjxwalk.export"
DEFAULT_TRAINED = "`python -m mjxwalk.train` with the config.yaml beside this file"


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", required=True, metavar="RUN", help="the trained run folder")
    parser.add_argument(
        "--step", type=int, metavar="N", help="checkpoint to export (default: the latest)"
    )
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="the policy folder to write (must not exist)"
    )
    parser.add_argument(
        "--device", required=True, metavar="TEXT", help='what it trained on, e.g. "one H100"'
    )
    parser.add_argument(
        "--commit", required=True, metavar="SHA", help="the commit the run trained at"
    )
    parser.add_argument(
        "--trained",
        metavar="TEXT",
        default=DEFAULT_TRAINED,
        help="how it was trained, e.g. its mjxwalk.train command (default: the config beside it)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def check_args(args: argparse.Namespace) -> None:
    """Every check that needs no JAX, before anything is read or written.

    Raises:
        UserError: The run folder is missing, ``--out`` exists or cannot be written, or a flag's
            text is unfit for the README.
    """
    run = Path(args.run_dir)
    if not (run / "config.yaml").is_file():
        what = "not found" if not run.exists() else "is not a run folder: it has no config.yaml"
        raise UserError(f"--run-dir {run} {what}")
    out = Path(args.out)
    if out.exists() or out.is_symlink():
        raise UserError(f"--out {out} already exists; export never overwrites: name a new folder")
    check_output_folder("--out", out)
    if not re.fullmatch(r"[0-9a-f]{7,40}", args.commit):
        raise UserError(f"--commit must be a git commit (7 to 40 hex digits), got {args.commit!r}")
    for flag, text in (("--device", args.device), ("--trained", args.trained)):
        if not text.strip() or "\n" in text:
            raise UserError(f"{flag} must be one line of text, got {text!r}")
    if args.step is not None and args.step < 0:
        raise UserError(f"--step must be >= 0, got {args.step}")


def training_seconds(metrics: list[dict], step: int) -> float | None:
    """The seconds of the training chunks logged up to update ``step`` (compiles apart), or
    None when the log has no chunk times."""
    seconds = [m.get("chunk_seconds") for m in metrics if m.get("update", step + 1) <= step]
    if not seconds or any(s is None for s in seconds):
        return None
    return float(sum(seconds))


def duration_line(updates: int, env_steps: int, seconds: float | None) -> str:
    """The README's "for" line: ``74,884 updates, 2,412,800 env steps, 60 min of training``."""
    text = f"{updates:,} updates, {env_steps:,} env steps"
    if seconds is None:
        return text + " (the run's metrics.jsonl gives no training time)"
    took = f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"
    return text + f", {took} of training (compiles apart)"


def export(args: argparse.Namespace) -> int:
    """Writes the policy folder the flags ask for. Returns the exit code."""
    # JAX and the trainer load only once the flags are checked, for a fast --help
    import jax

    from mjxwalk import checkpoint, metrics_log, policy_folder, rundir
    from mjxwalk import config as config_lib

    run = rundir.RunDir(Path(args.run_dir))
    cfg = config_lib.from_dict(rundir.saved_config(run))
    ckpts = checkpoint.Checkpoints(run.checkpoints_dir, read_only=True)
    with ckpts:
        step = args.step if args.step is not None else ckpts.latest_step()
        if step is None:
            raise UserError(f"no checkpoints in {run.checkpoints_dir}")
        policy = checkpoint.read_policy(ckpts, step)
    updates = int(policy["updates"])
    high, low = (int(word) for word in jax.device_get(policy["env_steps"]))
    env_steps = (high << 32) | low
    metrics = metrics_log.read_jsonl(run.metrics_path) if run.metrics_path.is_file() else []

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.export-{os.getpid()}")
    try:
        partial.mkdir()
        rundir.write_config(rundir.RunDir(partial), config_lib.to_dict(cfg))
        with checkpoint.Checkpoints(partial / "checkpoints", keep=1) as written:
            checkpoint.save_policy(written, step, policy)
        lines = {
            "trained": args.trained,
            "on": args.device,
            "for": duration_line(updates, env_steps, training_seconds(metrics, step)),
            "commit": args.commit,
        }
        readme = policy_folder.readme_text(out.name, lines)
        (partial / policy_folder.README).write_text(readme, encoding="utf-8")
        if out.exists():
            raise UserError(f"--out {out} appeared during the export; it is left as it was")
        partial.rename(out)
    finally:
        if partial.exists():
            shutil.rmtree(partial)
    size = policy_folder.folder_bytes(out / "checkpoints")
    print(
        f"{PROG}: checkpoint {step} of {run.root} ({updates:,} updates) to {out}:"
        f" {size / 2**20:.2f} MB of parameters"
    )
    print(
        "next, its evaluation: python -m mjxwalk.evaluate --run-dir"
        f" {out} --json {out / policy_folder.EVALUATION} (with the trials you report)"
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    check_args(args)
    return export(args)


if __name__ == "__main__":
    run_main(main, PROG)
