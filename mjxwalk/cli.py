"""Shared command-line plumbing: one-line errors and exit codes instead of tracebacks."""

from __future__ import annotations

import sys
from collections.abc import Callable

from mjxwalk.errors import ConfigError, UserError

__all__ = ["EXIT_USAGE", "UserError", "add_override_flag", "run_main"]

EXIT_USAGE = 2


def add_override_flag(parser, help_text: str = "override one config value (repeatable)") -> None:
    """The ``--set KEY=VALUE`` flag every mjxwalk command shares (``args.overrides``)."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=help_text,
    )


def run_main(main: Callable[[], int], prog: str) -> None:
    """Runs ``main`` and turns user errors and Ctrl-C into a message and a non-zero exit."""
    try:
        code = main()
    except (UserError, ConfigError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        code = EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        code = 130
    sys.exit(code)
