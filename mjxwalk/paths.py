"""What is at a path a user gave, told in one line when it cannot be used.

``pathlib``'s ``exists`` and ``is_dir`` answer False for a path through a symbolic link loop (and
a dangling link), so a check built on them lets such a path through and the later ``mkdir`` or
``open`` fails with a traceback. ``probe`` looks at a path with ``os.stat`` and turns what can go
wrong into a ``UserError`` naming the part of the path at fault; ``check_output_file`` and
``check_output_folder`` refuse, before any work, an output the commands could not write after
it. This module imports nothing heavy, so the CLIs check their flags before JAX loads.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from mjxwalk.errors import UserError

#: What a path is, for the messages: the file types ``os.stat`` reports.
_KINDS = (
    (stat.S_ISREG, "a file"),
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a named pipe"),
    (stat.S_ISSOCK, "a socket"),
)


def kind(st: os.stat_result) -> str:
    """``a file``, ``a folder``, ``a character device``, ... for a ``stat`` result."""
    for test, name in _KINDS:
        if test(st.st_mode):
            return name
    return "not a file or folder"


def _fault(path: Path, err: OSError) -> str:
    """What is wrong with ``path`` that ``err`` (from ``os.stat``) reports, naming the part of
    the path at fault where it can be found."""
    if err.errno == errno.ELOOP:
        for part in (*reversed(path.parents), path):
            try:
                os.stat(part)
            except OSError as inner:
                if inner.errno == errno.ELOOP:
                    return f"{part} is a symbolic link loop"
        return "it goes through a symbolic link loop"
    if err.errno == errno.EACCES:
        return "permission denied on a folder of it"
    if err.errno == errno.ENAMETOOLONG:
        return "the name is too long"
    return err.strerror or type(err).__name__


def probe(path: str | Path, context: str) -> os.stat_result | None:
    """``os.stat(path)``, or None when nothing is there.

    Args:
        path: A path as the user gave it, or a folder above it.
        context: The start of the message, naming what the user gave: ``config x.yaml``,
            ``cannot write to the folder runs/a``.

    Raises:
        UserError: ``context: <what is wrong>``: the path goes through a symbolic link loop, is
            a dangling symbolic link, cannot be searched, or its name is too long.
    """
    path = Path(path)
    try:
        return os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        pass
    except OSError as err:
        raise UserError(f"{context}: {_fault(path, err)}") from None
    if os.path.islink(path):
        raise UserError(
            f"{context}: {path} is a symbolic link to {os.readlink(path)}, which does not exist"
        )
    return None


def nearest_existing(path: str | Path, context: str) -> tuple[Path, os.stat_result]:
    """The nearest path at or above ``path`` that exists, and its ``stat``.

    Raises:
        UserError: A part of the path cannot be looked at or is a dangling symbolic link
            (``probe``): a folder could not be made there.
    """
    current = Path(path)
    while True:
        st = probe(current, context)
        if st is not None or current == current.parent:
            return current, st if st is not None else os.stat(current)
        current = current.parent


def check_output_file(flag: str, path: Path) -> None:
    """Refuses, before the evaluation, an output file that could not be written after it (its
    missing folders are made then).

    Raises:
        UserError: ``path`` is a folder, is under a file, goes through a symbolic link loop, or
            cannot be written.
    """
    existing, st = nearest_existing(path.absolute(), f"{flag} {path}")
    if existing == path.absolute():
        # a device (/dev/null, /dev/stdout) is written as it is: only a folder is refused
        if stat.S_ISDIR(st.st_mode):
            raise UserError(f"{flag} {path} is a folder; give a file name")
    elif not stat.S_ISDIR(st.st_mode):
        raise UserError(f"{flag} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK):
        raise UserError(f"{flag} {path}: cannot write to {existing}")


def check_output_folder(flag: str, path: Path) -> None:
    """Refuses, before the evaluation, an output folder that could not be made or written.

    Raises:
        UserError: ``path`` is a file, is under a file, goes through a symbolic link loop, or
            is read-only.
    """
    existing, st = nearest_existing(path.absolute(), f"{flag} {path}")
    if not stat.S_ISDIR(st.st_mode):
        if existing == path.absolute():
            raise UserError(f"{flag} {path} is a file; give a folder (made when missing)")
        raise UserError(f"{flag} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write to {existing}")
