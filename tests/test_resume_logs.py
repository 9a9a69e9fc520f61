"""Resume hygiene: ``--resume`` cuts the logs back to the restored checkpoint (``mjxwalk.log_cut``),
and a run killed with SIGKILL again and again ends exactly where an uninterrupted one does.

The kill test trains the toy ``PointEnv`` (``tests.testing_envs``) through the train CLI's host
loop in subprocesses, so each starts in seconds; the MJX env's own exact resume is
``tests/test_trainer.py::test_resume_continues_exactly``. ``tests.kill_worker`` stops each run at
a point the test picks (after a chunk's metrics row, after its other logs, inside a checkpoint
save, after a save) so that it is killed there, whatever the machine's load.
"""

from __future__ import annotations

import datetime
import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml

from mjxwalk import config as config_lib
from mjxwalk import log_cut, rundir
from mjxwalk import trainer as trainer_lib
from mjxwalk.checkpoint import Checkpoints, restore_state
from mjxwalk.errors import UserError
from mjxwalk.metrics_log import TensorBoardWriter, read_jsonl

from .conftest import REPO
from .kill_worker import PHASES
from .tb_events import file_scalars
from .testing_envs import PointEnv, toy_config

NOW = datetime.datetime(2026, 1, 2, 3, 4, 5)
STAMP = "20260102-030405"


# --- splitting ---------------------------------------------------------------------------------


def _rows(*updates) -> bytes:
    return b"".join(
        json.dumps({"update": u, "x": i}).encode() + b"\n" for i, u in enumerate(updates)
    )


def test_split_jsonl_keeps_rows_up_to_the_update_and_cuts_the_rest():
    data = _rows(4, 8, 12, 8) + b'\n{"update": true}\n[1]\n{"x": 1}\n{"update": 4.0}\n{"upd'
    kept, cut = log_cut.split_jsonl(data, 8)
    assert kept == _rows(4, 8) + json.dumps({"update": 8, "x": 3}).encode() + b"\n"
    assert cut == (
        json.dumps({"update": 12, "x": 2}).encode()
        + b'\n{"update": true}\n[1]\n{"x": 1}\n{"update": 4.0}\n{"upd\n'
    )
    assert log_cut.split_jsonl(_rows(4, 8), 8) == (_rows(4, 8), b"")
    assert log_cut.split_jsonl(b"", 8) == (b"", b"")


def _varint(value: int) -> bytes:
    out = bytearray()
    value &= (1 << 64) - 1
    while True:
        out.append((value & 0x7F) | (0x80 if value > 0x7F else 0))
        value >>= 7
        if not value:
            return bytes(out)


def _event(step: int | None, extra: bytes = b"") -> bytes:
    """An ``Event`` message: wall_time (field 1, 64-bit), step (field 2, varint) and ``extra``."""
    message = b"\x09" + struct.pack("<d", 1.5)
    if step is not None:
        message += b"\x10" + _varint(step)
    return message + extra


def _record(message: bytes) -> bytes:
    """TFRecord framing; the CRCs are not checked by the reader, so zeros stand in."""
    return struct.pack("<Q", len(message)) + b"\0" * 4 + message + b"\0" * 4


def test_event_step_reads_field_2_and_skips_the_others():
    summary = b"\x2a\x05" + b"\x0a\x03abc"  # field 5, length-delimited (a Summary)
    assert log_cut.event_step(_event(12, summary)) == 12
    assert log_cut.event_step(_event(300)) == 300  # a two-byte varint
    assert log_cut.event_step(_event(-1)) == -1
    assert log_cut.event_step(_event(None, b"\x1a\x02v2")) == 0  # the file-version event
    assert log_cut.event_step(_event(5) + b"\x45" + b"\0" * 4) == 5  # a 32-bit field
    assert log_cut.event_step(_event(5, b"\x2a\x09abc")) is None  # a field running past the end
    assert log_cut.event_step(_event(5, b"\x0b")) is None  # a group: not in an Event
    assert log_cut.event_step(b"\x10\xff") is None  # the data ends inside a varint


def test_event_step_agrees_with_the_protobuf_parser():
    event_pb2 = pytest.importorskip("tensorboardX.proto.event_pb2")
    for step in (0, 1, 127, 128, 2**40, -5):
        event = event_pb2.Event(wall_time=1e9, step=step)
        event.summary.value.add(tag="charts/x", simple_value=0.5)
        assert log_cut.event_step(event.SerializeToString()) == step
    event = event_pb2.Event(wall_time=1e9, file_version="brain.Event:2")
    assert log_cut.event_step(event.SerializeToString()) == 0


def test_split_records_keeps_events_up_to_the_update():
    header, four, eight, twelve = (_record(_event(s)) for s in (None, 4, 8, 12))
    bad = _record(b"\x0b")
    data = header + four + twelve + bad + eight
    assert log_cut.split_records(data, 8) == (header + four + eight, twelve + bad)
    assert log_cut.split_records(data, 0) == (header, four + twelve + bad + eight)
    assert log_cut.split_records(header + four, 8) == (header + four, b"")
    # A record a killed writer left half-written, and everything after it, is cut.
    for tail in (twelve[:5], twelve[:-1]):
        assert log_cut.split_records(header + four + tail, 8) == (header + four, tail)


# --- cutting a run folder ----------------------------------------------------------------------


def _tb_file(directory: Path, name: str, steps) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / name
    path.write_bytes(b"".join(_record(_event(s)) for s in steps))
    return path


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_cut_logs_moves_later_rows_aside_and_keeps_the_rest(tmp_path):
    run = rundir.RunDir(tmp_path / "run")
    run.root.mkdir()
    run.config_path.write_text("seed: 0\n")
    run.metrics_path.write_bytes(_rows(4, 8, 12))
    run.episodes_path.write_bytes(_rows(4, 4, 12, 12) + b'{"upd')
    old = _tb_file(run.tb_dir, "events.out.tfevents.1.host", [None, 4, 8, 12])
    resumed = _tb_file(run.tb_dir, "events.out.tfevents.2.host", [None, 12, 16])
    untouched = _tb_file(run.tb_dir, "events.out.tfevents.0.host", [None, 4])
    (run.tb_dir / "notes.txt").write_text("not an event file")

    notes = log_cut.cut_logs(run, 8, now=NOW)

    assert _files(run.root) == {
        "config.yaml": b"seed: 0\n",
        "metrics.jsonl": _rows(4, 8),
        f"metrics.jsonl.cut-{STAMP}": _lines(_rows(4, 8, 12))[2],
        "episodes.jsonl": _rows(4, 4),
        f"episodes.jsonl.cut-{STAMP}": b"".join(_lines(_rows(4, 4, 12, 12))[2:]) + b'{"upd\n',
        "tb/events.out.tfevents.0.host": untouched.read_bytes(),
        "tb/events.out.tfevents.1.host": b"".join(_record(_event(s)) for s in (None, 4, 8)),
        "tb/events.out.tfevents.2.host": _record(_event(None)),
        "tb/notes.txt": b"not an event file",
        f"tb.cut-{STAMP}/events.out.tfevents.1.host": _record(_event(12)),
        f"tb.cut-{STAMP}/events.out.tfevents.2.host": _record(_event(12)) + _record(_event(16)),
    }
    assert resumed.exists() and old.exists()
    assert notes == [
        f"moved 1 row(s) after update 8 from {run.metrics_path} to "
        f"{run.root / f'metrics.jsonl.cut-{STAMP}'}",
        f"moved 3 row(s) after update 8 from {run.episodes_path} to "
        f"{run.root / f'episodes.jsonl.cut-{STAMP}'}",
        f"moved the TensorBoard events after update 8 of 2 file(s) in {run.tb_dir} to "
        f"{run.root / f'tb.cut-{STAMP}'}",
    ]


def test_cut_logs_touches_nothing_when_nothing_is_later(tmp_path):
    run = rundir.RunDir(tmp_path / "run")
    run.root.mkdir()
    run.metrics_path.write_bytes(_rows(4, 8))
    _tb_file(run.tb_dir, "events.out.tfevents.1.host", [None, 4, 8])
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.root.rglob("*") if p.is_file()}
    assert log_cut.cut_logs(run, 8, now=NOW) == []
    after = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.root.rglob("*") if p.is_file()}
    assert after == before
    # a run folder without any logs yet (killed before its first chunk)
    empty = rundir.RunDir(tmp_path / "empty")
    empty.root.mkdir()
    assert log_cut.cut_logs(empty, 0, now=NOW) == []
    assert list(empty.root.iterdir()) == []


def test_two_cuts_in_one_second_keep_both_copies(tmp_path):
    run = rundir.RunDir(tmp_path / "run")
    run.root.mkdir()
    run.metrics_path.write_bytes(_rows(4, 8, 12))
    _tb_file(run.tb_dir, "events.out.tfevents.1.host", [None, 4, 8, 12])
    log_cut.cut_logs(run, 8, now=NOW)
    with run.metrics_path.open("ab") as f:
        f.write(_rows(12))
    _tb_file(run.tb_dir, "events.out.tfevents.2.host", [None, 12])
    log_cut.cut_logs(run, 4, now=NOW)
    assert (run.root / f"metrics.jsonl.cut-{STAMP}").read_bytes() == _lines(_rows(4, 8, 12))[2]
    assert (run.root / f"metrics.jsonl.cut-{STAMP}-1").read_bytes() == (
        _lines(_rows(4, 8))[1] + _rows(12)
    )
    assert run.metrics_path.read_bytes() == _rows(4)
    assert sorted(p.name for p in run.root.glob("tb.cut-*")) == [
        f"tb.cut-{STAMP}",
        f"tb.cut-{STAMP}-1",
    ]
    second = run.root / f"tb.cut-{STAMP}-1"
    assert _files(second) == {
        "events.out.tfevents.1.host": _record(_event(8)),
        "events.out.tfevents.2.host": _record(_event(12)),
    }


def test_a_log_that_cannot_be_cut_is_a_user_error(tmp_path, monkeypatch):
    run = rundir.RunDir(tmp_path / "run")
    run.root.mkdir()
    run.metrics_path.write_bytes(_rows(4, 8, 12))

    def refuse(path, data):
        raise PermissionError(13, "Permission denied", str(path))

    # root ignores file permissions, so the refusal is made here
    monkeypatch.setattr(log_cut, "_write_synced", refuse)
    aside = run.root / f"metrics.jsonl.cut-{STAMP}"
    with pytest.raises(UserError) as err:
        log_cut.cut_logs(run, 8, now=NOW)
    assert str(err.value) == (
        f"cannot cut the logs of {run.root} back to update 8: [Errno 13] Permission denied: "
        f"'{aside}'"
    )
    assert run.metrics_path.read_bytes() == _rows(4, 8, 12)  # the log is as it was


# --- TensorBoard flush -------------------------------------------------------------------------


def test_tensorboard_flush_puts_every_event_on_disk(tmp_path):
    pytest.importorskip("tensorboardX")
    clock = [0.0]
    board = TensorBoardWriter(tmp_path / "tb", flush_secs=30, clock=lambda: clock[0])
    (path,) = (tmp_path / "tb").iterdir()
    for step in range(1, 40):  # more than SummaryWriter's queue of 10 holds
        board.scalars({"loss": float(step)}, step)
    assert file_scalars(path) == []  # not yet flushed, and not yet 30 s
    board.flush()
    assert file_scalars(path) == [(s, "losses/loss", float(s)) for s in range(1, 40)]
    clock[0] = 31.0  # flush_secs passed: the next event reaches the disk with it
    board.scalars({"loss": 40.0}, 40)
    assert file_scalars(path)[-1] == (40, "losses/loss", 40.0)
    board.close()


# --- kill -9 and resume ------------------------------------------------------------------------

#: 40 chunks of 4 updates, saved every other chunk: a kill between two saves leaves rows of two
#: chunks to cut.
TOY = toy_config(train={"total_updates": 160, "checkpoint_every": 2, "keep_checkpoints": 2})
KILL_SEED = 19
#: Metrics that measure time, not training: they differ between any two runs.
TIMING = ("chunk_seconds", "updates_per_s", "env_steps_per_s")
#: Far longer than a toy run takes (about 10-20 s on a loaded 2-core CPU).
PROCESS_TIMEOUT_S = 300


def kill_points(seed: int) -> list[tuple[str, int]]:
    """Five ``(phase, n)``: kill at the n-th time a process reaches ``phase`` (``kill_worker``).
    Every phase is among them, a checkpoint save included; the fifth is drawn too. With n at most
    3, each killed process commits at most 3 saves of 2 chunks, so after four kills at most 24 of
    the 40 chunks are committed and the fifth point (at most 6 chunks on) is still reached."""
    rng = np.random.default_rng(seed)
    phases = [*PHASES, str(rng.choice(PHASES))]
    rng.shuffle(phases)
    return [(phase, int(rng.integers(1, 4))) for phase in phases]


def _start(args, out: Path, pause: tuple[str, int] | None = None, marker: Path | None = None):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("MJXWALK_TEST_PAUSE", None)
    if pause is not None:
        env["MJXWALK_TEST_PAUSE"] = f"{pause[0]}:{pause[1]}"
        env["MJXWALK_TEST_PAUSED"] = str(marker)
    with out.open("w") as f:  # the child holds its own copy of the descriptor
        return subprocess.Popen(
            [sys.executable, "-m", "tests.kill_worker", *args],
            cwd=REPO,
            env=env,
            stdout=f,
            stderr=subprocess.STDOUT,
        )


def _kill_when_paused(proc: subprocess.Popen, marker: Path, out: Path) -> None:
    deadline = time.monotonic() + PROCESS_TIMEOUT_S
    while not marker.exists():
        if proc.poll() is not None:
            pytest.fail(f"exited {proc.returncode} before its kill point:\n{out.read_text()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(
                f"did not reach its kill point in {PROCESS_TIMEOUT_S} s:\n{out.read_text()}"
            )
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=60) == -signal.SIGKILL


def _finish(proc: subprocess.Popen, out: Path) -> str:
    try:
        code = proc.wait(timeout=PROCESS_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = out.read_text()
    assert code == 0, text[-3000:]
    return text


def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def _events_by_file(tb: Path) -> dict[str, list[tuple[int, str, float]]]:
    return {p.name: file_scalars(p) for p in sorted(tb.glob("*tfevents*"))}


def _snapshot(run: rundir.RunDir) -> dict:
    """The logs of a killed run, and the checkpoint its resume will restore (0: none)."""
    committed = [int(p.name) for p in run.checkpoints_dir.iterdir() if p.name.isdigit()]
    return {
        "metrics": run.metrics_path.read_bytes() if run.metrics_path.exists() else b"",
        "episodes": run.episodes_path.read_bytes() if run.episodes_path.exists() else b"",
        "tb": _events_by_file(run.tb_dir) if _has_tensorboardx() else {},
        "restored": max(committed, default=0),
        "cuts": set(run.root.glob("*.cut-*")),
    }


def _has_tensorboardx() -> bool:
    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        return False
    return True


def _check_cut(run: rundir.RunDir, before: dict) -> int:
    """After a resume: the rows and events past the restored checkpoint moved aside, exactly.
    Returns the number of metrics rows cut."""
    restored = before["restored"]
    new_cuts = set(run.root.glob("*.cut-*")) - before["cuts"]
    cut_rows = sum(json.loads(r)["update"] > restored for r in _lines(before["metrics"]))
    for name in ("metrics", "episodes"):
        rows = _lines(before[name])
        later = [r for r in rows if json.loads(r)["update"] > restored]
        kept = b"".join(r for r in rows if json.loads(r)["update"] <= restored)
        cut = [p for p in new_cuts if p.name.startswith(f"{name}.jsonl.cut-")]
        now = getattr(run, f"{name}_path").read_bytes()
        assert now.startswith(kept)
        if later:
            assert len(cut) == 1, (name, cut)
            assert cut[0].read_bytes() == b"".join(later)
        else:
            assert cut == [], name
    if not before["tb"]:
        return cut_rows
    later = {name: [e for e in events if e[0] > restored] for name, events in before["tb"].items()}
    later = {name: events for name, events in later.items() if events}
    cut_dirs = [p for p in new_cuts if p.name.startswith("tb.cut-")]
    if later:
        assert len(cut_dirs) == 1, cut_dirs
        assert _events_by_file(cut_dirs[0]) == later
    else:
        assert cut_dirs == []
    now = _events_by_file(run.tb_dir)
    for name, events in before["tb"].items():
        assert now[name] == [e for e in events if e[0] <= restored], name
    return cut_rows


def _restore(run: Path):
    cfg = config_lib.resolve(config_lib.from_dict(rundir.saved_config(run)), "cpu")
    trainer = trainer_lib.make_train(cfg, PointEnv(cfg))
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(cfg.seed))
    with Checkpoints(run / "checkpoints", read_only=True) as ckpts:
        return restore_state(ckpts, abstract, trainer, cfg)


def test_kill_points_cover_every_phase():
    points = kill_points(KILL_SEED)
    assert len(points) == 5 and {p for p, _ in points} == set(PHASES)
    assert all(n in (1, 2, 3) for _, n in points)


def test_sigkill_five_times_then_resume_ends_as_an_uninterrupted_run(tmp_path):
    config = tmp_path / "toy.yaml"
    config.write_text(yaml.safe_dump(TOY))
    new = ("--config", str(config), "--run-dir")
    # The uninterrupted run trains beside the killed ones: the test waits on it only at the end.
    reference = _start([*new, str(tmp_path / "straight")], tmp_path / "straight.out")

    run = rundir.RunDir(tmp_path / "killed")
    before = None
    cuts = []  # (restored update, metrics rows cut) of each resume
    for i, point in enumerate(kill_points(KILL_SEED)):
        args = [*new, str(run.root)] if i == 0 else ["--run-dir", str(run.root), "--resume"]
        out, marker = tmp_path / f"kill{i}.out", tmp_path / f"kill{i}.paused"
        proc = _start(args, out, point, marker)
        _kill_when_paused(proc, marker, out)
        if before is not None:
            _check_resumed(out.read_text(), before)
            cuts.append((before["restored"], _check_cut(run, before)))
        before = _snapshot(run)
        if point[0] == "save":  # killed before the rename: the save did not count
            assert any(run.checkpoints_dir.glob("*.orbax-checkpoint-tmp*")), point
    out = tmp_path / "last.out"
    text = _finish(_start(["--run-dir", str(run.root), "--resume"], out), out)
    _check_resumed(text, before)
    cuts.append((before["restored"], _check_cut(run, before)))
    assert "budget reached: 160 updates" in text
    # The schedule resumed from a later checkpoint with rows to cut, not only from the start.
    assert any(restored > 0 and rows for restored, rows in cuts), cuts
    _finish(reference, tmp_path / "straight.out")
    straight = rundir.RunDir(tmp_path / "straight")

    # The same training, bit for bit: every array of the final state.
    a, b = _restore(straight.root), _restore(run.root)
    for (path, x), y in zip(
        jax.tree_util.tree_flatten_with_path(a)[0], jax.tree.leaves(b), strict=True
    ):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), path

    # The same logs, every update once and in order.
    metrics, metrics_straight = read_jsonl(run.metrics_path), read_jsonl(straight.metrics_path)
    updates = [m["update"] for m in metrics]
    assert updates == list(range(4, 161, 4))
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TIMING} for r in rows]  # noqa: E731
    assert strip(metrics) == strip(metrics_straight)
    episodes = read_jsonl(run.episodes_path)
    assert episodes == read_jsonl(straight.episodes_path)
    assert [e["update"] for e in episodes] == sorted(e["update"] for e in episodes)
    if _has_tensorboardx():
        events = [e for file in _events_by_file(run.tb_dir).values() for e in file]
        for tag in {t for _, t, _ in events}:
            steps = [s for s, t, _ in events if t == tag]
            assert steps == sorted(set(steps)), tag  # unique and increasing across the files
        untimed = lambda es: sorted(e for e in es if e[1].split("/")[-1] not in TIMING)  # noqa: E731
        straight_events = [e for f in _events_by_file(straight.tb_dir).values() for e in f]
        assert untimed(events) == untimed(straight_events)


def _check_resumed(text: str, before: dict) -> None:
    restored = before["restored"]
    if restored:
        assert f"resumed from checkpoint {restored} ({restored} updates)" in text, text
    else:
        assert "no checkpoint in the run folder yet" in text, text
