"""The run's logs: JSON lines that never hold NaN, TensorBoard scalars under their tags, and the
progress display (``mjxwalk.metrics_log``)."""

from __future__ import annotations

import io
import json
import math
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk.errors import UserError
from mjxwalk.metrics_log import (
    JsonlWriter,
    Progress,
    TensorBoardWriter,
    read_jsonl,
    tag_for,
    to_jsonable,
)

from .tb_events import folder_scalars


def test_to_jsonable_turns_arrays_into_numbers_and_nan_into_null():
    value = {
        "f32": np.float32(1.5),
        "i64": np.int64(7),
        "flag": np.bool_(True),
        "jax": jnp.array([1.0, jnp.nan, jnp.inf], dtype=jnp.float32),
        "bf16": jnp.asarray(2.0, dtype=jnp.bfloat16),
        "nested": {"xs": (np.uint32(4), -math.inf), 3: None},
        "plain": [1, "a", 2.25],
    }
    assert to_jsonable(value) == {
        "f32": 1.5,
        "i64": 7,
        "flag": True,
        "jax": [1.0, None, None],
        "bf16": 2.0,
        "nested": {"xs": [4, None], "3": None},
        "plain": [1, "a", 2.25],
    }
    assert type(to_jsonable(np.int32(3))) is int
    with pytest.raises(TypeError, match="complex"):
        to_jsonable(1j)


def test_jsonl_writer_never_writes_nan(tmp_path):
    path = tmp_path / "logs" / "metrics.jsonl"
    with JsonlWriter(path) as writer:
        writer.write({"update": np.int64(1), "loss": float("nan"), "q": jnp.float32(0.25)})
        # Each line is on disk as soon as it is written.
        assert path.read_text().count("\n") == 1
        writer.write({"update": 2, "reward": {"upright": np.float64(np.inf)}})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    strict = [
        json.loads(line, parse_constant=lambda c: pytest.fail(c)) for line in text.split("\n")[:-1]
    ]
    assert strict == [
        {"update": 1, "loss": None, "q": 0.25},
        {"update": 2, "reward": {"upright": None}},
    ]

    # A resumed run appends; a half-written line left by a killed process is ended and skipped.
    with path.open("a") as f:
        f.write('{"update": 3, "lo')
    with JsonlWriter(path) as writer:
        writer.write({"update": 4})
    with pytest.warns(UserWarning, match="skipped 1 line.*line 3"):
        records = read_jsonl(path)
    assert [r["update"] for r in records] == [1, 2, 4]
    with pytest.raises(UserError, match="not found"):
        read_jsonl(tmp_path / "missing.jsonl")


def test_tag_prefixes():
    assert tag_for("loss") == "losses/loss"
    assert tag_for("td_loss") == "losses/td_loss"
    assert tag_for("q_mean") == "losses/q_mean"
    assert tag_for("reward/upright") == "reward/upright"
    assert tag_for("episode_reward") == "charts/episode_reward"
    assert tag_for("epsilon") == "charts/epsilon"


def test_tensorboard_writer_writes_tagged_finite_scalars(tmp_path):
    pytest.importorskip("tensorboardX")
    with TensorBoardWriter(tmp_path / "tb") as tb:
        assert tb.enabled
        tb.scalars(
            {
                "loss": np.float32(0.5),
                "epsilon": 0.1,
                "reward": {"upright": jnp.float32(2.0)},
                "skipped_nan": float("nan"),
                "skipped_text": "x",
                "skipped_vector": np.ones(3),
            },
            step=7,
        )
    events = folder_scalars(tmp_path / "tb")
    assert sorted(events) == [
        (7, "charts/epsilon", pytest.approx(0.1)),
        (7, "losses/loss", 0.5),
        (7, "reward/upright", 2.0),
    ]


def test_tensorboard_writer_without_tensorboardx_is_a_noop(tmp_path, monkeypatch, capsys):
    from mjxwalk import metrics_log

    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # makes the import fail
    monkeypatch.setattr(metrics_log, "_tensorboard_noted", False)
    for _ in range(2):
        tb = TensorBoardWriter(tmp_path / "tb")
        assert not tb.enabled
        tb.scalars({"loss": 1.0}, step=1)
        tb.close()
    assert capsys.readouterr().err.count("tensorboardX is not installed") == 1
    assert not (tmp_path / "tb").exists()


class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_progress_plain_lines(tmp_path):
    out, clock = io.StringIO(), _Clock()
    with Progress(100, stream=out, plain_every_s=10.0, clock=clock) as progress:
        assert progress.plain  # a StringIO is not a terminal
        progress.compile_done(31.25)
        progress.compile_done(1.0)
        progress.update({"update": 0, "env_steps": 0, "episodes": 0})
        clock.now += 2.0
        progress.update(  # held back: 2 s since the last line
            {"update": 10, "env_steps": 2560, "episodes": 3, "episode_reward": 1.5}
        )
        clock.now += 8.0
        progress.update(
            {
                "update": 50,
                "env_steps": 12_800_000,
                "episodes": 1234,
                "episode_reward": np.float32(12.345),
                "actions_before_fall": jnp.float32(45.6),
            }
        )
        clock.now += 1.0
        progress.update({"update": 60, "episode_reward": float("nan")})  # shown on close
    lines = out.getvalue().splitlines()
    assert lines[0] == "compiled in 31.2 s"
    assert len(lines) == 4
    assert lines[1].startswith("update 0/100 | env steps 0 | episodes 0 | updates/s - |")
    # 50 updates and 12.8M steps in the 10 s since the first line.
    assert lines[2] == (
        "update 50/100 | env steps 12.8M | episodes 1.23k | updates/s 5 | env steps/s 1.28M | "
        "mean episode reward 12.3 | actions before fall 45.6 | ETA 0:00:10"
    )
    assert lines[3].startswith("update 60/100 |") and "mean episode reward - |" in lines[3]


def test_progress_rich_display_runs():
    out = io.StringIO()
    with Progress(10, stream=out, plain=False) as progress:
        progress.compile_done(2.0)
        for update in range(1, 11):
            progress.update({"update": update, "env_steps": update * 256, "episode_reward": 0.5})
    text = out.getvalue()
    assert text.startswith("compiled in 2.0 s\nupdates ")
    assert "10/10 | " in text and "updates/s | ETA 0:00:00" in text
    assert "env steps 2.56k (" in text and "| reward 0.5 |" in text
