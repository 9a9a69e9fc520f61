"""Run folders and checkpoints: the safety rules, bit-identical restores, one-line errors; and the
stop signal. (The logs' writers: ``test_metrics_log.py``.)"""

from __future__ import annotations

import datetime
import gc
import logging
import os
import signal
import sys
import time
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml
from flax import struct as flax_struct

from mjxwalk import config as config_lib
from mjxwalk import rundir as rundir_lib
from mjxwalk.checkpoint import Checkpoints
from mjxwalk.errors import UserError
from mjxwalk.metrics_log import (
    StopSignal,
)

NOW = datetime.datetime(2025, 3, 4, 5, 6, 7)


def _snapshot(root: Path) -> dict[str, tuple[bytes, int]]:
    """Every file under ``root`` with its bytes and modification time."""
    return {
        str(p.relative_to(root)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _one_line_error(excinfo) -> str:
    message = str(excinfo.value)
    assert message and "\n" not in message
    return message


# ---------------------------------------------------------------------------------------------
# Run folders


def test_default_run_dir():
    assert rundir_lib.default_run_dir("low_level", 7, NOW) == Path(
        "runs/low_level-s7-20250304-050607"
    )
    assert rundir_lib.default_run_dir("x", 0, NOW, base="/tmp/r") == Path(
        "/tmp/r/x-s0-20250304-050607"
    )


def test_new_run_writes_config_and_resume_reads_it_back(tmp_path):
    config_dict = config_lib.to_dict(config_lib.Config())
    run = rundir_lib.prepare(
        tmp_path / "run", resume=False, overwrite=False, config_dict=config_dict
    )
    assert run.root == tmp_path / "run"
    assert run.config_path == run.root / "config.yaml"
    assert run.metrics_path.name == "metrics.jsonl" and run.episodes_path.name == "episodes.jsonl"
    assert run.checkpoints_dir.name == "checkpoints" and run.tb_dir.name == "tb"
    assert sorted(p.name for p in run.root.iterdir()) == ["config.yaml"]
    assert yaml.safe_load(run.config_path.read_text()) == config_dict
    # The saved file loads as a config again.
    assert config_lib.load(run.config_path) == config_lib.Config()

    before = _snapshot(run.root)
    resumed = rundir_lib.prepare(run.root, resume=True, overwrite=False, config_dict={"seed": 9})
    assert resumed == run
    assert _snapshot(run.root) == before  # resume leaves config.yaml as it was
    assert rundir_lib.saved_config(resumed) == config_dict
    assert rundir_lib.config_mismatch(rundir_lib.saved_config(run.root), config_dict) == []


def test_an_empty_existing_folder_is_used(tmp_path):
    (tmp_path / "run").mkdir()
    run = rundir_lib.prepare(tmp_path / "run", resume=False, overwrite=False, config_dict={"a": 1})
    assert rundir_lib.saved_config(run) == {"a": 1}


def test_new_run_refuses_a_non_empty_folder_and_touches_nothing(tmp_path):
    root = tmp_path / "run"
    (root / "checkpoints" / "5").mkdir(parents=True)
    (root / "metrics.jsonl").write_text('{"update": 1}\n')
    (root / "checkpoints" / "5" / "data").write_bytes(b"\x00\x01\x02")
    before = _snapshot(root)
    time.sleep(0.01)  # so that any rewrite would show in the mtimes
    with pytest.raises(UserError) as excinfo:
        rundir_lib.prepare(root, resume=False, overwrite=False, config_dict={"a": 1})
    assert _one_line_error(excinfo) == (
        f"run folder {root} already exists; pass --resume to continue it or --overwrite to "
        "replace it"
    )
    assert _snapshot(root) == before
    assert not (root / "config.yaml").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_overwrite_moves_the_old_folder_aside(tmp_path):
    root = tmp_path / "run"
    rundir_lib.prepare(root, resume=False, overwrite=False, config_dict={"gen": 0})
    (root / "metrics.jsonl").write_text('{"update": 1}\n')
    before = _snapshot(root)

    run = rundir_lib.prepare(root, resume=False, overwrite=True, config_dict={"gen": 1}, now=NOW)
    aside = tmp_path / "run.old-20250304-050607"
    assert _snapshot(aside) == before
    assert sorted(p.name for p in run.root.iterdir()) == ["config.yaml"]
    assert rundir_lib.saved_config(run) == {"gen": 1}

    # A second overwrite in the same second gets its own name rather than replacing the first.
    rundir_lib.prepare(root, resume=False, overwrite=True, config_dict={"gen": 2}, now=NOW)
    assert rundir_lib.saved_config(tmp_path / "run.old-20250304-050607-1") == {"gen": 1}
    assert _snapshot(aside) == before
    assert rundir_lib.saved_config(root) == {"gen": 2}


@pytest.mark.parametrize(
    ("setup", "kwargs", "message"),
    [
        (None, {"resume": True}, "cannot resume {root}: no such folder"),
        ("dir", {"resume": True}, "cannot resume {root}: it has no config.yaml"),
        ("dir", {"resume": True, "overwrite": True}, "--resume and --overwrite cannot be used"),
        ("file", {}, "run folder {root} exists and is not a folder"),
    ],
)
def test_prepare_errors(tmp_path, setup, kwargs, message):
    root = tmp_path / "run"
    if setup == "dir":
        root.mkdir()
        (root / "notes.txt").write_text("mine")
    elif setup == "file":
        root.write_text("mine")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    options = {"resume": False, "overwrite": False, **kwargs}
    with pytest.raises(UserError) as excinfo:
        rundir_lib.prepare(root, config_dict={"a": 1}, **options)
    assert _one_line_error(excinfo).startswith(message.format(root=root))
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_saved_config_errors(tmp_path):
    with pytest.raises(UserError, match="config.yaml not found"):
        rundir_lib.saved_config(tmp_path)
    (tmp_path / "config.yaml").write_text("a: [1,\n")
    with pytest.raises(UserError, match="is not valid YAML"):
        rundir_lib.saved_config(tmp_path)
    (tmp_path / "config.yaml").write_text("- 1\n")
    with pytest.raises(UserError, match="must hold a mapping"):
        rundir_lib.saved_config(tmp_path)


def test_config_mismatch_lists_exactly_the_changed_keys():
    default = config_lib.to_dict(config_lib.Config())
    assert rundir_lib.config_mismatch(default, config_lib.to_dict(config_lib.Config())) == []
    saved = {"seed": 0, "env": {"num_envs": 256}, "sim": {"contacts": "full", "noise": 0.02}}
    new = {"seed": 1, "env": {"num_envs": 8}, "sim": {"noise": 0.02}, "demo": {"extra": 3}}
    # seed and env.num_envs changed, sim.contacts is only in saved, demo only in new; sim.noise
    # is equal and not listed.
    assert rundir_lib.config_mismatch(saved, new) == [
        "demo",
        "env.num_envs",
        "seed",
        "sim.contacts",
    ]
    assert rundir_lib.config_mismatch({"a": {"b": 1}}, {"a": 1}) == ["a"]
    assert rundir_lib.config_mismatch({"flag": True}, {"flag": 1}) == ["flag"]
    assert rundir_lib.config_mismatch({"xs": (1, 2)}, {"xs": [1, 2]}) == []


# ---------------------------------------------------------------------------------------------
# Checkpoints


@flax_struct.dataclass
class _Inner:
    weights: jax.Array
    half: jax.Array
    brain: jax.Array


@flax_struct.dataclass
class _State:
    step: jax.Array
    inner: _Inner
    buffers: dict
    key: jax.Array
    name: str = flax_struct.field(pytree_node=False, default="atlas")


def _state(seed: int) -> _State:
    rng = np.random.default_rng(seed)
    weights = rng.standard_normal((3, 4)).astype(np.float32)
    weights[0, :3] = [np.nan, -0.0, np.inf]  # bit patterns that == would not check
    return _State(
        step=jnp.int32(seed),
        inner=_Inner(
            weights=jnp.asarray(weights),
            half=jnp.asarray(rng.standard_normal(5), dtype=jnp.float16),
            brain=jnp.asarray(rng.standard_normal(5), dtype=jnp.bfloat16),
        ),
        buffers={
            "actions": jnp.asarray(rng.integers(0, 2**32, size=(2, 6), dtype=np.uint32)),
            "done": jnp.asarray(rng.random(6) > 0.5),
            "small": jnp.asarray(rng.integers(-128, 128, size=6), dtype=jnp.int8),
            "host": rng.integers(0, 2**16, size=4, dtype=np.uint16),
            "pair": (jnp.float32(seed + 0.5), jnp.full((2, 1), seed, jnp.int32)),
        },
        key=jax.random.PRNGKey(seed),
    )


def _assert_bit_identical(restored, expected):
    assert jax.tree.structure(restored) == jax.tree.structure(expected)
    for got, want in zip(jax.tree.leaves(restored), jax.tree.leaves(expected), strict=True):
        got, want = np.asarray(got), np.asarray(want)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert got.tobytes() == want.tobytes()


def _saved(directory: Path, steps=(1,), keep: int = 3) -> None:
    with Checkpoints(directory, keep=keep) as ckpt:
        for step in steps:
            assert ckpt.save(step, _state(step))


def test_checkpoint_round_trip_is_bit_identical(tmp_path):
    state = _state(3)
    with Checkpoints(tmp_path / "ckpt", keep=2) as ckpt:
        assert ckpt.latest_step() is None and ckpt.all_steps() == []
        assert ckpt.save(3, state)
        # Both kinds of template: real arrays, and the abstract one jax.eval_shape gives.
        for template in (_state(0), jax.eval_shape(lambda: _state(0))):
            restored = ckpt.restore(template)
            _assert_bit_identical(restored, state)
            assert isinstance(restored.buffers["host"], jax.Array)
            assert restored.key.dtype == jnp.uint32
            assert restored.name == "atlas"


def test_empty_arrays_are_refused_before_anything_is_written(tmp_path):
    with Checkpoints(tmp_path / "ckpt") as ckpt:
        with pytest.raises(ValueError, match=r"no elements: \['b'\]\[1\]"):
            ckpt.save(1, {"a": jnp.ones(2), "b": (jnp.ones(1), jnp.zeros((0, 3)))})
        assert ckpt.all_steps() == []
    assert list((tmp_path / "ckpt").iterdir()) == []


def test_typed_prng_keys_round_trip(tmp_path):
    state = {"key": jax.random.split(jax.random.key(4), 3), "x": jnp.arange(3)}
    with Checkpoints(tmp_path / "ckpt") as ckpt:
        ckpt.save(1, state)
        restored = ckpt.restore(jax.eval_shape(lambda: state))
    assert jax.dtypes.issubdtype(restored["key"].dtype, jax.dtypes.prng_key)
    np.testing.assert_array_equal(
        jax.random.key_data(restored["key"]), jax.random.key_data(state["key"])
    )


def test_keeps_the_last_n_and_restores_any_of_them(tmp_path):
    directory = tmp_path / "ckpt"
    with Checkpoints(directory, keep=2) as ckpt:
        for step in (10, 20, 30, 40):
            assert ckpt.save(step, _state(step), wait=step != 40)
        ckpt.close()
    with Checkpoints(directory, keep=2) as ckpt:
        assert ckpt.all_steps() == [30, 40] and ckpt.latest_step() == 40
        assert sorted(p.name for p in directory.iterdir() if p.is_dir()) == ["30", "40"]
        _assert_bit_identical(ckpt.restore(_state(0)), _state(40))
        _assert_bit_identical(ckpt.restore(_state(0), step=30), _state(30))

        # Saving a step again is skipped and keeps the first save.
        assert ckpt.save(40, _state(99)) is False
        _assert_bit_identical(ckpt.restore(_state(0), step=40), _state(40))
        with pytest.raises(UserError) as excinfo:
            ckpt.save(35, _state(35))
        assert "already holds the newer checkpoint 40" in _one_line_error(excinfo)
        assert ckpt.all_steps() == [30, 40]


def test_restore_errors_are_one_line(tmp_path):
    directory = tmp_path / "ckpt"
    with Checkpoints(directory) as ckpt:
        with pytest.raises(UserError) as excinfo:
            ckpt.restore(_state(0))
        assert _one_line_error(excinfo) == f"no checkpoints in {directory}"
        ckpt.save(5, _state(5))
        ckpt.save(7, _state(7))
        with pytest.raises(UserError) as excinfo:
            ckpt.restore(_state(0), step=6)
        assert _one_line_error(excinfo) == (
            f"checkpoint step 6 not found in {directory} (available: 5, 7)"
        )

    missing = tmp_path / "nowhere"
    with pytest.raises(UserError, match="no checkpoints in .*nowhere"):
        Checkpoints(missing, read_only=True)
    assert not missing.exists()
    with Checkpoints(directory, read_only=True) as ckpt:
        _assert_bit_identical(ckpt.restore(_state(0)), _state(7))
        with pytest.raises(UserError, match="opened read-only"):
            ckpt.save(8, _state(8))


def _truncate(path: Path) -> None:
    with path.open("r+b") as f:
        f.truncate(max(path.stat().st_size // 2, 1) if path.stat().st_size > 1 else 0)


def _corrupt_data_files(step_dir: Path) -> None:
    chunks = [p for p in step_dir.rglob("*") if p.is_file() and p.parent.name == "d"]
    assert chunks
    for p in chunks:
        _truncate(p)


def _corrupt_manifests(step_dir: Path) -> None:
    manifests = list(step_dir.rglob("manifest.ocdbt"))
    assert manifests
    for p in manifests:
        _truncate(p)


def _empty_every_file(step_dir: Path) -> None:
    for p in step_dir.rglob("*"):
        if p.is_file():
            p.write_bytes(b"")


def _delete_item(step_dir: Path) -> None:
    import shutil

    shutil.rmtree(step_dir / "default")


# Orbax's background threads complain as they unwind from a failed read; that is not this test's
# business, as long as the error that reaches the user is right.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.filterwarnings("ignore:coroutine .* was never awaited:RuntimeWarning")
@pytest.mark.parametrize(
    "damage", [_corrupt_data_files, _corrupt_manifests, _empty_every_file, _delete_item]
)
def test_corrupted_checkpoint_is_a_user_error(tmp_path, damage):
    directory = tmp_path / "ckpt"
    _saved(directory, steps=(1,))
    damage(directory / "1")
    with Checkpoints(directory) as ckpt, pytest.raises(UserError) as excinfo:
        ckpt.restore(_state(0))
    message = _one_line_error(excinfo)
    assert message.startswith(f"checkpoint 1 in {directory} cannot be restored: ")
    assert len(message) < 300 and "tensorstore_spec" not in message
    gc.collect()  # so orbax's leftovers are reported (and filtered) here, not in a later test


@pytest.mark.parametrize("damage", [_corrupt_data_files, _empty_every_file])
def test_an_unreadable_checkpoint_names_the_newest_readable_one(tmp_path, capfd, caplog, damage):
    directory = tmp_path / "ckpt"
    _saved(directory, steps=(1, 2, 3))
    damage(directory / "3")
    damage(directory / "2")
    (directory / "4").mkdir()  # a save that never got past its folder
    capfd.readouterr()
    caplog.set_level(logging.DEBUG)
    with Checkpoints(directory, read_only=True) as ckpt:
        with pytest.raises(UserError) as excinfo:
            ckpt.restore(_state(0))
        assert _one_line_error(excinfo) == (
            f"checkpoint 4 in {directory} cannot be restored: its step folder is empty (a save"
            " that never finished); the newest readable checkpoint is 1 (--step 1 reads it)"
        )
        with pytest.raises(UserError) as excinfo:
            ckpt.restore(_state(0), step=3, resuming=True)
        message = _one_line_error(excinfo)
        assert message.startswith(f"checkpoint 3 in {directory} cannot be restored: ")
        assert message.endswith(
            f"; the newest readable checkpoint is 1: move {directory / '3'} out of the run"
            " folder to resume from it"
        )
        damage(directory / "1")
        with pytest.raises(UserError) as excinfo:
            ckpt.restore(_state(0), step=2)
        assert _one_line_error(excinfo).endswith("; no older checkpoint (1) is readable either")
    gc.collect()
    # no absl warnings, asyncio records or tracebacks from the abandoned reads (pytest takes
    # log records from stderr to caplog)
    assert capfd.readouterr().err == ""
    noise = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert not noise, [(r.name, r.getMessage()) for r in noise]


def test_reads_abandoned_by_a_failed_restore_stay_quiet(tmp_path, monkeypatch):
    # The abandoned reads report "Event loop is closed" while the failure is still inside orbax
    # (seen on CI), so the silencing must already be in place when the restore starts. Simulate
    # that order: report from inside the restore, then fail.
    reported = []
    monkeypatch.setattr(sys, "unraisablehook", reported.append)
    directory = tmp_path / "ckpt"
    _saved(directory, steps=(1,))

    def abandoned_reads_then_failure(*args, **kwargs):
        for error in (RuntimeError("Event loop is closed"), RuntimeError("something else")):
            sys.unraisablehook(
                types.SimpleNamespace(
                    exc_type=type(error),
                    exc_value=error,
                    exc_traceback=None,
                    err_msg=None,
                    object=None,
                )
            )
        raise ValueError("OUT_OF_RANGE: Error reading")

    with Checkpoints(directory) as ckpt, pytest.raises(UserError) as excinfo:
        monkeypatch.setattr(ckpt._manager, "restore", abandoned_reads_then_failure)
        ckpt.restore(_state(0))
    assert _one_line_error(excinfo).endswith(
        "cannot be restored: OUT_OF_RANGE: Error reading; there is no older checkpoint"
    )
    assert [str(u.exc_value) for u in reported] == ["something else"]


def test_incompatible_template_is_a_user_error(tmp_path):
    directory = tmp_path / "ckpt"
    _saved(directory, steps=(2,))
    wider = _state(0).replace(inner=_state(0).inner.replace(weights=jnp.zeros((3, 5))))
    fewer = _state(0).replace(buffers={"actions": _state(0).buffers["actions"]})
    more = _state(0).replace(buffers={**_state(0).buffers, "extra": jnp.zeros(2)})
    narrower = _state(0).replace(buffers={**_state(0).buffers, "small": jnp.zeros(6, jnp.int16)})
    cases = (
        (wider, "inner.weights is float32[3,4] in it but float32[3,5] in the state"),
        (fewer, "it holds buffers.done, which the state does not have (and 4 more differences)"),
        (more, "buffers.extra is missing from it"),
        (narrower, "buffers.small is int8[6] in it but int16[6] in the state"),
    )
    with Checkpoints(directory) as ckpt:
        for template, reason in cases:
            with pytest.raises(UserError) as excinfo:
                ckpt.restore(template)
            message = _one_line_error(excinfo)
            assert message.startswith(f"checkpoint 2 in {directory} cannot be restored: ")
            assert message.endswith(f"cannot be restored: {reason}")


def test_partial_restore_reads_only_the_template_leaves(tmp_path):
    directory = tmp_path / "ckpt"
    _saved(directory, steps=(2,))
    saved = _state(2)
    # what evaluation does: the parameters without the (large, model-dependent) buffers
    fewer = saved.replace(buffers=None)
    with Checkpoints(directory, read_only=True) as ckpt:
        back = ckpt.restore(fewer, partial=True)
        assert back.buffers is None
        bits = lambda x: np.asarray(x).view(np.uint32)  # noqa: E731  (NaN and -0.0 included)
        assert np.array_equal(bits(back.inner.weights), bits(saved.inner.weights))
        assert int(back.step) == 2
        # a leaf the template has must still fit
        wider = fewer.replace(inner=fewer.inner.replace(weights=jnp.zeros((3, 5))))
        with pytest.raises(UserError) as excinfo:
            ckpt.restore(wider, partial=True)
        assert _one_line_error(excinfo).endswith(
            "cannot be restored: inner.weights is float32[3,4] in it but float32[3,5] in the state"
        )


# ---------------------------------------------------------------------------------------------
# The stop signal (``metrics_log.StopSignal``)


def test_stop_signal_sets_the_flag_and_restores_handlers(capfd):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with StopSignal() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        deadline = time.monotonic() + 5
        while not stop.requested and time.monotonic() < deadline:
            time.sleep(0.01)
        assert stop.requested and stop.signal == signal.SIGTERM
        os.kill(os.getpid(), signal.SIGTERM)  # a repeated SIGTERM changes nothing
        time.sleep(0.05)
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    assert "SIGTERM: stopping after the current chunk of updates" in capfd.readouterr().err


def test_second_ctrl_c_raises():
    with StopSignal(note=False) as stop:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        assert stop.requested
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)


@pytest.mark.parametrize("kind", ["Task", "Future", "_GatheringFuture"])
def test_the_reports_of_reads_a_failed_restore_abandoned_are_dropped_and_no_others(kind):
    """asyncio reports an abandoned tensorstore read as a task, a bare future or a gather's
    future (it names the future's class); all are dropped, while the same report of any other
    error, and any other record, pass."""
    from mjxwalk.orbax_quiet import AbandonedReadFilter

    def record(message, error):
        exc_info = (type(error), error, None) if error is not None else None
        return logging.LogRecord("asyncio", logging.ERROR, __file__, 1, message, (), exc_info)

    spec = ValueError("OUT_OF_RANGE: Error reading \"a/.zarray\" [tensorstore_spec='{}']")
    never = f"{kind} exception was never retrieved\nfuture: <{kind} finished>"
    keep = AbandonedReadFilter().filter
    assert keep(record(never, spec)) is False
    assert keep(record(f"{never} exception={spec!r}", None)) is False  # no exc_info attached
    assert keep(record(never, ValueError("a bug of ours"))) is True
    assert keep(record("Executing <Task> took 0.2 seconds", spec)) is True
