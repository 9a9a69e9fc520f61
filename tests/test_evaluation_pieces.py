"""The evaluation's pure pieces: its trial rows, table, summary and goal-bearing bands, the
segmented rollout's progress, the plots' series and panels, and the video's frames and GL set-up,
each on hand-made inputs (nothing trains or compiles an env). The CLI on a trained run:
``test_evaluate.py``."""

from __future__ import annotations

import re
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import evaluation, plots, render

from .test_evaluate import HEADERS


def test_the_gl_hook_drops_only_a_failed_contexts_attribute_error():
    class GLContext:
        def __del__(self):
            pass

    passed_on = []
    hook = render._drop_failed_gl_context(passed_on.append)
    reports = [
        (AttributeError("'GLContext' object has no attribute '_context'"), GLContext.__del__),
        (RuntimeError("something else"), GLContext.__del__),
        (AttributeError("elsewhere"), len),
    ]
    for exc_value, obj in reports:
        hook(types.SimpleNamespace(exc_value=exc_value, object=obj))
    assert [str(u.exc_value) for u in passed_on] == ["something else", "elsewhere"]


def test_gl_backend_choice():
    assert render.gl_backend("gpu", {}) == "egl"
    assert render.gl_backend("cpu", {}) == "osmesa"
    assert render.gl_backend("cpu", {"MUJOCO_GL": " EGL "}) == "egl"
    assert render.gl_backend("gpu", {"MUJOCO_GL": "osmesa"}) == "osmesa"


def test_frame_interval_divides_the_period():
    assert render.frame_interval(100, 0.005) == 5  # 40 fps
    assert render.frame_interval(100, 0.005, min_fps=10) == 20
    assert render.frame_interval(50, 0.01) == 2  # 50 fps
    assert render.frame_interval(7, 0.005) == 7  # 28.6 fps: 7 is prime


def test_camera_looks_towards_the_goal():
    assert render.camera_azimuth((0.0, 0.0), (1.0, 0.0)) == render.CAMERA_SIDE
    assert render.camera_azimuth((1.0, 1.0), (1.0, 5.0)) == pytest.approx(90 + render.CAMERA_SIDE)


def test_trial_frames_keep_the_first_episode_only():
    trace = np.arange(5 * 2 * 3, dtype=np.float32).reshape(5, 2, 3)
    frames = render.trial_frames(np.full(3, -1.0), trace, actions=2)
    np.testing.assert_array_equal(frames[0], [-1, -1, -1])
    np.testing.assert_array_equal(frames[1:], trace[:2].reshape(4, 3))


def test_eval_steps():
    assert evaluation.eval_steps(None, 600.0, 0.5) == 1200
    assert evaluation.eval_steps(3.0, 600.0, 0.5) == 6
    assert evaluation.eval_steps(3.2, 600.0, 0.5) == 7  # whole command periods, rounded up
    assert evaluation.eval_steps(900.0, 600.0, 0.5) == 1200  # never past the env's own limit


def _toy_rollout(lengths, max_steps):
    """A ``Rollout`` with the real one's carry keys whose trial i ends after ``lengths[i]`` steps;
    each step adds a draw of ``fold_in(act_key, t)``, so the sum records every key used."""
    lengths = jnp.asarray(lengths)

    def start(key, video_trial):
        return {
            "t": jnp.int32(0),
            "total": jnp.zeros(lengths.shape),
            "outcome": {"ended": jnp.zeros(lengths.shape, bool)},
            "act_key": key,
        }

    def advance(params, carry, until):
        def cond(c):
            return (c["t"] < jnp.minimum(until, max_steps)) & ~jnp.all(c["outcome"]["ended"])

        def body(c):
            draw = jax.random.uniform(jax.random.fold_in(c["act_key"], c["t"]), lengths.shape)
            live = ~c["outcome"]["ended"]
            return {
                **c,
                "t": c["t"] + 1,
                "total": c["total"] + jnp.where(live, params * draw, 0.0),
                "outcome": {"ended": c["outcome"]["ended"] | (c["t"] + 1 >= lengths)},
            }

        return jax.lax.while_loop(cond, body, carry)

    return evaluation.Rollout(start=start, advance=advance, result=lambda c: c)


@pytest.mark.parametrize(
    "lengths, max_steps, ran, lines",
    [
        (
            [3, 7, 25],
            30,
            25,
            ["  3/30", "  6/30", "  9/30", "  12/30", "  15/30", "  18/30", "  21/30", "  24/30"],
        ),
        ([50, 50], 12, 12, ["  2/12", "  4/12", "  6/12", "  8/12", "  10/12"]),
    ],
)
def test_segments_end_as_one_loop_and_report_progress(lengths, max_steps, ran, lines):
    rollout = _toy_rollout(lengths, max_steps)
    key = jax.random.PRNGKey(7)
    logged = []
    out = evaluation.run_trials(
        rollout, 2.0, key, 0, max_steps, log=lambda line, flush: logged.append(line)
    )
    whole = rollout.advance(2.0, rollout.start(key, 0), max_steps)
    assert int(out["t"]) == int(whole["t"]) == ran
    np.testing.assert_array_equal(out["total"], np.asarray(whole["total"]))
    assert out["outcome"]["ended"].tolist() == [n <= max_steps for n in lengths]
    assert logged[0].startswith("compiled in ")
    assert [line.split(" actions")[0] for line in logged[1:]] == lines


def _outcome(**columns):
    n = len(next(iter(columns.values())))
    base = {
        "steps": np.full(n, 3),
        "fell": np.zeros(n, bool),
        "reached_goal": np.zeros(n, bool),
        "truncated": np.zeros(n, bool),
        "invalid": np.zeros(n, bool),
        "total_return": np.full(n, 0.25, np.float32),
        "distance": np.full(n, 4.0, np.float32),
        "goal": np.ones((n, 2), np.float32),
        "start_distance": np.full(n, 5.0, np.float32),
        "dangerous": np.zeros(n, np.int32),
        "first_action": np.zeros(n, np.uint32),
    }
    return {**base, **columns}


def test_rows_summary_and_table_of_each_ending():
    out = _outcome(
        steps=np.array([3, 7, 6, 2, 1]),
        fell=np.array([True, False, False, False, False]),
        reached_goal=np.array([False, True, False, False, False]),
        truncated=np.array([False, False, False, True, False]),
        invalid=np.array([False, False, False, False, True]),
        dangerous=np.array([2, 0, 0, 0, 0], np.int32),
    )
    rows = evaluation.trial_rows(out, period=0.5)
    assert [r["dangerous_attempts"] for r in rows] == [2, 0, 0, 0, 0]
    assert [r["end"] for r in rows] == ["fell", "goal", "cut", "time limit", "invalid"]
    assert [r["fall_time_s"] for r in rows] == [1.5, None, None, None, None]
    assert rows[4]["final_distance"] is None  # the env zeroes an invalid step's distance
    summary = evaluation.summarise(rows)
    assert summary["goal_rate"] == 0.2 and summary["falls"] == 1
    assert summary["actions_before_fall_mean"] == 3
    assert summary["final_distance_mean"] == 4.0
    table = evaluation.format_table(rows).splitlines()
    assert re.split(r"\s{2,}", table[0].strip()) == HEADERS
    assert re.split(r"\s{2,}", table[1].strip()) == [
        "0", "no", "2", "yes", "1.50", "3", "4.000", "0.2500", "fell"
    ]  # fmt: skip
    assert re.split(r"\s{2,}", table[5].strip())[6] == "-"
    no_falls = evaluation.summarise(rows[1:])
    assert no_falls["actions_before_fall_mean"] is None
    assert "mean actions before fall -," in evaluation.format_summary(no_falls)


def test_goal_bearing_bands_by_hand():
    # goals ahead, 30 deg right, 90 deg left (on a band's edge: the upper band), behind-left
    # at 150 deg and straight behind (180 deg, the last band's closed end)
    out = _outcome(
        goal=np.array([[5, 0], [4.33, -2.5], [0, 5], [-4.33, 2.5], [-5, 0]], np.float32),
        fell=np.array([False, True, False, True, False]),
        reached_goal=np.array([True, False, True, False, False]),
    )
    bands = evaluation.by_goal_bearing(evaluation.trial_rows(out, period=0.5))
    assert [(b["from_deg"], b["to_deg"]) for b in bands] == [
        (0, 45), (45, 90), (90, 135), (135, 180)
    ]  # fmt: skip
    assert [(b["trials"], b["goals"], b["falls"]) for b in bands] == [
        (2, 1, 1), (0, 0, 0), (1, 1, 0), (2, 0, 1)
    ]  # fmt: skip
    assert evaluation.format_bearings(bands) == (
        "by goal bearing off the start heading (degrees): 0-45: 1/2 goals, 1 falls;"
        " 45-90: 0/0 goals, 0 falls; 90-135: 1/1 goals, 0 falls; 135-180: 0/2 goals, 1 falls"
    )


def test_plot_series_skip_missing_values():
    records = [{"update": 4, "goal_rate": None}, {"update": 8, "goal_rate": 0.5}, {"update": 12}]
    x, y = plots.series(records, "goal_rate")
    assert x.tolist() == [8.0] and y.tolist() == [0.5]
    np.testing.assert_allclose(plots.running_mean(np.array([1.0, 3.0, 5.0]), 2), [1, 2, 4])
    s = plots.trial_series([{"actions": 4, "return": 1.0, "fell": True}, {"actions": 0}])
    assert s["reward_per_action"][0] == 0.25 and np.isnan(s["reward_per_action"][1])
    assert plots.reward_terms([{"reward/time": 1.0, "loss": 2.0}, {"reward/fall": 0.0}]) == [
        "reward/time",
        "reward/fall",
    ]


def test_a_gl_error_keeps_its_first_sentence_whole():
    from mjxwalk import render

    pyopengl = (
        "Attempt to call an undefined function OSMesaCreateContextExt: the library it belongs"
        " to was not found on this machine. Check bool(OSMesaCreateContextExt) before calling"
    )
    assert render.first_sentence(pyopengl) == (
        "Attempt to call an undefined function OSMesaCreateContextExt: the library it belongs"
        " to was not found on this machine"
    )
    assert render.first_sentence("word " * 50, limit=20) == "word word word word..."
    assert render.first_sentence("\n\n") == "(no message)"


def test_every_plot_panel_has_a_y_label_and_reward_fall_is_explained(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    saved = []
    monkeypatch.setattr(Figure, "savefig", lambda fig, path: saved.append(fig))
    metrics = [
        {"update": u, "goal_rate": 0.1, "loss": 1.0, "q_mean": 2.0, "reward/fall": 0.2}
        for u in (2, 4)
    ]
    episodes = [{"actions": 3, "return": 1.0, "fell": True}]
    plots.plot_trials(episodes, tmp_path / "t.png")
    plots.plot_training(metrics, tmp_path / "a.png")
    plots.plot_reward_terms(metrics, tmp_path / "r.png")
    plots.plot_figure14_chunks(metrics, tmp_path / "f.png")
    axes = [ax for fig in saved for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 2 + 3 + 1 + 3
    assert all(ax.get_ylabel() for ax in axes), [ax.get_title() for ax in axes]
    assert saved[0].axes[1].get_xlabel().startswith("training episode")
    (fall,) = [ax for ax in saved[2].axes if ax.get_title().startswith("reward/fall")]
    assert "steps that fell" in fall.get_title() and fall.get_ylabel() == "share of steps"
