"""SIGTERM and Ctrl-C over the whole life of ``mjxwalk.train``: before training and during it.

During training a stop request ends the run after the current chunk with a checkpoint, exit 0,
and a second Ctrl-C quits at once (``metrics_log.StopSignal``, which ``RunStop`` extends).

Before the first chunk (building the env, recording demonstrations, compiling the chunk: minutes
on a CPU) there is nothing to checkpoint, so the first SIGTERM or Ctrl-C stops the process at
once, exit 0, with one line on stderr: a new run's folder is removed (it holds only what this
process wrote: ``rundir.Claim.undo``), a resumed run's folder is left for ``--resume``. Python
runs signal handlers only between bytecodes, so one that arrives while XLA compiles (a C++ call
of a minute or more) would wait for the compile; a watcher thread, woken through
``signal.set_wakeup_fd``, acts at once instead. Writes of the start-up to the run folder happen
inside ``writing()``, which the watcher waits for, so a stop never cuts one in half.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator

from mjxwalk.metrics_log import StopSignal

STARTUP, TRAINING = "startup", "training"


class RunStop(StopSignal):
    """``StopSignal`` that, until ``begin_training``, stops the process at once (exit 0).

    Args:
        prog: The command's name, for the stop line (``mjxwalk.train``).
    """

    def __init__(self, prog: str):
        super().__init__()
        self._prog = prog
        self._phase = STARTUP
        self._lock = threading.RLock()  # held by start-up writes, and by the stop itself
        self._undo: Callable[[], str] | None = None
        self._pipe: tuple[int, int] | None = None
        self._old_wakeup_fd: int | None = None
        self._watcher: threading.Thread | None = None

    @property
    def training_began(self) -> bool:
        return self._phase == TRAINING

    def on_stop(self, undo: Callable[[], str]) -> None:
        """``undo()`` runs when the process stops before training, under the lock; it returns
        the end of the stop line (what it did to the run folder)."""
        self._undo = undo

    @contextlib.contextmanager
    def writing(self) -> Iterator[None]:
        """A start-up write to the run folder: a stop waits for it to end."""
        with self._lock:
            yield

    @contextlib.contextmanager
    def training(self) -> Iterator[RunStop]:
        """The training loop: from here on a stop request ends the run after a chunk, with a
        checkpoint (the handlers stay installed until the command ends)."""
        self.begin_training()
        yield self

    def begin_training(self) -> None:
        """From here on a stop request ends the run after a chunk, with a checkpoint."""
        with self._lock:
            if self._phase == TRAINING:
                return
            self._phase = TRAINING
            if self.signal is not None and self._note:
                # a signal whose handler ran just before the switch: the loop takes it up
                self._write_note(self.signal)

    def _handle(self, signum: int, frame) -> None:
        if self._phase == TRAINING:
            super()._handle(signum, frame)
        elif self.signal is None:
            self.signal = signum  # the watcher stops the process; nothing to raise here

    def _stop_now(self, signum: int) -> None:
        """Ends the process before training: undo, one line on stderr, exit 0."""
        with self._lock:
            if self._phase != STARTUP:
                return
            try:
                done = self._undo() if self._undo is not None else "no run folder was made"
            except OSError as err:
                done = f"the run folder could not be tidied ({err.strerror or err})"
            name = signal.Signals(signum).name
            line = f"{self._prog}: {name} before the first chunk of updates: stopped; {done}\n"
            with contextlib.suppress(Exception):
                sys.stdout.flush()
            with contextlib.suppress(OSError):
                os.write(2, line.encode())
            # not sys.exit: the main thread may be inside a compile, which cannot be unwound
            os._exit(0)

    def _watch(self, read_fd: int) -> None:
        while True:
            try:
                data = os.read(read_fd, 64)
            except OSError:
                return
            if not data:
                return  # the pipe was closed: restore()
            for signum in data:
                if signum in self._signals and self._phase == STARTUP:
                    self._stop_now(signum)

    def install(self) -> RunStop:
        super().install()
        if threading.current_thread() is not threading.main_thread():
            return self
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        self._pipe = (read_fd, write_fd)
        self._old_wakeup_fd = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        self._watcher = threading.Thread(
            target=self._watch, args=(read_fd,), name="mjxwalk-stop", daemon=True
        )
        self._watcher.start()
        return self

    def restore(self) -> None:
        super().restore()
        if self._pipe is None:
            return
        signal.set_wakeup_fd(self._old_wakeup_fd if self._old_wakeup_fd is not None else -1)
        read_fd, write_fd = self._pipe
        os.close(write_fd)  # the watcher reads end-of-file and returns
        if self._watcher is not None:
            self._watcher.join(timeout=5)
        os.close(read_fd)
        self._pipe = self._watcher = None

    def __enter__(self) -> RunStop:
        return self.install()


class LoopStop(StopSignal):
    """The stop requests of the training loop alone, for a host loop run without a ``RunStop``
    (its start-up is not guarded): the handlers are installed for the loop only."""

    def writing(self) -> contextlib.AbstractContextManager:
        return contextlib.nullcontext()

    def begin_training(self) -> None:
        return None

    @contextlib.contextmanager
    def training(self) -> Iterator[LoopStop]:
        with self:
            yield self
