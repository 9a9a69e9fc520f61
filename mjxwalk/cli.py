"""Shared command-line plumbing: the flags the commands share, one-line errors and exit codes."""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from collections.abc import Callable

from mjxwalk.errors import ConfigError, UserError
from mjxwalk.seeds import SEED_LIMIT, SEED_RANGE

__all__ = [
    "EXIT_USAGE",
    "ArgumentParser",
    "UserError",
    "add_distributed_flags",
    "add_override_flag",
    "plain",
    "run_main",
    "seed",
]

EXIT_USAGE = 2
#: Environment variables read when the flags are not given (JAX also reads
#: JAX_COORDINATOR_ADDRESS itself).
ENV_COORDINATOR = "MJXWALK_COORDINATOR"
ENV_NUM_PROCESSES = "MJXWALK_NUM_PROCESSES"
ENV_PROCESS_ID = "MJXWALK_PROCESS_ID"


def plain(text: str) -> str:
    """``text`` without reST's inline code and reference quotes, for ``--help``: the docstrings
    the descriptions come from are written for Sphinx, not for a terminal."""
    return re.sub(r"`{1,2}([^`]+)`{1,2}", r"\1", text)


class ArgumentParser(argparse.ArgumentParser):
    """argparse for every mjxwalk command: a bad flag is a ``UserError``, so ``run_main`` prints
    it as one ``prog: error: ...`` line and exits 2, like every other mistake (argparse itself
    prints its whole usage block first), and the description is plain text."""

    def __init__(self, *args, description: str | None = None, **kwargs):
        super().__init__(*args, description=plain(description) if description else None, **kwargs)

    def error(self, message: str):
        raise UserError(f"{message} (see --help)")


def seed(text: str) -> int:
    """The argparse type of every seed flag: an integer in [0, 2**32), as ``config.seed`` (the
    32-bit seed of ``jax.random.PRNGKey``, which would wrap -1 to 2**32 - 1 and 2**32 to 0)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be an integer in {SEED_RANGE}, got {text!r}"
        ) from None
    if not 0 <= value < SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be an integer in {SEED_RANGE}, got {value}")
    return value


def positive(unit: str):
    """The argparse type of a positive, finite number of ``unit`` (its messages name it)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be a positive number of {unit}, got {text}")
        return value

    return parse


#: The argparse type of every training budget in minutes (train and the PPO baseline).
minutes = positive("minutes")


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


def add_distributed_flags(parser) -> None:
    """The ``--coordinator``, ``--num-processes`` and ``--process-id`` flags of a multi-host run
    (``mjxwalk.parallel.initialize_distributed`` joins it)."""
    group = parser.add_argument_group("several hosts (jax.distributed.initialize)")
    group.add_argument(
        "--coordinator",
        default=os.environ.get(ENV_COORDINATOR),
        metavar="HOST:PORT",
        help=f"address of process 0's coordinator (or ${ENV_COORDINATOR})",
    )
    group.add_argument(
        "--num-processes",
        type=int,
        default=_env_int(ENV_NUM_PROCESSES),
        help=f"number of processes in the run (or ${ENV_NUM_PROCESSES})",
    )
    group.add_argument(
        "--process-id",
        type=int,
        default=_env_int(ENV_PROCESS_ID),
        help=f"this process's index, 0 to N-1; 0 writes the outputs (or ${ENV_PROCESS_ID})",
    )


def _env_int(name: str) -> int | None:
    value = os.environ.get(name)
    if not value:
        return None
    try:
        return int(value)
    except ValueError:
        raise UserError(f"${name} must be an integer, got {value!r}") from None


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
