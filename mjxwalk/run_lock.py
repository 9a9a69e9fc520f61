"""The lock that keeps a second trainer out of a run folder while one writes to it.

A trainer holds an exclusive ``flock`` on ``<run folder>/train.lock`` from before it writes
anything there until it exits (the kernel drops the lock when the process ends, also after
kill -9, so a lock file left behind never blocks a later run). A second trainer on the folder, a
new run started into it at the same moment, or ``--resume`` of a run that is still training, is
refused at once with a ``UserError`` naming the holder's process id. The file itself holds only
that id, as text.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from pathlib import Path

from mjxwalk.errors import UserError

LOCK_NAME = "train.lock"
#: How often taking the lock is retried when the file it locked was removed meanwhile (by a
#: trainer that stopped before training and removed its new folder, ``rundir.Claim.undo``).
_RETRIES = 5


class RunLock:
    """An exclusive lock on a run folder, held until ``release`` or the process's end.

    Args:
        root: The run folder; it must exist.

    Raises:
        UserError: Another process holds the lock.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.path = self.root / LOCK_NAME
        self.created = False  # whether this lock made the file (so removing it undoes it)
        # the folder's times, put back when the lock file this makes is removed again
        before = os.stat(self.root)
        self._folder_times = (before.st_atime_ns, before.st_mtime_ns)
        for _ in range(_RETRIES):
            fd, created = _open(self.path)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                holder = _holder(fd)
                os.close(fd)
                if err.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                raise _in_use(self.root, holder) from None
            if _same_file(fd, self.path):
                break
            os.close(fd)  # it locked a file that was removed meanwhile: lock the new one
        else:
            raise UserError(f"cannot lock {self.path}: it keeps being replaced")
        self.created = created
        self._fd: int | None = fd
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Drops the lock (closing the file); the file stays."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def remove(self) -> None:
        """Removes the lock file, then drops the lock: for a run that stopped before it
        trained. When this lock made the file, the folder's times are put back too, so that a
        folder it was taken on is left as it was found."""
        if self._fd is not None:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
            if self.created:
                with contextlib.suppress(OSError):
                    os.utime(self.root, ns=self._folder_times)
        self.release()


def held_by_another(root: str | Path) -> str | None:
    """Whether another process holds the lock of ``root``: `` (pid N)`` (or an empty string
    when the file names none), None when nobody does. Looks without creating anything."""
    path = Path(root) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return _holder(fd)
    finally:
        os.close(fd)
    return None


def check_free(root: str | Path) -> None:
    """Refuses a run folder that another trainer holds, without creating anything.

    Raises:
        UserError: The folder is in use, naming the holder.
    """
    holder = held_by_another(root)
    if holder is not None:
        raise _in_use(Path(root), holder)


def _in_use(root: Path, holder: str) -> UserError:
    return UserError(
        f"run folder {root} is in use by another trainer{holder}; wait for it to end, or stop"
        " it (Ctrl-C or SIGTERM), then try again"
    )


def _open(path: Path) -> tuple[int, bool]:
    """The lock file opened for writing, and whether this call created it."""
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644), True
    except FileExistsError:
        return os.open(path, os.O_RDWR), False


def _same_file(fd: int, path: Path) -> bool:
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (mine.st_dev, mine.st_ino) == (st.st_dev, st.st_ino)


def _holder(fd: int) -> str:
    """`` (pid N)`` as the holder wrote it in the file, or an empty string."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return ""
    return f" (pid {text})" if text.isdigit() else ""
