"""benchmarks/compare_runs.py on hand-written logs: the figures are the hand-computed means."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _module():
    spec = importlib.util.spec_from_file_location(
        "compare_runs", REPO / "benchmarks/compare_runs.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _write(run: Path, metrics: list[dict], episodes: list[dict]) -> Path:
    run.mkdir()
    (run / "metrics.jsonl").write_text("".join(json.dumps(m) + "\n" for m in metrics))
    (run / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in episodes))
    return run


def _episode(update, actions, ret, fell=True, shifted=False):
    return {
        "update": update,
        "actions": actions,
        "fell": fell,
        "reached_goal": not fell,
        "return": ret,
        "weight_shifted": shifted,
    }


@pytest.fixture
def run(tmp_path):
    metrics = [
        {
            "update": 10,
            "env_steps": 40,
            "episodes": 3,
            "chunk_seconds": 2.0,
            "shaped_fraction": 0.5,
        },
        {
            "update": 20,
            "env_steps": 80,
            "episodes": 4,
            "chunk_seconds": 3.0,
            "shaped_fraction": 0.3,
        },
    ]
    episodes = [
        _episode(10, 2, 0.5),
        _episode(10, 4, 1.0, shifted=True),
        _episode(10, 6, 1.5),
        _episode(20, 8, 2.0, fell=False),
    ]
    return _write(tmp_path / "run", metrics, episodes)


def test_summary_is_the_hand_computed_means(run):
    s = _module().summarise(run)
    assert (s["updates"], s["env_steps"], s["episodes"], s["logged_episodes"]) == (20, 80, 4, 4)
    assert s["chunk_seconds"] == 5.0
    assert s["actions"] == 5.0  # (2 + 4 + 6 + 8) / 4
    assert (s["actions_first_half"], s["actions_second_half"]) == (3.0, 7.0)
    assert s["return"] == 1.25
    assert (s["fell"], s["reached_goal"], s["weight_shift"]) == (0.75, 0.25, 0.25)
    assert s["shaped_fraction"] == pytest.approx(0.4)
    assert math.isnan(s["demo_agreement"])  # never logged: shown as "-"
    assert "| - (-) |" in _module().row(s)


def test_upto_keeps_what_was_logged_by_that_update(run):
    s = _module().summarise(run, upto=10)
    assert (s["updates"], s["episodes"], s["logged_episodes"]) == (10, 3, 3)
    assert s["actions"] == 4.0 and s["chunk_seconds"] == 2.0


def test_a_folder_without_logs_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        _module().run_main(lambda: _module().main([str(tmp_path)]), "compare_runs")
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "metrics.jsonl is missing" in err
