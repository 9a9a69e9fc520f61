"""The evaluation CLI (``python -m mjxwalk.evaluate``) on the tiny trained run,
``LowLevelEnv.step_traced``, the plots and the video it writes (its pure pieces:
``test_evaluation_pieces.py``).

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

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from mjxwalk import evaluation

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
    assert report["goal_distance"] is None and report["goal_sight"] is None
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
