"""The two kinds of error a user can fix, each described in one line.

The CLIs (``mjxwalk.cli.run_main``) print either as ``prog: error: message`` and exit 2, without
a traceback. Library modules raise them; this module imports nothing, so any module may.
"""

from __future__ import annotations


class UserError(Exception):
    """Something the user can fix (a path, a flag, a config value), described in one line."""


class ConfigError(ValueError):
    """A configuration problem, described in one line."""
