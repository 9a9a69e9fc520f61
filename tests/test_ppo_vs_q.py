"""benchmarks/ppo_vs_q.py's choice of what to evaluate at each minute mark, by hand."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _module():
    spec = importlib.util.spec_from_file_location("ppo_vs_q", REPO / "benchmarks/ppo_vs_q.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: Chunks of 400 s each, checkpoints after chunks 2, 4 and 5: 800, 1600 and 2000 s of training.
METRICS = [{"update": 10 * k, "chunk_seconds": 400.0} for k in range(1, 6)]
STEPS = [50, 20, 40]  # in the order a folder listing gives them


@pytest.mark.parametrize(
    ("minutes", "step"),
    [
        (10, 20),  # 600 s: the first checkpoint past it, at 800 s
        (800 / 60, 20),  # exactly at a checkpoint's time: that one
        (15, 40),  # 900 s: the one at 1600 s, not the nearer one before the mark
        (30, 50),  # 1800 s: 2000 s
        (60, 50),  # past the run's end: its last checkpoint
    ],
)
def test_the_q_checkpoint_is_the_first_at_or_past_the_mark(minutes, step):
    assert _module().checkpoint_at_minutes(METRICS, STEPS, minutes) == step


def test_no_checkpoints_is_refused():
    with pytest.raises(ValueError, match="no checkpoints"):
        _module().checkpoint_at_minutes(METRICS, [], 15)


def test_the_ppo_policy_is_the_one_saved_at_the_mark():
    policies = [
        {"why": "15 min mark", "path": "policies/000000696320"},
        {"why": "30 min mark", "path": "policies/000001351680"},
        {"why": "budget reached", "path": "policies/000002826240"},
    ]
    module = _module()
    assert module.ppo_policy_at_mark(policies, 15) == "policies/000000696320"
    assert module.ppo_policy_at_mark(policies, 30.0) == "policies/000001351680"
    with pytest.raises(ValueError, match="no policy at the 45 min mark"):
        module.ppo_policy_at_mark(policies, 45)
