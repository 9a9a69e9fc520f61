"""A damaged checkpoint ends ``mjxwalk.evaluate`` and ``mjxwalk.train --resume`` in one line.

Each case copies one tiny run folder (``saved_run``: checkpoints 2 and 4 of the tiny config's
state, zeros, written once), damages the copy and runs the command in this process: exit 2, one
line naming the damaged checkpoint and the newest readable one, and nothing in the folder made or
changed. Tracing the trainer's init for the shapes costs seconds each time; ``shared_shapes``
lets every case of one config share one trace. What each case checks (the restore, the error,
the files) does not depend on it.
"""

from __future__ import annotations

import pytest

from mjxwalk import config as config_lib

from .cli_checks import file_tree, run_cli
from .conftest import TINY_CONFIG

_SHAPES: dict = {}


def _remembered_shapes(original):
    """``Trainer.init_shapes`` (``original``) remembered per config and key type, across the
    trainers of many cases (a trainer remembers its own alone)."""
    import json

    import jax

    def remembered(self, key=None):
        key = jax.random.PRNGKey(0) if key is None else key
        layout = (key.shape, str(key.dtype))
        cache_key = (json.dumps(config_lib.to_dict(self.cfg), default=str), layout)
        if cache_key not in _SHAPES:
            _SHAPES[cache_key] = original(self, key)
        return _SHAPES[cache_key]

    return remembered


@pytest.fixture
def shared_shapes(monkeypatch):
    """Every case of one config shares one trace of the trainer's init."""
    from mjxwalk import trainer

    original = trainer.Trainer.init_shapes
    monkeypatch.setattr(trainer.Trainer, "init_shapes", _remembered_shapes(original))


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    """A tiny run folder with checkpoints 2 and 4 (the tiny config's state, all zeros)."""
    import jax
    import jax.numpy as jnp

    from mjxwalk import checkpoint, rundir, trainer

    cfg = config_lib.resolve(config_lib.load(TINY_CONFIG), jax.default_backend())
    run = rundir.prepare(
        tmp_path_factory.mktemp("saved") / "run",
        resume=False,
        overwrite=False,
        config_dict=config_lib.to_dict(cfg),
    )
    abstract = trainer.make_train(cfg).abstract_state(jax.random.PRNGKey(cfg.seed))

    state = jax.tree.map(lambda leaf: jnp.zeros(leaf.shape, leaf.dtype), abstract)
    with checkpoint.Checkpoints(run.checkpoints_dir, keep=3) as ckpts:
        for step in (2, 4):
            checkpoint.save_state(ckpts, state.replace(updates=jnp.int32(step)), cfg)
    return run.root


def _data_files(step_dir):
    """The files of a step's OCDBT database that hold the arrays (``default/d/``)."""
    files = sorted(p for p in (step_dir / "default" / "d").iterdir() if p.is_file())
    assert files
    return files


def _truncate_data(step_dir):
    for path in _data_files(step_dir):
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _garble(path, seed=0):
    import numpy as np

    size = path.stat().st_size
    path.write_bytes(np.random.default_rng(seed).integers(0, 256, size, np.uint8).tobytes())


def _garble_one(step_dir):
    _garble(max(_data_files(step_dir), key=lambda p: p.stat().st_size))


def _garble_all(step_dir):
    for k, path in enumerate(_data_files(step_dir)):
        _garble(path, k)


def _empty_newer(step_dir):
    (step_dir.parent / "6").mkdir()  # a save that never got past making its folder


# (id, damage of checkpoints/4, the broken step, the reason's start)
CHECKPOINT_CASES = [
    ("truncated", _truncate_data, 4, "cannot be read (OUT_OF_RANGE: "),
    ("one-garbled", _garble_one, 4, "cannot be read (DATA_LOSS: "),
    ("all-garbled", _garble_all, 4, "cannot be read (DATA_LOSS: "),
    ("empty-newer-step", _empty_newer, 6, "its step folder is empty"),
]


@pytest.mark.parametrize("command", ["evaluate", "train-resume"])
@pytest.mark.parametrize(
    ("damage", "broken", "reason"),
    [case[1:] for case in CHECKPOINT_CASES],
    ids=[case[0] for case in CHECKPOINT_CASES],
)
def test_an_unreadable_checkpoint_is_one_line_naming_the_newest_readable_one(
    saved_run, shared_shapes, tmp_path, monkeypatch, capsys, caplog, command, damage, broken, reason
):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(saved_run, run)
    damage(run / "checkpoints" / "4")
    monkeypatch.chdir(tmp_path)
    before = file_tree(tmp_path)
    if command == "evaluate":
        argv = ["--run-dir", str(run), "--episodes", "1"]
        message = run_cli("evaluate", argv, capsys, caplog)
        readable = " (--step {older} reads it)"
    else:
        message = run_cli("train", ["--resume", "--run-dir", str(run)], capsys, caplog)
        readable = f": move {run / 'checkpoints' / str(broken)} out of the run folder to resume"
    older = 4 if broken == 6 else 2
    start = f"checkpoint {broken} in {run / 'checkpoints'} cannot be restored: "
    assert message.startswith(start), message
    assert reason in message, message
    assert f"; the newest readable checkpoint is {older}{readable.format(older=older)}" in message
    # readable: short but for the paths, and none of tensorstore's spec dump
    assert len(message.replace(str(run), "RUN")) < 300 and "tensorstore_spec" not in message
    assert file_tree(tmp_path) == before
