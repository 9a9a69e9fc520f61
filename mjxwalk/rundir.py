"""The run folder: where one training run keeps its config, logs and checkpoints.

Layout::

    runs/<phase>-s<seed>-<YYYYmmdd-HHMMSS>/
        config.yaml      the resolved config the run was started with
        metrics.jsonl    one JSON object per logged update
        episodes.jsonl   one JSON object per finished episode
        checkpoints/     orbax checkpoints, one folder per saved step
        tb/              TensorBoard event files
        train.lock       locked while a trainer writes the folder (``mjxwalk.run_lock``)

Safety rules, so that nothing a user has is lost without being asked:

* A new run never writes into a folder that already holds something; the user has to choose
  ``--resume`` (continue it) or ``--overwrite`` (replace it).
* ``--overwrite`` moves the old folder aside to ``<folder>.old-<YYYYmmdd-HHMMSS>`` and never deletes
  it; removing that copy is left to the user.
* ``--resume`` needs the folder's ``config.yaml`` and leaves it as it is: the saved config is the
  record of how the run began. A resumed run continues with it (``resumed_config``): only the keys
  in ``RESUMABLE_CHANGES`` may change, by ``--set`` or by a ``--config`` that matches it otherwise
  (``config_mismatch``).
* A trainer holds the folder's lock (``claim``) from before its first write until it exits;
  another trainer on the folder is refused. A new run that stops before its first chunk leaves
  no folder (``Claim.undo`` removes what it wrote, and nothing else).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import os
import stat
from pathlib import Path
from typing import Any

import yaml

from mjxwalk import config as config_lib
from mjxwalk import paths, run_lock
from mjxwalk.errors import UserError
from mjxwalk.run_lock import LOCK_NAME, RunLock

_STAMP = "%Y%m%d-%H%M%S"
#: Keys that may differ between a run's saved config and the one given with --resume.
RESUMABLE_CHANGES = ("train.total_updates", "train.devices")


@dataclasses.dataclass(frozen=True)
class RunDir:
    """The paths of one run folder; only ``root`` is stored, the rest follow from it."""

    root: Path

    @property
    def config_path(self) -> Path:
        return self.root / "config.yaml"

    @property
    def metrics_path(self) -> Path:
        return self.root / "metrics.jsonl"

    @property
    def episodes_path(self) -> Path:
        return self.root / "episodes.jsonl"

    @property
    def checkpoints_dir(self) -> Path:
        return self.root / "checkpoints"

    @property
    def tb_dir(self) -> Path:
        return self.root / "tb"

    @property
    def demos_path(self) -> Path:
        """The shaping demonstrations (``mjxwalk.shaping.demo_set``), when the run shapes."""
        return self.root / "demos.npz"


def default_run_dir(
    phase: str, seed: int, now: datetime.datetime | None = None, *, base: str | Path = "runs"
) -> Path:
    """The folder a run gets when none is given: ``runs/<phase>-s<seed>-<YYYYmmdd-HHMMSS>``.

    Args:
        phase: The config's training phase.
        seed: The config's seed.
        now: The start time; the current local time when None.
        base: The folder that holds all runs.

    Returns:
        The run folder's path (not created).
    """
    now = now if now is not None else datetime.datetime.now()
    return Path(base) / f"{phase}-s{seed}-{now.strftime(_STAMP)}"


def prepare(
    path: str | Path,
    *,
    resume: bool,
    overwrite: bool,
    config_dict: dict,
    now: datetime.datetime | None = None,
) -> RunDir:
    """Checks the safety rules for a run folder and sets it up (``claim`` without the lock).

    A new run (``resume=False``) gets a fresh folder holding ``config.yaml`` (``config_dict`` as
    YAML). A resumed run gets its folder back untouched; read its config with ``saved_config``.
    Nothing on disk is changed when a ``UserError`` is raised.

    Args:
        path: The run folder.
        resume: Continue the run in ``path``, which must hold a ``config.yaml``.
        overwrite: Start afresh even if ``path`` holds something: the old folder is renamed to
            ``<path>.old-<YYYYmmdd-HHMMSS>``, never deleted.
        config_dict: The resolved config, as plain data (``config.to_dict``).
        now: The time for the moved-aside folder's name; the current local time when None.

    Returns:
        The run folder's paths.

    Raises:
        UserError: The flags conflict, or the folder does not fit them.
    """
    return claim(
        path, resume=resume, overwrite=overwrite, config_dict=config_dict, now=now, lock=False
    ).run


#: What a trainer writes to a new run folder before its first chunk of updates: what
#: ``Claim.undo`` removes (folders only when empty). Anything else found there stays.
STARTUP_FILES = ("config.yaml", "config.yaml.tmp", "demos.npz")
STARTUP_FOLDERS = ("checkpoints",)


@dataclasses.dataclass
class Claim:
    """A run folder a trainer writes to: its paths, the lock it holds on it, and what making it
    did, so that a run stopped before its first chunk can leave no new folder (``undo``)."""

    run: RunDir
    lock: RunLock | None
    resume: bool
    made: tuple[Path, ...] = ()  # the folders this claim created, innermost first
    aside: Path | None = None  # where --overwrite moved the folder that was there
    wrote: bool = False  # whether this process wrote the new run's config (a multi-host
    # run's other processes write nothing, and must remove nothing)

    def release(self) -> None:
        if self.lock is not None:
            self.lock.release()

    def undo(self) -> str:
        """Takes a new run's folder back to how it was before: removes what the trainer wrote
        before its first chunk (``STARTUP_FILES``, empty ``STARTUP_FOLDERS``), the lock file
        and the folders the claim made, and moves an overwritten folder back. A resumed run's
        folder is left as it is, but for a lock file this claim made. Never removes anything
        else.

        Returns:
            What was done, for the stop line.
        """
        root = self.run.root
        if not self.wrote and not self.resume:
            return f"{root} was written by another process"
        if self.resume:
            if self.lock is not None and self.lock.created:
                self.lock.remove()
            return f"--resume --run-dir {root} continues it"
        for name in STARTUP_FILES:
            with contextlib.suppress(FileNotFoundError):
                (root / name).unlink()
        for name in STARTUP_FOLDERS:
            with contextlib.suppress(OSError):  # missing, or not empty: then it stays
                (root / name).rmdir()
        if self.lock is not None and self.lock.created:
            self.lock.remove()
        for folder in self.made:
            try:
                folder.rmdir()
            except OSError:
                break  # not empty: someone else's files are in it
        if root.exists():
            if root not in self.made:
                return f"{root} holds nothing of this run"
            return f"{root} is left: it holds files this run did not make"
        if self.aside is not None:
            self.aside.rename(root)
            return f"removed the new run folder {root} and moved {self.aside} back to it"
        return f"removed the new run folder {root}"


def claim(
    path: str | Path,
    *,
    resume: bool,
    overwrite: bool,
    config_dict: dict,
    now: datetime.datetime | None = None,
    lock: bool = True,
) -> Claim:
    """``prepare``, holding the folder's lock (``mjxwalk.run_lock``) when ``lock`` is true.

    The lock is taken before anything is written: on the folder being resumed, on the old
    folder before ``--overwrite`` moves it aside (so a running trainer's folder is never moved),
    and on a new folder as soon as it is made, before ``config.yaml``. A folder another trainer
    holds is refused (``UserError``) with nothing changed.
    """
    root = Path(path)
    if resume and overwrite:
        raise UserError("--resume and --overwrite cannot be used together")
    check_writable(root, resume=resume, overwrite=overwrite)
    if resume:
        run = RunDir(root)
        if paths.probe(run.config_path, f"cannot resume {root}") is None:
            raise UserError(
                f"cannot resume {root}: it has no config.yaml, so it is not a run folder"
            )
        return Claim(run, RunLock(root) if lock else None, resume=True)

    st = paths.probe(root, f"run folder {root}")
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise UserError(f"run folder {root} exists and is not a folder")
    aside = None
    if st is not None and _holds_something(root):
        if not overwrite:
            raise _already_exists(root)
        old = RunLock(root) if lock else None  # refuses the folder of a running trainer
        aside = _aside_name(root, now if now is not None else datetime.datetime.now())
        root.rename(aside)
        if old is not None:
            if old.created:  # the lock file was made for the move alone
                (aside / LOCK_NAME).unlink()
            old.release()
    made = _make_folders(root)
    try:
        held = RunLock(root) if lock else None
    except UserError:
        _remove_empty(made)
        raise
    if _holds_something(root):  # another trainer made it and wrote to it meanwhile
        if held is not None and held.created:
            held.remove()
        elif held is not None:
            held.release()
        _remove_empty(made)
        raise _already_exists(root)
    run = RunDir(root)
    write_config(run, config_dict)
    return Claim(run, held, resume=False, made=made, aside=aside, wrote=True)


def _already_exists(root: Path) -> UserError:
    return UserError(
        f"run folder {root} already exists; pass --resume to continue it or --overwrite "
        "to replace it"
    )


def _holds_something(root: Path) -> bool:
    """Whether a folder holds anything but a lock file (which an ended trainer leaves)."""
    return any(entry.name != LOCK_NAME for entry in root.iterdir())


def _make_folders(root: Path) -> tuple[Path, ...]:
    """Makes ``root`` and the missing folders above it; returns those this call made,
    innermost first (one made by another process at the same moment is not among them)."""
    missing = []
    current = root
    while paths.probe(current, f"cannot write to the folder {root}") is None:
        missing.append(current)
        current = current.parent
    made = []
    for folder in reversed(missing):
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        made.append(folder)
    return tuple(reversed(made))


def _remove_empty(folders: tuple[Path, ...]) -> None:
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return


def _writable(path: Path) -> bool:
    """Whether this process may create and change entries in the folder ``path`` (or change
    the file ``path``)."""
    return os.access(path, os.W_OK | (os.X_OK if path.is_dir() else 0))


def check_writable(root: str | Path, *, resume: bool, overwrite: bool = False) -> None:
    """Refuses, before anything is made, a run folder that this process cannot write.

    A new run needs the nearest existing folder above (or at) ``root`` to be a writable folder,
    to make ``root`` in it, and with ``overwrite`` the parent of ``root``, to move it aside. A
    resumed run needs ``root``, its ``checkpoints/`` and ``tb/`` folders and its log files to be
    writable.

    Raises:
        UserError: ``cannot write to the folder ...``, naming what is in the way.
    """
    root = Path(root)
    context = f"cannot write to the folder {root}"
    if resume:
        _check_resumable(root)
        run = RunDir(root)
        needed = [root, run.checkpoints_dir, run.tb_dir, run.metrics_path, run.episodes_path]
        for path in needed:
            if paths.probe(path, context) is not None and not _writable(path):
                what = "it" if path == root else f"its {path.relative_to(root).as_posix()}"
                raise UserError(f"{context}: {what} is read-only")
        run_lock.check_free(root)
        return
    st = paths.probe(root, context)
    if st is not None and not stat.S_ISDIR(st.st_mode):
        return  # prepare says so: a run folder that is a file is no question of permissions
    existing, st = paths.nearest_existing(root, context)
    if not stat.S_ISDIR(st.st_mode):
        raise UserError(f"{context}: {existing} is a file")
    if existing == root:
        run_lock.check_free(root)  # a running trainer's folder: neither a new run nor a move
    if existing != root and not _writable(existing):
        raise UserError(f"cannot write to the folder {root}: {existing} is read-only")
    if overwrite and existing == root and not _writable(root.absolute().parent):
        # --overwrite moves it aside
        raise UserError(f"cannot write to the folder {root}: {root.parent} is read-only")
    if existing == root and not _writable(root):
        raise UserError(f"cannot write to the folder {root}: it is read-only")


def _check_resumable(root: Path) -> None:
    """Refuses a ``--resume`` folder that is missing or is a file."""
    st = paths.probe(root, f"cannot resume {root}")
    if st is None:
        raise UserError(f"cannot resume {root}: no such folder")
    if not stat.S_ISDIR(st.st_mode):
        raise UserError(f"cannot resume {root}: it is {paths.kind(st)}, not a run folder")


def free_name(path: Path) -> Path:
    """``path``, or ``path-1``, ``path-2``, ... when it is taken (two moves in one second)."""
    candidate, n = path, 1
    while candidate.exists():
        candidate = path.with_name(f"{path.name}-{n}")
        n += 1
    return candidate


def _aside_name(root: Path, now: datetime.datetime) -> Path:
    """A free ``<root>.old-<stamp>[-n]`` name; the counter covers two overwrites in one second."""
    return free_name(root.with_name(f"{root.name}.old-{now.strftime(_STAMP)}"))


def write_config(run: RunDir, config_dict: dict) -> None:
    """Writes ``config.yaml``, through a temporary file so a crash never leaves half of one."""
    text = yaml.safe_dump(_plain(config_dict), sort_keys=False)
    tmp = run.config_path.with_name(run.config_path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, run.config_path)


def saved_config(run: RunDir | str | Path) -> dict:
    """The config a run folder was started with.

    Args:
        run: The run folder, or its paths.

    Returns:
        The mapping stored in its ``config.yaml``.

    Raises:
        UserError: The file is missing, is not YAML or does not hold a mapping.
    """
    path = run.config_path if isinstance(run, RunDir) else RunDir(Path(run)).config_path
    st = paths.probe(path, str(path))
    if st is None:
        raise UserError(f"{path} not found")
    if not stat.S_ISREG(st.st_mode):
        raise UserError(f"{path} is not a regular file: it is {paths.kind(st)}")
    try:
        raw = config_lib.parse_yaml(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, yaml.reader.ReaderError):
        raise UserError(f"{path} is not a text YAML file (not UTF-8 text)") from None
    except config_lib.DuplicateKeyError as err:
        raise UserError(f"{path}: {err}") from None
    except yaml.YAMLError:
        raise UserError(f"{path} is not valid YAML") from None
    if not isinstance(raw, dict):
        raise UserError(f"{path} must hold a mapping at the top level")
    return raw


def resumed_config(
    run_dir: str | Path, overrides, given: Path | None, backend: str
) -> config_lib.Config:
    """The config a resumed run continues with, resolved for ``backend``.

    Args:
        run_dir: The run folder.
        overrides: ``--set`` assignments; only ``RESUMABLE_CHANGES`` keys may be among them.
        given: The ``--config`` file given with ``--resume``, or None. It must equal the saved
            config, overrides applied, but for ``RESUMABLE_CHANGES``; the run then takes it.
        backend: ``jax.default_backend()``.

    Raises:
        UserError: No such folder, or a change the rules refuse.
        ConfigError: The saved or given config is not valid.
    """
    _check_resumable(Path(run_dir))
    saved = saved_config(run_dir)
    for assignment in overrides:
        key = assignment.split("=", 1)[0].strip()
        if key not in RESUMABLE_CHANGES:
            raise UserError(
                f"--set {key} cannot change on --resume (only {', '.join(RESUMABLE_CHANGES)})"
            )
    cfg = config_lib.from_dict(saved, overrides)
    if given is not None:
        new = config_lib.resolve(config_lib.load(given, overrides), backend)
        changed = [
            k
            for k in config_mismatch(config_lib.to_dict(cfg), config_lib.to_dict(new))
            if k not in RESUMABLE_CHANGES
        ]
        if changed:
            raise UserError(
                f"--config differs from the run's saved config in {', '.join(changed)};"
                " resume without --config, or start a new run"
            )
        cfg = new
    return config_lib.resolve(cfg, backend)


def config_mismatch(saved: dict, new: dict) -> list[str]:
    """The dotted keys whose values differ between two config mappings.

    A key present on one side only counts as differing. Tuples and lists compare equal when their
    items do (YAML has only lists), and ``True`` differs from ``1``.

    Args:
        saved: The config a run was started with.
        new: The config it is being resumed with.

    Returns:
        The differing keys, sorted, e.g. ``["env.num_envs", "seed"]``; empty when they agree.
    """
    out: list[str] = []
    _diff(_plain(saved), _plain(new), "", out)
    return sorted(out)


def _diff(a: Any, b: Any, prefix: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in set(a) | set(b):
            dotted = f"{prefix}.{key}" if prefix else str(key)
            if key not in a or key not in b:
                out.append(dotted)
            else:
                _diff(a[key], b[key], dotted, out)
    elif a != b or isinstance(a, bool) != isinstance(b, bool):
        out.append(prefix)


def _plain(value: Any) -> Any:
    """Tuples to lists, recursively: ``yaml.safe_dump`` refuses tuples."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
