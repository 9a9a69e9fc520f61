"""Every shipped policy (``policies/<name>/``) is complete, restores, and runs 2 short trials.

A folder is checked by ``policy_folder.problems`` (config, one checkpoint of at most 5 MB, its
evaluation JSON, the README's four lines), then restored the way ``mjxwalk.evaluate`` restores
it and run for 2 trials of the JSON's own evaluation (its seed, goal distance and safe mode),
cut short. Those trials start where the JSON's first two started: the same goals and the same
first greedy action (the start states and goals of trial k do not depend on the trial count,
and the first action is the parameters' argmax on the start state). So a folder whose
checkpoint is not the one its JSON evaluated fails here, as does a malformed one, with what is
wrong. With no policies shipped there is nothing to check.
"""

from __future__ import annotations

import dataclasses
import types

import jax
import numpy as np
import pytest

from mjxwalk import evaluation, policy_folder, render
from mjxwalk.evaluation import rollout as rollout_lib

from .conftest import REPO

FOLDERS = policy_folder.shipped(REPO / "policies")
TRIALS = 2
#: Simulated seconds a trial may last here: 1 s of the low level, one action of the high level.
SHORT_SECONDS = 1.0


@pytest.mark.parametrize("folder", FOLDERS, ids=[folder.name for folder in FOLDERS])
def test_shipped_policy_restores_and_starts_its_trials_as_its_json_records(folder):
    assert policy_folder.problems(folder) == [], f"{folder} is not a complete policy folder"
    report = policy_folder.load_evaluation(folder)
    cfg = evaluation.load_config(folder, jax.default_backend())
    if report["safe_mode"]:
        cfg = dataclasses.replace(cfg, steps=dataclasses.replace(cfg.steps, safe_mode=True))
    recorded_goals = types.SimpleNamespace(
        goal_distance=report["goal_distance"], goal_sight=report.get("goal_sight")
    )
    cfg = evaluation.with_goal_flags(cfg, recorded_goals)
    policy = evaluation.load_policy(folder, cfg, None)
    assert (policy.step, policy.updates) == (report["checkpoint"], report["updates"])

    env = policy.actor.env
    max_steps = rollout_lib.eval_steps(SHORT_SECONDS, env.max_steps * env.period, env.period)
    every = render.frame_interval(env.substeps, env.dt)
    rollout = rollout_lib.make_rollout(policy.actor, TRIALS, max_steps, every)
    key = jax.random.PRNGKey(report["seed"])
    rows = evaluation.trial_rows(
        rollout_lib.run_trials(rollout, policy.params, key, 0, max_steps), env.period
    )
    assert len(rows) == TRIALS
    for row, recorded in zip(rows, report["trials"][:TRIALS], strict=True):
        np.testing.assert_allclose(row["goal"], recorded["goal"], atol=1e-4)
        assert row["first_action"] == recorded["first_action"], row["trial"]
        assert 1 <= row["actions"] <= max_steps
