"""The two how-tos of ``docs/architecture.md`` ("Where things go"), followed and trained.

**A new env**: the toy ``PointEnv`` (``tests.testing_envs``) becomes a phase of its own,
``point``, by the doc's steps 2-4 alone (its class, a ``Phase`` in ``phases.PHASES`` and its name
in the config's phase list, here patched in for the test), and then trains two chunks through the
training command's entry point, with no env handed in: the command finds it by its phase.

**A new agent option**: ``agent.n_step``, the doc's own example (a config key, a pure function in
``agent/``, one call in the trainer), trains through the same entry point on that env, its
learning starting one chunk later, as a 3-step window must.
"""

from __future__ import annotations

import json

import pytest
import yaml

from mjxwalk import phases, train
from mjxwalk.agent import spaces
from mjxwalk.cli import run_main
from mjxwalk.config import schema

from .testing_envs import PointEnv, toy_config

#: Two chunks of the toy run: 2 iterations x 2 updates each, the memory warm from the start.
UPDATES = 8


def _train(tmp_path, raw: dict, capsys) -> tuple[list[dict], str]:
    """``mjxwalk.train`` on ``raw`` in this process, as a user runs it: its metrics rows and
    stdout."""
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(raw))
    run = tmp_path / "run"
    capsys.readouterr()
    with pytest.raises(SystemExit) as caught:
        run_main(lambda: train.main(["--config", str(config), "--run-dir", str(run)]), "x")
    out, err = capsys.readouterr()
    assert caught.value.code == 0, err
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return rows, out


@pytest.fixture
def point_phase(monkeypatch):
    """The doc's steps 2-4 for ``PointEnv``: its class is there, then a ``Phase`` and the name."""
    point = phases.Phase(
        env=PointEnv,
        spaces={"greedy": spaces.STEP_ACTIONS},
        explorer=phases.epsilon_greedy,
        shaping=False,
    )
    monkeypatch.setitem(phases.PHASES, "point", point)
    monkeypatch.setattr(schema, "PHASES", (*schema.PHASES, "point"))
    return "point"


def test_a_new_env_added_as_the_doc_says_trains_through_the_cli(tmp_path, point_phase, capsys):
    raw = toy_config(train={"total_updates": UPDATES})
    raw["phase"] = point_phase
    rows, out = _train(tmp_path, raw, capsys)
    assert [row["update"] for row in rows] == [4, 8]
    assert "mjxwalk.train: phase point, 8 envs" in out
    assert {"reward/progress", "reward/fall"} <= set(rows[-1])  # the env's own reward terms


def test_a_new_agent_option_trains_through_the_cli(tmp_path, point_phase, capsys):
    raw = toy_config(train={"total_updates": UPDATES}, agent={"n_step": 3})
    raw["phase"] = point_phase
    rows, out = _train(tmp_path, raw, capsys)
    # a 3-step transition is whole after 3 env steps: the first chunk (2 steps) stores none,
    # so learning starts a chunk later than the one-step run's [4, 8]
    assert [row["update"] for row in rows] == [0, 4, 8]
    assert "budget reached: 8 updates" in out
