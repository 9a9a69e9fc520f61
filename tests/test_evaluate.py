"""The evaluation CLI (``python -m mjxwalk.evaluate``) on the tiny trained run, its pure pieces,
``LowLevelEnv.step_traced``, the plots and the video.

Every CLI run here uses the same trial count and time cap, so they share one compiled rollout
(from the persistent compilation cache after the first).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from mjxwalk import evaluation, plots, render

from .conftest import REPO

EPISODES = 4
# 6 actions: long enough for the tiny run's untrained policy to fall (it does within 2 s)
TRIAL_ARGS = ("--episodes", str(EPISODES), "--max-seconds", "3", "--seed", "0")
HEADERS = [
    "trial",
    "reached goal",
    "dangerous",
    "fell",
    "fell at (s)",
    "actions",
    "final distance (m)",
    "reward",
    "end",
]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def evaluate_cli(*args: str, env_changes: dict | None = None, timeout: float = 600):
    """Runs ``python -m mjxwalk.evaluate ARGS``; ``env_changes`` values of None unset a variable."""
    env = dict(os.environ)
    for name, value in (env_changes or {}).items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    return subprocess.run(
        [sys.executable, "-m", "mjxwalk.evaluate", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def table_of(stdout: str) -> list[list[str]]:
    """The printed table: the header, then one list of cells per trial (columns are at least
    two spaces apart)."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("trial  "))
    rows = []
    for line in lines[start:]:
        if line.startswith("summary:"):
            break
        rows.append(re.split(r"\s{2,}", line.strip()))
    return rows


def summary_of(stdout: str) -> str:
    (line,) = [line for line in stdout.splitlines() if line.startswith("summary:")]
    return line


def assert_one_line_error(result, starts: str) -> str:
    assert result.returncode == 2, result.stdout[-2000:] + result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    message = result.stderr.strip()
    assert "\n" not in message, message
    assert message.startswith(f"mjxwalk.evaluate: error: {starts}"), message
    return message


@pytest.fixture(scope="module")
def evaluated(runs, tmp_path_factory):
    """The CLI on run A (latest checkpoint) with --json and --plots."""
    out = tmp_path_factory.mktemp("evaluate")
    result = evaluate_cli(
        "--run-dir",
        str(runs["a"]),
        *TRIAL_ARGS,
        "--json",
        str(out / "eval.json"),
        "--plots",
        str(out / "plots"),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return {
        "result": result,
        "report": json.loads((out / "eval.json").read_text()),
        "plots": out / "plots",
    }


# --- the CLI on the tiny run -------------------------------------------------------------------


def test_faithful_restore_the_cli_acts_as_the_builder_with_the_trained_parameters(
    evaluated, runs, low_env
):
    """The first action of every trial, as the CLI took it, equals the greedy builder's with the
    checkpoint's parameters on the same start states and keys (the rollout's own recipe)."""
    from mjxwalk import trainer as trainer_lib
    from mjxwalk.checkpoint import Checkpoints, restore_state

    cfg = low_env.env.config
    trainer = trainer_lib.make_train(cfg, low_env.env)
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(cfg.seed))
    with Checkpoints(runs["a"] / "checkpoints", read_only=True) as ckpts:
        params = restore_state(ckpts, abstract, trainer, cfg, refill=False).params
    reset_key, act_key = jax.random.split(jax.random.PRNGKey(0))  # --seed 0
    start = low_env.reset(jax.random.split(reset_key, EPISODES))
    key0 = jax.random.fold_in(act_key, 0)
    act = jax.jit(lambda p, s: trainer.act(p, s, key0, jnp.int32(0), explore_on=False)[0])
    taken = [t["first_action"] for t in evaluated["report"]["trials"]]
    assert taken == np.asarray(act(params, start)).tolist()
    # Freshly initialised parameters act otherwise, so the comparison can tell a restore apart.
    obs0 = jnp.zeros(low_env.env.observation_size)
    fresh = trainer.network.init(jax.random.PRNGKey(123), obs0, jnp.zeros(15))
    assert taken != np.asarray(act(fresh, start)).tolist()


def test_table_summary_and_json_agree(evaluated):
    stdout, report = evaluated["result"].stdout, evaluated["report"]
    assert evaluated["result"].stderr.strip() == ""
    assert "checkpoint 8 (8 updates)" in stdout
    table = table_of(stdout)
    assert table[0] == HEADERS
    assert len(table) == 1 + EPISODES
    assert report["checkpoint"] == 8 and report["updates"] == 8 and report["seed"] == 0
    assert report["max_seconds"] == 3.0 and report["period_s"] == 0.5
    trials = report["trials"]
    assert [t["trial"] for t in trials] == list(range(EPISODES))

    def yes(flag):
        return "yes" if flag else "no"

    for cells, t in zip(table[1:], trials, strict=True):
        fall_time = "-" if t["fall_time_s"] is None else f"{t['fall_time_s']:.2f}"
        assert cells == [
            str(t["trial"]),
            yes(t["reached_goal"]),
            str(t["dangerous_attempts"]),
            yes(t["fell"]),
            fall_time,
            str(t["actions"]),
            f"{t['final_distance']:.3f}",
            f"{t['return']:.4f}",
            t["end"],
        ]
        assert 1 <= t["actions"] <= 6
        # the low level's safeguard counts moves past an Eq. 15 threshold; each action is one
        assert 0 <= t["dangerous_attempts"] <= t["actions"]
        assert np.isfinite(t["return"]) and t["final_distance"] > 0
        # a fresh goal on the 20 m square around the start (near the origin), >= 1 m away
        assert all(abs(v) <= 10.5 for v in t["goal"]) and t["start_distance"] >= 1.0
        if t["fell"]:
            assert t["end"] == "fell" and not t["reached_goal"]
            # falls are detected at the end of a 0.5 s command period
            assert t["fall_time_s"] == t["actions"] * 0.5
        else:
            assert t["fall_time_s"] is None
            assert t["end"] in ("goal", "time limit", "cut")
            assert t["end"] != "cut" or t["actions"] == 6
    assert any(t["fell"] for t in trials), "the untrained tiny policy is expected to fall"
    # four different goals: each trial gets its own
    assert len({tuple(t["goal"]) for t in trials}) == EPISODES

    s = report["summary"]
    falls = [t for t in trials if t["fell"]]
    assert s["trials"] == EPISODES and s["falls"] == len(falls)
    assert s["goals"] == sum(t["reached_goal"] for t in trials)
    assert s["actions_before_fall_mean"] == pytest.approx(np.mean([t["actions"] for t in falls]))
    assert s["return_mean"] == pytest.approx(np.mean([t["return"] for t in trials]))
    line = summary_of(stdout)
    assert f"goal rate {s['goal_rate']:.2f} ({s['goals']}/{EPISODES})" in line
    assert f"fell {s['falls']}/{EPISODES}" in line
    assert f"mean actions before fall {s['actions_before_fall_mean']:.2f}" in line
    assert f"mean reward {s['return_mean']:.4f}" in line
    bands = report["by_goal_bearing"]
    assert bands == evaluation.by_goal_bearing(trials)
    assert sum(b["trials"] for b in bands) == EPISODES
    assert sum(b["falls"] for b in bands) == s["falls"]
    assert evaluation.format_bearings(bands) in stdout.splitlines()

    # a progress line after each one-action segment until every trial has ended
    assert re.search(r"^compiled in \d+\.\d s$", stdout, re.M)
    progress = re.findall(r"^  (\d+)/6 actions: (\d+)/4 trials ended \(\d+ s\)$", stdout, re.M)
    lengths = [t["actions"] for t in trials]
    assert [(int(a), int(e)) for a, e in progress] == [
        (k, sum(n <= k for n in lengths)) for k in range(1, max(lengths))
    ]


def test_gait_benchmark_replays_the_cli_trials(evaluated, runs, tmp_path):
    """benchmarks/low_level_gait.py runs the evaluation's rollout one env step a call, in this
    process, and reads the ends itself: every trial must end as the CLI's did, at the same
    time."""
    from benchmarks import low_level_gait

    out = tmp_path / "gait.json"
    argv = ["--run-dir", str(runs["a"]), "--trials", str(EPISODES), "--max-seconds", "3"]
    assert (
        low_level_gait.main([*argv, "--seed", "0", "--goal-distance", "0", "--json", str(out)]) == 0
    )
    gait = json.loads(out.read_text())["trials"]
    cli = evaluated["report"]["trials"]
    assert [g["end"] for g in gait] == [
        {"fell": "fell", "goal": "goal"}.get(c["end"], "open") for c in cli
    ]
    for g, c in zip(gait, cli, strict=True):
        if g["end"] != "open":
            assert g["time_s"] == pytest.approx(c["time_s"])
    assert any(g["end"] == "fell" for g in gait)  # the untrained tiny policy falls within 3 s


def test_step_loads_that_checkpoint(evaluated, runs, tmp_path):
    result = evaluate_cli(
        "--run-dir", str(runs["a"]), *TRIAL_ARGS, "--step", "4", "--json", str(tmp_path / "e.json")
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "checkpoint 4 (4 updates)" in result.stdout
    report = json.loads((tmp_path / "e.json").read_text())
    assert report["checkpoint"] == 4 and report["updates"] == 4
    # the same seed draws the same start poses and goals, whatever the checkpoint
    assert [t["goal"] for t in report["trials"]] == [
        t["goal"] for t in evaluated["report"]["trials"]
    ]


def test_plots_are_png_files(evaluated):
    from PIL import Image

    written = [p.split("/")[-1] for p in evaluated["report"]["plots"]]
    assert written == ["trials.png", "training.png", "reward_terms.png"]
    for name in written:
        path = evaluated["plots"] / name
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        assert path.stat().st_size > 10_000
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            assert image.width >= 600 and image.height >= 500
            low, high = image.convert("L").getextrema()
            assert high - low > 100  # something is drawn on it


# --- one-line errors ---------------------------------------------------------------------------


@pytest.fixture
def run_copy(runs, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(runs["a"], copy)
    return copy


def _truncate_data_files(run):
    chunks = [
        p for p in (run / "checkpoints" / "8").rglob("*") if p.is_file() and p.parent.name == "d"
    ]
    assert chunks
    for path in chunks:
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _edit_config(run, **sections):
    path = run / "config.yaml"
    saved = yaml.safe_load(path.read_text())
    for dotted, value in sections.items():
        section, _, key = dotted.partition("__")
        if key:
            saved[section][key] = value
        else:
            saved[section] = value
    path.write_text(yaml.safe_dump(saved, sort_keys=False))


def test_missing_run_folder(tmp_path):
    result = evaluate_cli("--run-dir", str(tmp_path / "nope"), *TRIAL_ARGS)
    assert_one_line_error(result, f"run folder {tmp_path / 'nope'} not found")


def test_empty_checkpoints_folder(run_copy):
    for step in (run_copy / "checkpoints").iterdir():
        shutil.rmtree(step)
    result = evaluate_cli("--run-dir", str(run_copy), *TRIAL_ARGS)
    assert_one_line_error(result, f"no checkpoints in {run_copy / 'checkpoints'}")


def test_missing_step_lists_the_available_ones(runs):
    result = evaluate_cli("--run-dir", str(runs["a"]), *TRIAL_ARGS, "--step", "5")
    message = assert_one_line_error(result, "checkpoint step 5 not found")
    assert message.endswith("(available: 4, 8)")


def test_corrupt_checkpoint(run_copy):
    _truncate_data_files(run_copy)
    result = evaluate_cli("--run-dir", str(run_copy), *TRIAL_ARGS)
    assert_one_line_error(result, f"checkpoint 8 in {run_copy / 'checkpoints'} cannot be restored")


def test_config_that_no_longer_fits_the_checkpoint(run_copy):
    _edit_config(run_copy, agent__hidden=[16, 16])
    result = evaluate_cli("--run-dir", str(run_copy), *TRIAL_ARGS)
    message = assert_one_line_error(result, "checkpoint 8 in")
    assert "cannot be restored" in message and "in it but" in message


def test_a_config_edited_to_another_phase_does_not_fit_the_checkpoint(run_copy):
    # the high level's state and one-hot actions give the network other input widths
    _edit_config(run_copy, phase="high_level")
    result = evaluate_cli("--run-dir", str(run_copy), *TRIAL_ARGS)
    message = assert_one_line_error(result, "checkpoint 8 in")
    assert "cannot be restored" in message


@pytest.mark.parametrize(
    ("extra", "starts"),
    [
        (("--video-trial", "4"), "--video-trial 4 is out of range"),
        (("--max-seconds", "0"), "argument --max-seconds: must be a positive number"),
    ],
)
def test_flag_errors(runs, extra, starts):
    result = evaluate_cli("--run-dir", str(runs["a"]), *TRIAL_ARGS, *extra)
    assert_one_line_error(result, starts)


# --- video -------------------------------------------------------------------------------------


def test_video_writes_the_trial_as_mp4(evaluated, runs, tmp_path):
    import imageio_ffmpeg

    video, report_path = tmp_path / "trial.mp4", tmp_path / "e.json"
    args = ("--run-dir", str(runs["a"]), *TRIAL_ARGS, "--video", str(video))
    args += ("--video-trial", "1", "--json", str(report_path))
    # The automatic choice first (OSMesa on a CPU); where it cannot render, EGL, which Mesa
    # also provides without a GPU. Skipped only when neither can make a GL context.
    failures = []
    for gl in (None, "egl"):
        result = evaluate_cli(*args, env_changes={"MUJOCO_GL": gl})
        if result.returncode == 2 and "cannot create the OpenGL context" in result.stderr:
            # one line: no traceback from the failed context's __del__ under it
            assert result.stderr.strip().count("\n") == 0, result.stderr
            failures.append(result.stderr.strip())
            continue
        break
    else:
        pytest.skip("no OpenGL backend for offscreen rendering here: " + " | ".join(failures))
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(report_path.read_text())
    info = report["video"]
    frames_per_action = round(info["fps"] * report["period_s"])
    assert info["fps"] == 40.0 and frames_per_action == 20
    assert info["trial"] == 1
    assert info["frames"] == 1 + report["trials"][1]["actions"] * frames_per_action
    assert video.stat().st_size > 10_000
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert frames == info["frames"]
    assert f"MUJOCO_GL={info['mujoco_gl']}" in result.stdout
    # rendering changes nothing in the trials
    assert table_of(result.stdout) == table_of(evaluated["result"].stdout)


# --- pure pieces -------------------------------------------------------------------------------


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


# --- LowLevelEnv.step_traced -------------------------------------------------------------------


def test_step_traced_is_step_plus_the_poses_in_between(low_env):
    env = low_env.env
    state = low_env.reset(jax.random.split(jax.random.PRNGKey(7), low_env.batch))
    # every walking joint told to increase, so the robot moves during the step
    code = jnp.uint32(sum(1 << (2 * i) for i in range(15)))
    action = jnp.full(low_env.batch, code)
    traced = jax.jit(jax.vmap(lambda s, a: env.step_traced(s, a, 50)))
    after, trace = traced(state, action)
    plain = low_env.step(state, action)
    same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b, equal_nan=True)), after, plain)
    assert all(jax.tree.leaves(same)), "step_traced's state must be step's"
    assert trace.shape == (low_env.batch, 2, env.mjx_model.nq)
    ongoing = ~np.asarray(plain.done)
    assert ongoing.any()
    # the last pose is the one the step reached (before any auto-reset), the first one differs
    np.testing.assert_array_equal(
        np.asarray(trace[:, -1])[ongoing], np.asarray(plain.data.qpos)[ongoing]
    )
    assert np.all(np.abs(np.asarray(trace[:, 0] - trace[:, 1])).max(axis=-1) > 1e-4)
    for bad in (3, 0, 101):
        with pytest.raises(ValueError, match="must divide"):
            env.step_traced(state, action, bad)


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
