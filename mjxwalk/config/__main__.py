"""``python -m mjxwalk.config --table``: print the config reference (``docs/config.md``)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from mjxwalk.cli import ArgumentParser, run_main

PROG = "mjxwalk.config"


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument(
        "--table",
        action="store_true",
        required=True,
        help="print every config key with its default, as Markdown (docs/config.md)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    parse_args(argv)
    from mjxwalk.config import table

    print(table.markdown(), end="")
    return 0


if __name__ == "__main__":
    run_main(main, PROG)
