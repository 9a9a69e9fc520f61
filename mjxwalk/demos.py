"""Record a shaping demonstration set and report how well its actions track the step generator.

    python -m mjxwalk.demos --config configs/low_level_shaping.yaml --out demos.npz

records ``shaping.demos`` step-generator walks toward their goals from the config's starts,
converts them to the config's low-level actions (``env.control_hz``, ``env.step_fraction``,
``env.command_base``), replays the actions open loop, and prints the tracking numbers (also kept
in the file). Point ``shaping.demo_file`` at the file to train with it; a shaping run without
one records its own ``demos.npz`` in its run folder. See ``mjxwalk.shaping`` for the method.
"""

from __future__ import annotations

import argparse
import json
import stat
from pathlib import Path

from mjxwalk import config as config_lib
from mjxwalk import paths
from mjxwalk.cli import ArgumentParser, add_override_flag, run_main
from mjxwalk.config.schema import SEED_RANGE
from mjxwalk.errors import UserError
from mjxwalk.train import config_path


def build_parser() -> ArgumentParser:
    """The command's flags."""
    parser = ArgumentParser(
        prog="mjxwalk.demos",
        description=__doc__.splitlines()[0],
        epilog=f"The seed (--set seed=N) is an integer in {SEED_RANGE}.",
    )
    parser.add_argument(
        "--config", required=True, help="a low-level YAML config (or a name in configs/)"
    )
    add_override_flag(parser, "override one config value, e.g. --set shaping.demos=4 (repeatable)")
    parser.add_argument("--out", required=True, help="the .npz file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    parser.add_argument("--json", help="also write the tracking numbers to this JSON file")
    return parser


def parse_args(argv=None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    cfg = config_lib.load(config_path(args.config), args.overrides)
    if cfg.phase != "low_level":
        raise UserError(f"demonstrations are low-level actions; {args.config} is {cfg.phase}")
    out = Path(args.out)
    if out.suffix != ".npz":
        raise UserError(f"--out must end in .npz, got {out}")
    st = paths.probe(out, f"--out {out}")
    if st is not None and not args.overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    folder = paths.probe(out.parent, f"--out {out}")
    if folder is None or not stat.S_ISDIR(folder.st_mode):
        raise UserError(f"the folder of --out ({out.parent}) does not exist")
    if args.json:
        # checked now, not after minutes of recording
        paths.check_output_file("--json", Path(args.json))

    # imported only now: they make device arrays, and --help and the checks need none of it
    from mjxwalk.jax_setup import enable_compilation_cache
    from mjxwalk.shaping import demo_set

    enable_compilation_cache()
    demos = demo_set.build(cfg)
    demo_set.save(out, demos)
    print(f"wrote {out}: {demos.codes.shape[0]} demonstrations of {demos.codes.shape[1]} actions")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"tracking": demos.tracking, "made_for": demos.made_for}, indent=2) + "\n"
        )
    return 0


if __name__ == "__main__":
    run_main(main, "mjxwalk.demos")
