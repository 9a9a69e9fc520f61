"""``mjxwalk.evaluate --push N`` (``mjxwalk.evaluation.push``): the schedule, the force on the
pelvis in its window and direction, and the counts the JSON reports, by hand; then the pushes
in the evaluation's own rollout, against the same trials unpushed."""

from __future__ import annotations

import math
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import config as config_lib
from mjxwalk.evaluation import push, report, rollout

REPO = Path(__file__).resolve().parent.parent
WALK = REPO / "configs" / "low_level_walk.yaml"
PERIOD = 0.02  # the walk config's 50 Hz


def test_a_push_lasts_five_steps_at_50_hz_and_needs_short_steps():
    assert push.push_steps(0.02) == 5
    assert push.push_steps(0.1) == 1
    with pytest.raises(ValueError, match="0.5 s command period"):
        push.push_steps(0.5)  # the paper's 2 Hz low level


def test_force_covers_its_window_along_its_angle():
    pushes = {
        "start_step": jnp.asarray([[200, 450], [10, 300]], jnp.int32),
        "angle": jnp.asarray([[0.0, math.pi / 2], [math.pi, 0.25]], jnp.float32),
    }
    want = {  # env step -> the force (N, 2) by hand, 300 N for 5 steps from each start
        9: [[0, 0], [0, 0]],
        10: [[0, 0], [-300, 0]],
        14: [[0, 0], [-300, 0]],
        15: [[0, 0], [0, 0]],
        199: [[0, 0], [0, 0]],
        200: [[300, 0], [0, 0]],
        204: [[300, 0], [0, 0]],
        205: [[0, 0], [0, 0]],
        300: [[0, 0], [300 * math.cos(0.25), 300 * math.sin(0.25)]],
        450: [[0, 300], [0, 0]],
        454: [[0, 300], [0, 0]],
        455: [[0, 0], [0, 0]],
    }
    for t, force in want.items():
        got = push.force_at(pushes, jnp.int32(t), 300.0, 5)
        np.testing.assert_allclose(np.asarray(got), force, atol=1e-4, err_msg=f"step {t}")


def test_schedule_gaps_and_angles():
    max_steps = 1500  # 30 s
    pushes = push.schedule(jax.random.PRNGKey(3), 64, max_steps, PERIOD)
    start, angle = np.asarray(pushes["start_step"]), np.asarray(pushes["angle"])
    assert start.shape == angle.shape == (64, push.pushes_per_trial(max_steps, PERIOD)) == (64, 8)
    gaps = np.diff(np.concatenate([np.zeros((64, 1), np.int32), start], axis=1), axis=1)
    # each gap is 4-6 s: 200-300 steps of 20 ms (rounding to a whole step)
    assert gaps.min() >= 200 and gaps.max() <= 300, (gaps.min(), gaps.max())
    assert (angle >= 0).all() and (angle < 2 * math.pi).all()
    # directions all round, not one
    assert np.ptp(np.cos(angle)) > 1.5 and np.ptp(np.sin(angle)) > 1.5
    # the schedule's key is its own: the same seed draws it alike, another seed otherwise
    again = push.schedule(jax.random.PRNGKey(3), 64, max_steps, PERIOD)
    np.testing.assert_array_equal(np.asarray(again["start_step"]), start)
    other = push.schedule(jax.random.PRNGKey(4), 64, max_steps, PERIOD)
    assert not np.array_equal(np.asarray(other["start_step"]), start)


def test_apply_sets_the_pelvis_row_only():
    data = types.SimpleNamespace(xfrc_applied=jnp.ones((2, 4, 6)))
    data.replace = lambda **kw: types.SimpleNamespace(**{**vars(data), **kw})
    out = push.apply(data, jnp.asarray([[3.0, 4.0], [0.0, 0.0]]), body=1)
    want = np.ones((2, 4, 6))
    want[:, 1, :] = 0.0
    want[0, 1, :2] = [3.0, 4.0]
    np.testing.assert_array_equal(np.asarray(out.xfrc_applied), want)


@pytest.mark.parametrize(
    ("actions", "fell", "want"),
    [
        # pushes at 4.00 s and 9.00 s (steps 200, 450)
        (150, True, {"pushes": 0, "push_times_s": [], "fell_after_push": False}),
        (201, False, {"pushes": 1, "push_times_s": [4.0], "fell_after_push": False}),
        (300, True, {"pushes": 1, "push_times_s": [4.0], "fell_after_push": True}),  # 2.00 s
        (301, True, {"pushes": 1, "push_times_s": [4.0], "fell_after_push": False}),  # 2.02 s
        (460, True, {"pushes": 2, "push_times_s": [4.0, 9.0], "fell_after_push": True}),
    ],
)
def test_count_pushes_given_and_falls_after_one(actions, fell, want):
    assert push.count(np.asarray([200, 450, 700]), actions, fell, PERIOD) == want


def test_summary_totals_the_pushes_and_the_falls_after_them():
    rows = [
        {"actions": a, "fell": f, "reached_goal": g, "dangerous_attempts": 0, "return": 1.0}
        for a, f, g in [(150, True, False), (300, True, False), (260, False, True)]
    ]
    rows = [{**r, "time_s": r["actions"] * PERIOD, "final_distance": 0.1} for r in rows]
    start = np.asarray([[200, 450], [200, 450], [250, 500]])
    pushed = report.with_pushes(rows, start, PERIOD)
    assert [r["pushes"] for r in pushed] == [0, 1, 1]
    summary = report.summarise(pushed)
    assert (summary["pushes_given"], summary["falls_after_push"]) == (2, 1)
    assert "pushes_given" not in report.summarise(rows)  # no --push, no push keys
    line = report.format_pushes(300.0, summary)
    assert line == "pushes: 300 N for 0.1 s every 4-6 s, 2 given, 1 falls within 2 s of one"


# --- the evaluation's rollout, pushed and not ----------------------------------------------


@pytest.fixture(scope="module")
def standing_trials(mj_model, mjx_model):
    """Two trials of the walk env under a policy that keeps every joint at its stand target,
    0.6 s long, with 1500 N pushes 0.2-0.3 s apart: the rollout's result with the video trace
    of trial 0, and of trial 1 (one program: the video trial is an argument)."""
    from mjxwalk.env.low_level import LowLevelEnv

    cfg = config_lib.resolve(config_lib.load(WALK, ("env.num_envs=2",)), "cpu")
    env = LowLevelEnv(cfg, mj_model, mjx_model)
    keep = jnp.uint32(0)  # every joint's code "keep": the stand pose, held

    def act(params, state, key, t, explore_on):
        n = state.steps.shape[0]
        return types.SimpleNamespace(action=jnp.full(n, keep), attempted=jnp.zeros(n, bool))

    space = types.SimpleNamespace(dtype=jnp.uint32, shape=())  # one code per trial
    trainer = types.SimpleNamespace(env=env, act=act, space=space)
    max_steps = 30
    r = rollout.make_rollout(trainer, 2, max_steps, env.substeps, 1500.0, push_gap=(0.2, 0.3))
    return [
        rollout.run_trials(r, {}, jax.random.PRNGKey(0), trial, max_steps, log=lambda *a, **k: 0)
        for trial in (0, 1)
    ]


def test_rollout_pushes_along_the_schedule(standing_trials):
    start, angle = standing_trials[0]["push_start_step"], standing_trials[0]["push_angle"]
    for trial, out in enumerate(standing_trials):
        pelvis = out["trace"][:, -1, :2]  # pelvis x, y after each env step
        s, a = int(start[trial, 0]), float(angle[trial, 0])
        assert 10 <= s <= 15  # 0.2-0.3 s at 20 ms
        # the stand barely moves the pelvis in the 0.1 s before the push (settling from the
        # jittered start); the push's 0.1 s moves it about 5 cm, along the push's direction
        still = np.linalg.norm(pelvis[s - 1] - pelvis[s - 6])
        moved = pelvis[s + 4] - pelvis[s - 1]
        bearing = math.atan2(moved[1], moved[0])
        off = abs((bearing - a + math.pi) % (2 * math.pi) - math.pi)
        assert np.linalg.norm(moved) > 10 * still and off < math.radians(15), (moved, still, a)
    # the schedule is the trials', whichever is filmed
    np.testing.assert_array_equal(standing_trials[1]["push_start_step"], start)
