"""Orbax's noise around a checkpoint read, kept off the user's terminal.

``quiet_reads()`` wraps a read: orbax's absl warnings are dropped inside it, and the reports of
tensorstore reads that a failed restore abandoned (asyncio's "... exception was never
retrieved" records, unawaited coroutines, "Event loop is closed") are dropped then and after.
Anything else still reaches the user.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import re
import sys
import warnings
from typing import Any


@contextlib.contextmanager
def quiet_absl():
    """Keeps absl's (orbax's) Python-logging records off stderr inside the block."""
    logger = logging.getLogger("absl")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


class quiet_reads(contextlib.AbstractContextManager):  # noqa: N801 - used as a function
    """Keeps a checkpoint read's noise off stderr: the user gets one line, or none.

    Orbax logs warnings and errors through absl (e.g. for a step folder without its metadata
    file); those are dropped inside the block. When one array fails to read, orbax stops
    waiting and closes its event loop while tensorstore is still reading the others; each of
    those reads then reports later, as an asyncio "<class> exception was never retrieved" log
    record (a task, a bare future or a ``gather``'s), an unawaited-coroutine warning, or
    ``RuntimeError('Event loop is closed')`` through ``sys.unraisablehook``, some of them even
    before orbax re-raises. So the filters for those are installed before the read, and after a
    failure (``failed``) the abandoned reads are garbage-collected inside the block, where their
    reports are dropped; the asyncio filter and the unraisable hook stay installed after it,
    since a straggler may be freed later.
    """

    def __init__(self):
        self._failed = False
        self._absl = quiet_absl()
        self._warnings = warnings.catch_warnings()

    def failed(self) -> None:
        """Marks the read as failed: the block's end collects what it abandoned."""
        self._failed = True

    def __enter__(self) -> quiet_reads:
        _silence_abandoned_reads()
        self._absl.__enter__()
        self._warnings.__enter__()
        warnings.filterwarnings("ignore", message="coroutine .* was never awaited")
        return self

    def __exit__(self, *exc_info) -> None:
        try:
            if self._failed:
                gc.collect()
        finally:
            self._warnings.__exit__(*exc_info)
            self._absl.__exit__(*exc_info)


class AbandonedReadFilter(logging.Filter):
    """Drops asyncio's "<class> exception was never retrieved" records (a read abandoned as a
    task, a bare future or a ``gather``'s ``_GatheringFuture``: asyncio names the future's
    class) for tensorstore reads that a failed restore abandoned (their errors carry a
    ``tensorstore_spec``); passes all else."""

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        message = str(record.msg)
        abandoned = _ABANDONED.match(message) is not None
        where = f"{error} {message}" if error is not None else message
        return not (abandoned and "tensorstore_spec" in where)


_ABANDONED = re.compile(r"\w+ exception was never retrieved")


def _silence_abandoned_reads() -> None:
    """Installs, once, the asyncio log filter and the unraisable hook of ``quiet_reads``.

    The hook drops only ``RuntimeError('Event loop is closed')``; anything else still reaches
    the previous hook.
    """
    asyncio_logger = logging.getLogger("asyncio")
    if not any(isinstance(f, AbandonedReadFilter) for f in asyncio_logger.filters):
        asyncio_logger.addFilter(AbandonedReadFilter())
    previous = sys.unraisablehook
    if getattr(previous, "_mjxwalk_silences_abandoned_reads", False):
        return

    def hook(unraisable: Any) -> None:
        error = unraisable.exc_value
        if isinstance(error, RuntimeError) and str(error) == "Event loop is closed":
            return
        previous(unraisable)

    hook._mjxwalk_silences_abandoned_reads = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook
