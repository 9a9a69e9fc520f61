"""The PPO baseline (issue 31): Brax's PPO on the low-level env, its adapter, training and trials.

Needs the optional extra (``pip install -e ".[baselines]"``); without Brax the file is skipped.
Everything runs on the walk config (``configs/low_level_walk.yaml``: 50 Hz, stand offsets,
body frame), which is what PPO trains on. Compiles are the cost here, so the file keeps to five
MJX programs: the adapter check (one program), Brax's reset and training epoch (one tiny run of
2 epochs, shared by the training and evaluation tests), and the evaluation's two.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from mjxwalk import actions, render
from mjxwalk import config as config_lib
from mjxwalk.baselines import continuous, evaluate_ppo, ppo
from mjxwalk.baselines import settings as settings_lib
from mjxwalk.cli import run_main
from mjxwalk.env import observe, reward
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.evaluation import report as report_lib
from mjxwalk.evaluation import rollout as rollout_lib
from mjxwalk.evaluation import run as eval_run

from .conftest import REPO

pytest.importorskip("brax")

# isort: split
from brax.training.agents.ppo import checkpoint as brax_ppo_checkpoint  # noqa: E402
from brax.training.agents.ppo import train as ppo_train  # noqa: E402

from mjxwalk.baselines import policy as policy_lib  # noqa: E402
from mjxwalk.baselines import training  # noqa: E402
from mjxwalk.baselines.brax_env import BraxLowLevelEnv, wrap_for_training  # noqa: E402

WALK = REPO / "configs" / "low_level_walk.yaml"
#: A PPO run of 2 epochs of one training step: 2 envs x unrolls of 2 x 2 minibatches of 2
#: unrolls = 8 env steps and 2 gradient steps a training step; 8-wide networks.
TINY_PPO = [
    "--set",
    "ppo.num_envs=2",
    "--set",
    "ppo.unroll_length=2",
    "--set",
    "ppo.batch_size=2",
    "--set",
    "ppo.num_minibatches=2",
    "--set",
    "ppo.num_updates_per_batch=1",
    "--set",
    "ppo.epoch_training_steps=1",
    "--set",
    "ppo.num_timesteps=16",
    "--set",
    "ppo.policy_hidden=[8, 8]",
    "--set",
    "ppo.value_hidden=[8, 8]",
    "--set",
    "ppo.episode_metrics=false",  # Brax's logger's host callback would keep it out of the cache
]
EPISODES = 3
#: mjxwalk.evaluate's report keys, as it writes them for a run without --push.
REPORT_KEYS = {
    "run_dir",
    "checkpoint",
    "updates",
    "phase",
    "train_seed",
    "seed",
    "episodes",
    "max_seconds",
    "period_s",
    "safe_mode",
    "goal_distance",
    "goal_sight",
    "trials",
    "summary",
    "by_goal_bearing",
    "push",
    "push_seconds",
    "push_gap_seconds",
    "plots",
    "video",
}


@pytest.fixture(scope="module")
def walk():
    cfg = config_lib.resolve(config_lib.load(WALK), "cpu")
    low = LowLevelEnv(cfg)
    return low, continuous.ContinuousLowLevel(low)


# --- the adapter ---------------------------------------------------------------------------


def test_directions_clip_to_the_unit_box_and_read_non_finite_as_keep():
    got = continuous.ContinuousLowLevel.directions(
        jnp.array([0.5, -0.25, 2.0, -3.0, jnp.nan, jnp.inf, 1.0, -1.0, 0.0] + [0.0] * 6)
    )
    assert np.asarray(got).tolist() == [0.5, -0.25, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0] + [0.0] * 7


def test_a_fractional_action_sets_the_stand_pose_plus_its_share_of_the_offset(walk):
    low, env = walk
    t = low.tables
    data = jax.eval_shape(low.reset, jax.random.PRNGKey(0)).data
    data = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), data)
    action = np.linspace(-1.5, 1.5, 15).astype(np.float32)  # the ends clip to -1 and 1
    ctrl = np.asarray(low.command(data, env.directions(action)))
    lo, hi = t.walking_range[:, 0], t.walking_range[:, 1]
    want = np.clip(
        t.stand_ctrl[t.walking_actuators] + np.clip(action, -1, 1) * 0.1 * (hi - lo), lo, hi
    )
    np.testing.assert_allclose(ctrl[t.walking_actuators], want, rtol=0, atol=2e-6)
    np.testing.assert_array_equal(ctrl[t.held_actuators], t.stand_ctrl[t.held_actuators])


@pytest.fixture(scope="module")
def stepped(walk):
    """Three envs reset and stepped once both ways: by the discrete codes (all +, all -, and
    +, -, keep in turn) and, through Brax's adapter, by the same directions as real numbers."""
    low, env = walk
    brax_env = BraxLowLevelEnv(env)
    keys = jax.random.split(jax.random.PRNGKey(7), 3)
    values = jnp.array([[1] * 15, [-1] * 15, [1, -1, 0] * 5])
    codes = actions.encode(values)

    @jax.jit
    def both(keys, codes, directions):
        first = jax.vmap(low.reset)(keys)
        brax_first = jax.vmap(brax_env.reset)(keys)
        return (
            first,
            jax.vmap(low.step)(first, codes),
            brax_first,
            jax.vmap(brax_env.step)(brax_first, directions),
        )

    return (low, env, values, *both(keys, codes, values.astype(jnp.float32)))


def _scaled(env, obs) -> np.ndarray:
    return np.clip(np.asarray(obs) * env.observation_scale(), -observe.OBS_CLIP, observe.OBS_CLIP)


def test_the_adapter_resets_to_the_low_level_envs_state(stepped):
    low, env, _, first, _, brax_first, _ = stepped
    assert jax.tree.all(jax.tree.map(np.array_equal, brax_first.pipeline_state, first))
    np.testing.assert_array_equal(np.asarray(brax_first.obs), _scaled(env, first.obs))
    assert np.asarray(brax_first.done).tolist() == [0.0] * 3


def test_a_unit_action_steps_exactly_as_its_discrete_code(stepped):
    """Same state, same joint targets: the whole env state after the step (physics, reward
    terms, history, ends) is bit for bit the discrete step's, and so are the observation and
    reward the learner sees."""
    low, env, values, _, discrete, _, brax_step = stepped
    inner = brax_step.pipeline_state
    assert jax.tree.all(jax.tree.map(np.array_equal, inner, discrete))
    np.testing.assert_array_equal(np.asarray(brax_step.obs), _scaled(env, discrete.obs))
    np.testing.assert_array_equal(np.asarray(brax_step.reward), np.asarray(discrete.reward))
    assert np.asarray(brax_step.done).tolist() == np.asarray(discrete.done, np.float32).tolist()
    # the targets are the stand pose plus or minus 10% of each range, clipped to it
    t = low.tables
    lo, hi = t.walking_range[:, 0], t.walking_range[:, 1]
    want = np.clip(t.stand_ctrl[t.walking_actuators] + values * 0.1 * (hi - lo), lo, hi)
    got = np.asarray(inner.data.ctrl)[:, t.walking_actuators]
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-6)
    assert np.asarray(inner.history[:, 0]).tolist() == np.asarray(values, np.float32).tolist()
    # the reward is the env's scaled reward: Eq. 10-16 and progress (at most 60 + 6 x 15 + 150
    # = 300), or -300 after a fall, times 0.25 / 300
    assert low.config.reward.max_total == 300.0
    terms = sum(
        np.asarray(inner.metrics[f"reward/{k}"]) for k in reward.term_names(low.config.reward)
    )
    total = np.where(np.asarray(inner.info.fell), -300.0, terms)
    np.testing.assert_allclose(np.asarray(brax_step.reward), total * 0.25 / 300.0, rtol=1e-5)
    info = brax_step.info
    assert np.asarray(info["episode_metrics"]["length"]).tolist() == [1.0] * 3
    np.testing.assert_array_equal(info["truncation"], np.asarray(inner.truncated, np.float32))


# --- training ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """The tiny PPO run through the CLI in this process: 2 epochs of one training step."""
    root = tmp_path_factory.mktemp("ppo") / "run"
    assert ppo.main(["--config", str(WALK), "--run-dir", str(root), "--seed", "3", *TINY_PPO]) == 0
    return root


def test_a_few_iterations_train_and_save_the_policy_normaliser_and_config(ppo_run, walk):
    _, env = walk
    saved = yaml.safe_load((ppo_run / "config.yaml").read_text())
    assert (saved["phase"], saved["seed"], saved["env"]["num_envs"]) == ("low_level", 3, 2)
    assert saved["env"]["command_base"] == "stand"
    settings = yaml.safe_load((ppo_run / "ppo.yaml").read_text())
    assert (settings["num_envs"], settings["unroll_length"], settings["policy_hidden"]) == (
        2,
        2,
        [8, 8],
    )
    epochs = [json.loads(line) for line in (ppo_run / "metrics.jsonl").read_text().splitlines()]
    assert [(e["epoch"], e["env_steps"], e["updates"]) for e in epochs] == [(1, 8, 2), (2, 16, 4)]
    assert all(np.isfinite(e["losses"]["total_loss"]) for e in epochs)
    (record,) = policy_lib.saved_records(ppo_run)
    assert (record["env_steps"], record["updates"], record["why"]) == (
        16,
        4,
        "num_timesteps reached",
    )
    restored = policy_lib.load(ppo_run, env)
    # the observation normaliser has seen every observation of the 2 batches of 8
    assert int(restored.params[0].count) == 16
    # Brax's own initial parameters for the run's seed and settings (num_timesteps 0 returns
    # them untrained): the 4 gradient steps moved every policy layer
    _, initial, _ = ppo_train.train(
        environment=BraxLowLevelEnv(env),
        wrap_env_fn=wrap_for_training,
        episode_length=env.max_steps,
        num_timesteps=0,
        num_envs=2,
        batch_size=2,
        num_minibatches=2,
        normalize_observations=True,
        network_factory=policy_lib.network_factory(settings_lib.from_dict(settings)),
        seed=3,
    )
    before, after = (jax.tree.leaves(p[1]) for p in (initial, restored.params))
    assert len(before) == len(after) == 6  # 3 dense layers' kernels and biases
    assert all(
        b.shape == a.shape and not np.array_equal(b, a) for b, a in zip(before, after, strict=True)
    )


def test_the_mean_action_is_brax_s_own_deterministic_policy(ppo_run, walk):
    """The actor's action equals what Brax's own loader makes of the saved folder."""
    _, env = walk
    restored = policy_lib.load(ppo_run, env)
    obs = jax.random.normal(jax.random.PRNGKey(1), (4, env.observation_size)) * 3.0
    ours = np.asarray(restored.actor.mean_action(restored.params, obs))
    brax_policy = brax_ppo_checkpoint.load_policy(policy_lib.policy_dir(ppo_run, 16))
    theirs, _ = brax_policy(jax.vmap(env.network_input)(obs), jax.random.PRNGKey(9))
    np.testing.assert_array_equal(ours, np.asarray(theirs))
    assert ours.shape == (4, 15) and np.all(np.abs(ours) <= 1.0)  # tanh saturates to 1 in f32


def test_compile_time_is_the_union_of_its_nested_spans(monkeypatch):
    spans = [(10.0, 20.0), (12.0, 15.0), (18.0, 25.0), (30.0, 31.0), (40.0, 50.0)]
    monkeypatch.setattr(training.CompileClock, "spans", spans)
    # [11, 45]: 11-25 (three overlapping spans) + 30-31 + 40-45
    assert training.CompileClock.seconds(11.0, 45.0) == 14.0 + 1.0 + 5.0
    assert training.CompileClock.seconds(26.0, 29.0) == 0.0


def test_the_budget_counts_training_less_compiling_and_saves_at_the_marks(monkeypatch, tmp_path):
    """Brax's epoch timing less JAX's compile spans: epochs of 50, 30 and 30 s with 41, 2 and
    0 s of compiling in them train 9, 37 and 67 s; the 0.5 min mark saves after the second, the
    60 s budget stops after the third."""
    monkeypatch.setattr(
        training.CompileClock, "spans", [(101.0, 140.0), (110.0, 120.0), (150.0, 155.0)]
    )
    saves = []
    monkeypatch.setattr(policy_lib, "save", lambda root, params, *a: saves.append((params, a[-1])))
    times = iter([100.0, 152.0, 153.0, 190.0, 191.0, 220.0])
    tiny = settings_lib.from_dict({}, [a for a in TINY_PPO if a.startswith("ppo.")])
    metrics = training.metrics_log.JsonlWriter(tmp_path / "metrics.jsonl")
    monitor = training.Monitor(
        root=tmp_path,
        ppo=tiny,
        observation_size=247,
        budget_s=60.0,
        marks_s=(30.0,),
        metrics=metrics,
        log=lambda *a, **k: None,
        clock=lambda: next(times),
    )
    monitor.policy_params(0, None, "p0")
    for steps, walltime in ((8, 50.0), (16, 80.0)):
        monitor.policy_params(steps, None, f"p{steps}")
        monitor.progress(steps, {"training/walltime": walltime, "training/total_loss": 1.0})
    monitor.policy_params(24, None, "p24")
    with pytest.raises(training.Stop):
        monitor.progress(24, {"training/walltime": 110.0})
    metrics.close()
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [(x["train_seconds"], x["compile_seconds"], x["updates"]) for x in lines] == [
        (9.0, 41.0, 2),
        (37.0, 2.0, 4),
        (67.0, 0.0, 6),
    ]
    assert [(p, r["env_steps"], r["updates"], r["why"]) for p, r in saves] == [
        ("p16", 16, 4, "0.5 min mark"),
        ("p24", 24, 6, "budget reached"),
    ]
    assert monitor.stopped_by == "budget reached"


# --- evaluation -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def evaluated(ppo_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo_eval") / "eval.json"
    argv = ["--run-dir", str(ppo_run), "--episodes", str(EPISODES), "--seed", "0"]
    argv += ["--goal-distance", "5", "--max-seconds", "0.06", "--json", str(out)]
    assert evaluate_ppo.main(argv) == 0
    return json.loads(out.read_text())


def test_the_evaluation_writes_mjxwalk_evaluates_json_keys(evaluated):
    assert set(evaluated) == REPORT_KEYS
    assert (evaluated["checkpoint"], evaluated["updates"], evaluated["episodes"]) == (16, 4, 3)
    assert (evaluated["phase"], evaluated["train_seed"], evaluated["push"]) == ("low_level", 3, 0.0)
    assert (evaluated["goal_distance"], evaluated["max_seconds"]) == (5.0, pytest.approx(0.06))
    # a Q-learner's rows (a uint32 first action) have the same keys, and so its summary
    n = EPISODES
    fake = {
        "steps": np.full(n, 3),
        "fell": np.zeros(n, bool),
        "reached_goal": np.zeros(n, bool),
        "invalid": np.zeros(n, bool),
        "truncated": np.zeros(n, bool),
        "dangerous": np.zeros(n, int),
        "distance": np.full(n, 5.0),
        "total_return": np.zeros(n),
        "goal": np.zeros((n, 2)),
        "start_distance": np.full(n, 5.0),
        "first_action": np.zeros(n, np.uint32),
    }
    q_rows = report_lib.trial_rows(fake, 0.02)
    assert [set(r) for r in evaluated["trials"]] == [set(r) for r in q_rows]
    assert set(evaluated["summary"]) == set(report_lib.summarise(q_rows))
    assert [r["end"] for r in evaluated["trials"]] == ["cut"] * n  # 3 actions, no fall yet


def test_the_trials_start_as_the_q_learners_and_act_with_the_mean_action(evaluated, ppo_run, walk):
    """The same start states and goals as ``mjxwalk.evaluate`` draws from ``--seed 0`` (the
    rollout's own start), and each trial's first action is the policy's mean action there."""
    cfg = eval_run.with_goal_distance(eval_run.load_config(ppo_run, "cpu"), 5.0)
    env = continuous.ContinuousLowLevel(LowLevelEnv(cfg))
    restored = policy_lib.load(ppo_run, env)
    # the evaluation's own rollout (the same trials, steps and frames: its compiled start)
    every = render.frame_interval(env.substeps, env.dt)
    rollout = rollout_lib.make_rollout(restored.actor, EPISODES, 3, every)
    carry = jax.jit(rollout.start)(jax.random.PRNGKey(0), jnp.int32(0))
    assert [t["goal"] for t in evaluated["trials"]] == np.asarray(carry["goal"]).tolist()
    np.testing.assert_allclose([t["start_distance"] for t in evaluated["trials"]], 5.0, atol=1e-5)
    first = np.asarray(restored.actor.mean_action(restored.params, carry["state"].obs))
    # float32 rounding apart: the rollout's program and this one fuse the network differently,
    # and on some processors (a 2-core AMD EPYC) a few of the 15 x 4 values then differ in the
    # last bit; a sampled action would differ by the policy's spread, about 0.5
    recorded = np.asarray([t["first_action"] for t in evaluated["trials"]], np.float32)
    np.testing.assert_allclose(recorded, first, rtol=1e-6, atol=1e-7)
    # a Q-learner's evaluation resets the same env from the same keys: the same starts
    assert env.reset.__func__ is continuous.ContinuousLowLevel.reset
    assert restored.actor.env.low.reset.__func__ is LowLevelEnv.reset


# --- bad input --------------------------------------------------------------------------------


def _one_line_error(capsys, main, argv) -> str:
    with pytest.raises(SystemExit) as exit_info:
        run_main(lambda: main(argv), "prog")
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err.removeprefix("prog: error: ")


@pytest.mark.parametrize(
    ("extra", "starts"),
    [
        (["--set", "ppo.num_envs=3"], "ppo.batch_size x ppo.num_minibatches must be a multiple"),
        (["--set", "ppo.nope=1"], "unknown key ppo.nope"),
        (["--set", "ppo.discounting=1.5"], "ppo.discounting must be in (0, 1]"),
        (["--set", "env.command_base=measured"], "the continuous-action baseline needs"),
        (["--minutes", "0"], "argument --minutes: must be a positive number of minutes"),
        (["--minutes", "10", "--save-minutes", "5,10"], "--save-minutes must be below"),
        (["--save-minutes", "a,b"], "argument --save-minutes: must be positive minutes"),
    ],
)
def test_bad_training_input_is_one_line(capsys, tmp_path, extra, starts):
    run = tmp_path / "run"
    message = _one_line_error(
        capsys, ppo.main, ["--config", str(WALK), "--run-dir", str(run), *extra]
    )
    assert message.startswith(starts), message
    assert not run.exists()


def test_a_high_level_config_is_refused(capsys, tmp_path):
    argv = ["--config", str(REPO / "configs" / "high_level.yaml"), "--run-dir", str(tmp_path / "r")]
    assert _one_line_error(capsys, ppo.main, argv) == (
        "the continuous-action baseline needs phase: low_level, got high_level"
    )


def test_a_used_run_folder_is_never_overwritten(capsys, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "keep.txt").write_text("mine")
    message = _one_line_error(capsys, ppo.main, ["--config", str(WALK), "--run-dir", str(run)])
    assert message == (
        f"run folder {run} already exists; pass --overwrite to start afresh there (the old one"
        " is moved aside, never deleted)"
    )
    assert [p.name for p in run.iterdir()] == ["keep.txt"]


def test_bad_evaluation_input_is_one_line(capsys, tmp_path, ppo_run):
    missing = tmp_path / "missing"
    assert _one_line_error(capsys, evaluate_ppo.main, ["--run-dir", str(missing)]) == (
        f"run folder {missing} not found"
    )
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "config.yaml").write_text((ppo_run / "config.yaml").read_text())
    assert _one_line_error(capsys, evaluate_ppo.main, ["--run-dir", str(bare)]) == (
        f"no PPO policy in {bare} (no policies.jsonl)"
    )
    message = _one_line_error(capsys, evaluate_ppo.main, ["--run-dir", str(ppo_run), "--step", "5"])
    assert message == f"no policy after 5 env steps in {ppo_run} (available: 16)"
