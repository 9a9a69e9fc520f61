"""Stopping ``mjxwalk.train`` before its first chunk, and the run folder's lock (issue 34).

Each test starts the train CLI on the toy ``PointEnv`` (``tests.kill_worker``), which pauses as
the chunk's compile starts (``compile``): the run folder is made and locked, nothing trained.
The pause blocks the main thread as a long XLA compile does, so the stop must come from the
watcher thread of ``mjxwalk.stopping``, not from a Python signal handler. The tests send SIGTERM
or SIGINT there, or start a second trainer on the folder, and check the exit code, the one line
on stderr, and what is left of the folder. ``mjxwalk.rundir.Claim.undo`` and ``RunLock`` are
also checked in this process, for the cases a signal cannot reach cheaply.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from mjxwalk import config as config_lib
from mjxwalk import rundir, train
from mjxwalk.cli import run_main
from mjxwalk.errors import UserError
from mjxwalk.run_lock import LOCK_NAME, RunLock

from .cli_checks import file_tree
from .conftest import REPO
from .testing_envs import PointEnv, toy_config

#: The toy run (tests.testing_envs), keeping two checkpoints.
TOY = toy_config(train={"keep_checkpoints": 2})
#: Far longer than reaching the pause takes (about 10-35 s on a loaded 2-core CPU).
TIMEOUT_S = 300
IN_USE = re.compile(
    r"mjxwalk\.train: error: run folder (?P<run>\S+) is in use by another trainer"
    r"(?: \(pid (?P<pid>\d+)\))?; wait for it to end, or stop it \(Ctrl-C or SIGTERM\), then"
    r" try again"
)


class Worker:
    """``mjxwalk.train ARGS`` on the toy env in a subprocess, pausing as its compile starts."""

    def __init__(self, tmp_path: Path, name: str, *args: str):
        self.marker = tmp_path / f"{name}.paused"
        self.out, self.err = tmp_path / f"{name}.out", tmp_path / f"{name}.err"
        env = dict(
            os.environ,
            JAX_PLATFORMS="cpu",
            MJXWALK_TEST_PAUSE="compile:1",
            MJXWALK_TEST_PAUSED=str(self.marker),
        )
        with self.out.open("w") as out, self.err.open("w") as err:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "tests.kill_worker", *args],
                cwd=REPO,
                env=env,
                stdout=out,
                stderr=err,
            )

    def paused(self) -> bool:
        return self.marker.exists()

    def wait_paused(self) -> None:
        deadline = time.monotonic() + TIMEOUT_S
        while not self.paused():
            if self.proc.poll() is not None:
                pytest.fail(f"exited {self.proc.returncode} before its compile:\n{self.log()}")
            if time.monotonic() > deadline:
                self.proc.kill()
                pytest.fail(f"did not reach its compile in {TIMEOUT_S} s:\n{self.log()}")
            time.sleep(0.05)

    def finish(self) -> int:
        try:
            return self.proc.wait(timeout=TIMEOUT_S)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()

    def log(self) -> str:
        return self.out.read_text() + self.err.read_text()

    def stderr_lines(self) -> list[str]:
        return self.err.read_text().splitlines()


def _toy_config(tmp_path: Path) -> Path:
    path = tmp_path / "toy.yaml"
    path.write_text(yaml.safe_dump(TOY))
    return path


def _in_process(argv: list[str], capsys) -> tuple[int, list[str]]:
    """``mjxwalk.train ARGV`` here on the toy env: its exit code and stderr lines."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as caught:
        run_main(lambda: train.main(argv, make_env=PointEnv), "mjxwalk.train")
    return caught.value.code, capsys.readouterr().err.splitlines()


def test_two_trainers_on_one_new_folder_one_is_refused_and_sigterm_leaves_no_folder(
    tmp_path, capsys
):
    config = _toy_config(tmp_path)
    run = tmp_path / "run"
    args = ("--config", str(config), "--run-dir", str(run))
    # started at the same moment: one takes the folder, the other is refused at once
    workers = [Worker(tmp_path, name, *args) for name in ("a", "b")]
    deadline = time.monotonic() + TIMEOUT_S
    while not any(w.paused() for w in workers) or all(w.proc.poll() is None for w in workers):
        assert time.monotonic() < deadline, [w.log() for w in workers]
        time.sleep(0.05)
    holder, refused = workers if workers[0].paused() else workers[::-1]
    assert refused.finish() == 2, refused.log()
    lines = refused.stderr_lines()
    match = IN_USE.fullmatch(lines[0]) if len(lines) == 1 else None
    assert match and match["run"] == str(run), refused.log()
    # the pid is there unless the holder had locked the file but not yet written to it
    assert match["pid"] in (None, str(holder.proc.pid))
    assert not refused.paused() and holder.proc.poll() is None
    # the first thing it said, before minutes of building and compiling
    assert holder.out.read_text().splitlines()[0] == train.startup_line()
    assert sorted(p.name for p in run.iterdir()) == ["checkpoints", "config.yaml", LOCK_NAME]
    assert (run / LOCK_NAME).read_text() == f"{holder.proc.pid}\n"

    # --resume on the running one, a new run into it, --overwrite: refused, nothing changed
    folder = file_tree(run)
    for argv in (
        ["--resume", "--run-dir", str(run)],
        ["--config", str(config), "--run-dir", str(run)],
        ["--config", str(config), "--run-dir", str(run), "--overwrite"],
    ):
        code, lines = _in_process(argv, capsys)
        assert code == 2, lines
        match = IN_USE.fullmatch(lines[0]) if len(lines) == 1 else None
        assert match and (match["run"], match["pid"]) == (str(run), str(holder.proc.pid)), lines
        assert file_tree(run) == folder

    start = time.monotonic()
    holder.proc.send_signal(signal.SIGTERM)
    assert holder.finish() == 0, holder.log()
    stopped_in = time.monotonic() - start
    assert holder.stderr_lines() == [
        f"mjxwalk.train: SIGTERM before the first chunk of updates: stopped; removed the new run"
        f" folder {run}"
    ], holder.log()
    assert not run.exists()
    assert stopped_in < 60, stopped_in  # at once: the paused compile never ends by itself


def test_ctrl_c_while_a_resumed_run_compiles_leaves_it_for_resume(tmp_path):
    cfg = config_lib.resolve(config_lib.from_dict(TOY), "cpu")
    run = rundir.prepare(
        tmp_path / "run", resume=False, overwrite=False, config_dict=config_lib.to_dict(cfg)
    ).root
    saved = (run / "config.yaml").read_bytes()
    worker = Worker(tmp_path, "w", "--resume", "--run-dir", str(run))
    worker.wait_paused()
    worker.proc.send_signal(signal.SIGINT)
    assert worker.finish() == 0, worker.log()
    assert worker.stderr_lines() == [
        f"mjxwalk.train: SIGINT before the first chunk of updates: stopped; --resume --run-dir"
        f" {run} continues it"
    ], worker.log()
    # the run as it was (its config, no checkpoint), and the lock file it made gone again
    assert (run / "config.yaml").read_bytes() == saved
    assert sorted(p.name for p in run.iterdir()) == ["checkpoints", "config.yaml"]
    assert list((run / "checkpoints").iterdir()) == []


# --- the claim's undo and the lock, in this process --------------------------------------------


def _claim(root: Path, **options) -> rundir.Claim:
    return rundir.claim(root, resume=False, overwrite=False, config_dict={"a": 1}, **options)


def test_undo_removes_what_a_new_run_wrote_and_the_folders_it_made(tmp_path):
    claim = _claim(tmp_path / "x" / "y" / "run")
    assert claim.made == (tmp_path / "x" / "y" / "run", tmp_path / "x" / "y", tmp_path / "x")
    (claim.run.root / "checkpoints").mkdir()
    (claim.run.root / "demos.npz").write_bytes(b"recorded")
    assert claim.undo() == f"removed the new run folder {claim.run.root}"
    assert list(tmp_path.iterdir()) == []


def test_undo_leaves_what_it_did_not_write_and_an_empty_folder_it_was_given(tmp_path):
    claim = _claim(tmp_path / "run")
    (claim.run.root / "notes.txt").write_text("mine")
    assert claim.undo() == f"{claim.run.root} is left: it holds files this run did not make"
    assert sorted(p.name for p in claim.run.root.iterdir()) == ["notes.txt"]

    given = tmp_path / "empty"
    given.mkdir()
    claim = _claim(given)
    assert claim.made == ()
    assert claim.undo() == f"{given} holds nothing of this run"
    assert given.is_dir() and list(given.iterdir()) == []


def test_undo_of_an_overwrite_moves_the_old_folder_back(tmp_path):
    import datetime

    root = tmp_path / "run"
    root.mkdir()
    (root / "config.yaml").write_text("old: 1\n")
    claim = rundir.claim(
        root,
        resume=False,
        overwrite=True,
        config_dict={"new": 1},
        now=datetime.datetime(2026, 1, 2, 3, 4, 5),
    )
    aside = tmp_path / "run.old-20260102-030405"
    assert claim.aside == aside and sorted(p.name for p in aside.iterdir()) == ["config.yaml"]
    assert claim.undo() == f"removed the new run folder {root} and moved {aside} back to it"
    assert not aside.exists()
    assert sorted(p.name for p in root.iterdir()) == ["config.yaml"]
    assert (root / "config.yaml").read_text() == "old: 1\n"


def test_the_lock_refuses_a_second_holder_and_frees_on_release(tmp_path):
    first = RunLock(tmp_path)
    assert first.created and (tmp_path / LOCK_NAME).read_text() == f"{os.getpid()}\n"
    with pytest.raises(UserError, match=rf"in use by another trainer \(pid {os.getpid()}\)"):
        RunLock(tmp_path)  # flock is per open file: a second one in this process conflicts
    first.release()
    second = RunLock(tmp_path)
    assert not second.created  # the file stays between holders
    second.remove()
    assert not (tmp_path / LOCK_NAME).exists()


def test_minutes_ends_the_run_after_the_chunk_that_spends_them(tmp_path, capsys):
    """``--minutes`` counts the chunks' own seconds: a budget far below one chunk's ends the
    run after its first chunk, with a checkpoint of what it trained, before total_updates."""
    run = tmp_path / "run"
    argv = ["--config", str(_toy_config(tmp_path)), "--run-dir", str(run), "--minutes", "1e-6"]
    capsys.readouterr()
    with pytest.raises(SystemExit) as caught:
        run_main(lambda: train.main(argv, make_env=PointEnv), "mjxwalk.train")
    out, err = capsys.readouterr()
    assert caught.value.code == 0, err
    last = out.splitlines()[-1]
    match = re.fullmatch(
        r"time budget reached \(0\.0 of 1e-06 min training\): (\d+) updates, (\d+) env steps;"
        rf" checkpoint \1 saved in {re.escape(str(run / 'checkpoints'))}",
        last,
    )
    assert match, last
    # one chunk: 2 iterations of the 8 toy envs, short of the toy's 8 updates
    assert int(match[2]) == 2 * TOY["env"]["num_envs"]
    assert 0 < int(match[1]) < TOY["train"]["total_updates"]
    assert [p.name for p in (run / "checkpoints").iterdir()] == [match[1]]
