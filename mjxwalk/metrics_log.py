"""What a run reports while it trains: JSON-lines logs, TensorBoard scalars, a progress display and
a graceful stop on SIGTERM or Ctrl-C.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
from rich import progress as rp
from rich.console import Console
from rich.text import Text

from mjxwalk.errors import UserError

# ---------------------------------------------------------------------------------------------
# JSON lines


def to_jsonable(value: Any) -> Any:
    """Plain JSON data for a logged value: numpy and JAX scalars and arrays become Python numbers
    and (nested) lists, and NaN or infinity becomes None, since JSON has no such numbers.

    Args:
        value: A number, string, None, array, or a dict, list or tuple of these.

    Returns:
        The value built from dicts (with string keys), lists, numbers, strings and None only.

    Raises:
        TypeError: For anything else (e.g. a complex number), so that a bad record fails on its
            first write rather than hours into a run.
    """
    if value is None or isinstance(value, bool | str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic | np.ndarray) or hasattr(value, "__array__"):
        # ``tolist`` turns every numeric dtype, bfloat16 included, into Python numbers; the
        # recursion then catches the non-finite floats.
        return to_jsonable(np.asarray(value).tolist())
    raise TypeError(f"cannot log a {type(value).__name__} as JSON: {value!r}")


class JsonlWriter:
    """Appends records to a JSON-lines file, one object a line, flushed as each is written.

    Appending (rather than truncating) lets a resumed run continue its logs. Each line is flushed
    so a reader (or a crash) sees whole lines; a line a killed process left half-written is ended
    before the next record, so only that line is lost.

    Args:
        path: The file; it and its folder are created when missing.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        needs_newline = False
        if self.path.is_file() and self.path.stat().st_size > 0:
            with self.path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                needs_newline = f.read(1) != b"\n"
        self._file: IO[str] = self.path.open("a", encoding="utf-8")
        if needs_newline:
            self._file.write("\n")

    def write(self, record: Mapping[str, Any]) -> None:
        """Appends one record (see ``to_jsonable`` for the values it takes)."""
        # allow_nan=False: a NaN that got past to_jsonable must fail loudly, never reach the file.
        line = json.dumps(to_jsonable(record), allow_nan=False)
        self._file.write(line + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> JsonlWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def read_jsonl(path: str | Path) -> list[dict]:
    """Reads a JSON-lines file written by ``JsonlWriter``.

    Lines that are not a JSON object (a half-written line from a killed run) are skipped, with a
    warning that counts them.

    Args:
        path: The file.

    Returns:
        The records, in file order.

    Raises:
        UserError: The file does not exist.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path} not found")
    records, bad = [], []
    with path.open(encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                record = None
            if isinstance(record, dict):
                records.append(record)
            else:
                bad.append(number)
    if bad:
        warnings.warn(
            f"{path}: skipped {len(bad)} line(s) that are not JSON objects (first: line {bad[0]})",
            stacklevel=2,
        )
    return records


# ---------------------------------------------------------------------------------------------
# TensorBoard

_LOSS_PREFIXES = ("loss", "td_", "q_")
_tensorboard_noted = False


def tag_for(key: str) -> str:
    """The TensorBoard tag for a metric key, grouped as CleanRL does.

    Keys that already have a group (``reward/upright``) are kept; losses and Q-value statistics
    (``loss``, ``loss_*``, ``*_loss``, ``td_*``, ``q_*``) go under ``losses/``; the rest under
    ``charts/``.
    """
    if "/" in key:
        return key
    if key.startswith(_LOSS_PREFIXES) or key.endswith("_loss"):
        return f"losses/{key}"
    return f"charts/{key}"


def scalar_items(metrics: Mapping[str, Any], prefix: str = "") -> Iterable[tuple[str, float]]:
    """The finite scalar values in a (nested) metrics mapping, as ``(dotted/key, value)`` pairs.

    Nested mappings join their keys with ``/``; strings, None, arrays of more than one element and
    non-finite numbers are left out (TensorBoard warns on every NaN it is given).
    """
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from scalar_items(value, f"{name}/")
            continue
        if value is None or isinstance(value, str):
            continue
        array = np.asarray(value)
        numeric = array.dtype.kind in "biuf" or array.dtype.name == "bfloat16"
        if array.size != 1 or not numeric:
            continue
        number = float(array.reshape(()))
        if math.isfinite(number):
            yield name, number


class TensorBoardWriter:
    """Scalars for TensorBoard through ``tensorboardX``; a no-op when it is not installed.

    Without ``tensorboardX`` a one-time note on stderr says how to get it, and every method does
    nothing, so training never depends on it.

    The events are written in the calling thread (tensorboardX's ``EventsWriter``), not through
    ``SummaryWriter``'s queue and worker thread, whose ``flush`` does not wait for the queue: here
    ``flush`` returns with every event so far on disk, which the host loop relies on before each
    checkpoint (a resumed run's logs hold exactly the updates up to its checkpoint). Each
    ``scalars`` call is one event holding all its values.

    Args:
        directory: The folder for the event files (created when missing). A resumed run adds a new
            event file there, which TensorBoard reads together with the old ones.
        flush_secs: The longest time written events wait in memory before they reach the disk.
        clock: The time source in seconds, for ``flush_secs`` (for tests).
    """

    def __init__(
        self,
        directory: str | Path,
        *,
        flush_secs: float = 30.0,
        clock: Callable[[], float] = time.monotonic,
    ):
        global _tensorboard_noted
        self.directory = Path(directory)
        self._flush_secs = flush_secs
        self._clock = clock
        try:  # optional: without it the run goes on, and says so once
            import tensorboardX  # noqa: F401  (the package first: it decides, not a submodule)
            from tensorboardX.event_file_writer import EventsWriter
            from tensorboardX.proto import event_pb2, summary_pb2
        except ImportError:
            self._writer = None
            if not _tensorboard_noted:
                _tensorboard_noted = True
                print(
                    "note: tensorboardX is not installed, so no TensorBoard logs are written "
                    "(pip install tensorboardX)",
                    file=sys.stderr,
                )
            return
        self._event_pb2, self._summary_pb2 = event_pb2, summary_pb2
        self.directory.mkdir(parents=True, exist_ok=True)
        # "events" is the prefix SummaryWriter uses: events.out.tfevents.<time>.<host>
        self._writer = EventsWriter(str(self.directory / "events"))
        self._writer.flush()  # the file-version record: TensorBoard sees the run at once
        self._flushed = self._clock()

    @property
    def enabled(self) -> bool:
        """Whether events are actually written."""
        return self._writer is not None

    def scalars(self, metrics: Mapping[str, Any], step: int) -> None:
        """Writes every finite scalar in ``metrics`` at ``step``, tagged by ``tag_for``."""
        if self._writer is None:
            return
        summary = self._summary_pb2.Summary(
            value=[
                self._summary_pb2.Summary.Value(tag=tag_for(key), simple_value=value)
                for key, value in scalar_items(metrics)
            ]
        )
        event = self._event_pb2.Event(wall_time=time.time(), step=int(step), summary=summary)
        self._writer.write_event(event)
        if self._clock() - self._flushed >= self._flush_secs:
            self.flush()

    def flush(self) -> None:
        """Puts every event written so far on disk."""
        if self._writer is not None:
            self._writer.flush()
            self._flushed = self._clock()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.flush()
            self._writer.close()
            self._writer = None

    def __enter__(self) -> TensorBoardWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# Progress display

_FIELDS = (
    # (field, label in plain lines)
    ("updates", "update"),
    ("env_steps", "env steps"),
    ("episodes", "episodes"),
    ("ups", "updates/s"),
    ("sps", "env steps/s"),
    ("reward", "mean episode reward"),
    ("before_fall", "actions before fall"),
    ("eta", "ETA"),
)


def _number(value: Any) -> float | None:
    """A metric as a finite float, or None when it is missing or not a finite number."""
    if value is None:
        return None
    try:
        number = float(np.asarray(value).reshape(()))
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _si(value: float | None) -> str:
    """A count in 3 significant digits with k/M/G, e.g. 1234567 -> 1.23M."""
    if value is None:
        return "-"
    for threshold, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(value) >= threshold:
            return f"{value / threshold:.3g}{suffix}"
    return f"{value:.3g}" if value != int(value) else str(int(value))


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    seconds = round(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Progress:
    """Training progress: a rich progress bar on a terminal, plain printed lines otherwise.

    ``update`` reads these keys of its metrics (any may be missing, shown as ``-``): ``update``
    (updates done so far), ``env_steps``, ``episodes``, ``episode_reward`` (mean reward of recently
    finished episodes) and ``actions_before_fall`` (mean over them). Rates and the ETA are measured
    from the first ``update`` call, so a compile before it (or inside the first update) does not
    drag them down, and a resumed run's earlier updates are not counted as this process's.

    When the output is not a terminal (a log file, a subprocess pipe) a plain line is printed at
    most every ``plain_every_s`` seconds, and always for the first and the last update.

    Args:
        total_updates: The number of updates the run ends at.
        stream: Where to write; stdout when None.
        plain: Force plain lines (True) or the rich display (False); None decides by whether
            ``stream`` is a terminal.
        plain_every_s: The least time between two plain lines.
        clock: The time source in seconds (for tests).
    """

    def __init__(
        self,
        total_updates: int,
        *,
        stream: IO[str] | None = None,
        plain: bool | None = None,
        plain_every_s: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.total_updates = int(total_updates)
        self._stream = stream if stream is not None else sys.stdout
        self._clock = clock
        self._plain_every_s = plain_every_s
        self._console = Console(file=self._stream)
        self.plain = (not self._console.is_terminal) if plain is None else plain
        self._compile_reported = False
        self._start: tuple[float, float, float | None] | None = None  # time, update, env steps
        self._last_printed = -math.inf
        self._pending: str | None = None  # a plain line not yet printed
        self._rich = None
        self._task = None
        if not self.plain:
            self._start_rich()

    def _start_rich(self) -> None:
        class TwoLines(rp.Progress):
            """The bar, rates and ETA on one line and the run's counts under it, so each line
            fits an 80-column terminal instead of being cut short."""

            def get_renderables(self):
                yield self.make_tasks_table(self.tasks)
                for task in self.tasks:
                    yield Text(task.fields["counts"])

        self._rich = TwoLines(
            rp.TextColumn("updates"),
            rp.BarColumn(bar_width=24),
            rp.TextColumn("{task.fields[updates]}"),
            rp.TextColumn("| {task.fields[ups]} updates/s | ETA {task.fields[eta]}"),
            console=self._console,
        )
        fields = self._rich_fields({name: "-" for name, _ in _FIELDS})
        self._task = self._rich.add_task("train", total=self.total_updates, **fields)
        self._rich.start()

    @staticmethod
    def _rich_fields(shown: dict[str, str]) -> dict[str, str]:
        counts = (
            f"env steps {shown['env_steps']} ({shown['sps']}/s) | episodes {shown['episodes']} | "
            f"reward {shown['reward']} | actions before fall {shown['before_fall']}"
        )
        return {**shown, "counts": counts}

    def compile_done(self, seconds: float) -> None:
        """Reports the compile time, once; it is kept out of the rates."""
        if self._compile_reported:
            return
        self._compile_reported = True
        message = f"compiled in {seconds:.1f} s"
        if self._rich is not None:
            self._rich.console.print(message)
        else:
            print(message, file=self._stream, flush=True)

    def _fields(self, metrics: Mapping[str, Any]) -> dict[str, str]:
        """The text of each field for ``metrics``; the first call sets where rates start."""
        now = self._clock()
        update = _number(metrics.get("update"))
        env_steps = _number(metrics.get("env_steps"))
        if self._start is None and update is not None:
            self._start = (now, update, env_steps)
        ups = sps = eta = None
        if self._start is not None and update is not None:
            t0, update0, steps0 = self._start
            elapsed = now - t0
            if elapsed > 0 and update > update0:
                ups = (update - update0) / elapsed
                eta = max(self.total_updates - update, 0) / ups
                if env_steps is not None and steps0 is not None:
                    sps = (env_steps - steps0) / elapsed
        return {
            "updates": "-" if update is None else f"{int(update)}/{self.total_updates}",
            "env_steps": _si(env_steps),
            "episodes": _si(_number(metrics.get("episodes"))),
            "ups": _si(ups),
            "sps": _si(sps),
            "reward": _si(_number(metrics.get("episode_reward"))),
            "before_fall": _si(_number(metrics.get("actions_before_fall"))),
            "eta": _duration(eta),
        }

    def update(self, metrics: Mapping[str, Any]) -> None:
        """Shows the latest metrics (see the class docstring for the keys read)."""
        shown = self._fields(metrics)
        update = _number(metrics.get("update"))
        if self._rich is not None:
            completed = 0 if update is None else update
            self._rich.update(self._task, completed=completed, **self._rich_fields(shown))
            return
        line = " | ".join(f"{label} {shown[name]}" for name, label in _FIELDS)
        now = self._clock()
        first = self._last_printed == -math.inf
        last = update is not None and update >= self.total_updates
        if first or last or now - self._last_printed >= self._plain_every_s:
            print(line, file=self._stream, flush=True)
            self._last_printed, self._pending = now, None
        else:
            self._pending = line

    def close(self) -> None:
        """Prints the last state if it was held back, and ends the rich display."""
        if self._rich is not None:
            self._rich.stop()
            self._rich = None
        elif self._pending is not None:
            print(self._pending, file=self._stream, flush=True)
            self._pending = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# Stopping


class StopSignal:
    """Turns SIGTERM and the first Ctrl-C into a request to stop, which the trainer polls.

    The first signal only sets ``requested`` (and writes a note to stderr), so the trainer can
    finish its update and save a checkpoint; a second Ctrl-C raises ``KeyboardInterrupt`` for a
    user who does not want to wait. Repeated SIGTERMs change nothing. The handlers that were there
    before are put back on exit. Signals can only be caught in the main thread; elsewhere this
    installs nothing and ``requested`` stays False.

    Args:
        signals: The signals to catch.
        note: Write a line to stderr when a stop is requested.
    """

    def __init__(
        self, signals: Iterable[int] = (signal.SIGTERM, signal.SIGINT), *, note: bool = True
    ):
        self._signals = tuple(signals)
        self._note = note
        self._previous: dict[int, Any] = {}
        self.signal: int | None = None  # the first signal received

    @property
    def requested(self) -> bool:
        """Whether a stop was asked for."""
        return self.signal is not None

    def _handle(self, signum: int, frame) -> None:
        if self.signal is not None:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return
        self.signal = signum
        if self._note:
            self._write_note(signum)

    def _write_note(self, signum: int) -> None:
        name = signal.Signals(signum).name
        # the host loop checks the flag between jitted chunks, so the chunk running now ends
        message = (
            f"\n{name}: stopping after the current chunk of updates, with a checkpoint"
            " (Ctrl-C again to quit now)\n"
        )
        # os.write on fd 2 rather than print: a handler can run in the middle of another
        # print, and re-entering a buffered stream raises.
        with contextlib.suppress(OSError):
            os.write(2, message.encode())

    def install(self) -> StopSignal:
        """Installs the handlers (done by ``with``)."""
        if threading.current_thread() is threading.main_thread():
            for signum in self._signals:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def restore(self) -> None:
        """Puts the previous handlers back (done at the end of ``with``)."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def __enter__(self) -> StopSignal:
        return self.install()

    def __exit__(self, *exc_info) -> None:
        self.restore()
