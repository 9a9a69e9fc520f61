"""The trainer: the CLI end to end, exact resume, stop signals, guards and counters."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from mjxwalk import actions
from mjxwalk import config as config_lib
from mjxwalk import trainer as trainer_lib
from mjxwalk.agent.spaces import base3_index
from mjxwalk.checkpoint import Checkpoints, restore_state, save_state
from mjxwalk.metrics_log import read_jsonl

from .conftest import REPO, TINY_CONFIG, run_python


@pytest.fixture(scope="session")
def tiny_trainer(low_env):
    return trainer_lib.make_train(low_env.env.config, low_env.env)


@pytest.fixture(scope="session")
def abstract_state(tiny_trainer, tiny_config):
    return jax.eval_shape(tiny_trainer.init, jax.random.PRNGKey(tiny_config.seed))


def restore(run_dir, abstract, trainer, step=None):
    with Checkpoints(run_dir / "checkpoints", read_only=True) as ckpts:
        return restore_state(ckpts, abstract, trainer, trainer.cfg, step)


def test_cli_run_writes_metrics_episodes_config_and_checkpoints(
    runs, tiny_trainer, abstract_state, tiny_config
):
    run = runs["a"]
    assert "budget reached: 8 updates, 16 env steps" in runs["out_a"].stdout
    assert "compiled in" in runs["out_a"].stdout
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved == config_lib.to_dict(tiny_config)
    metrics = read_jsonl(run / "metrics.jsonl")
    assert [m["update"] for m in metrics] == [4, 8]
    assert [m["env_steps"] for m in metrics] == [8, 16]
    for m in metrics:
        for key in ("loss", "q_mean", "reward_mean", "updates_per_s", "env_steps_per_s"):
            assert np.isfinite(m[key]), key
        for term in ("time", "distance", "angle", "gradual", "stability", "joint_angle"):
            assert np.isfinite(m[f"reward/{term}"])
        # at most one new action per agent step (the map holds float32 fractions)
        taken = round(m["action_coverage"] * actions.NUM_ACTIONS)
        assert 1 <= taken <= m["env_steps"]
        assert m["skipped_updates"] == 0
        # no finished episode means null, never a made-up number
        if m["episodes_chunk"] == 0:
            assert m["episode_return_mean"] is None and m["goal_rate"] is None
    episodes = read_jsonl(run / "episodes.jsonl")
    assert len(episodes) == metrics[-1]["episodes"]
    for e in episodes:
        assert e["actions"] >= 1 and np.isfinite(e["return"]) and np.isfinite(e["final_distance"])
        assert e["fell"] or e["reached_goal"] or e["truncated"]
    assert any((run / "tb").iterdir())
    assert sorted(int(p.name) for p in (run / "checkpoints").iterdir()) == [4, 8]

    final = restore(run, abstract_state, tiny_trainer)
    assert int(final.updates) == 8 and trainer_lib.u64_value(final.env_steps) == 16
    initial = jax.jit(tiny_trainer.init)(jax.random.PRNGKey(tiny_config.seed))
    moved = jax.tree.map(lambda x, y: bool(jnp.any(x != y)), final.params, initial.params)
    assert all(jax.tree.leaves(moved))
    # the acting copy was refreshed at update 8 (acting_refresh: 2)
    same = jax.tree.map(lambda x, y: bool(jnp.all(x == y)), final.acting_params, final.params)
    assert all(jax.tree.leaves(same))


def test_resume_continues_exactly(runs, tiny_trainer, abstract_state):
    """4 updates, stop, resume for 4 more: the same state, bit for bit, as 8 straight."""
    assert "resumed from checkpoint 4 (4 updates)" in runs["out_b2"].stdout
    straight = restore(runs["a"], abstract_state, tiny_trainer)
    resumed = restore(runs["b"], abstract_state, tiny_trainer)
    for name in ("params", "opt_state", "acting_params", "replay", "key", "coverage"):
        equal = jax.tree.map(
            lambda x, y: bool(jnp.array_equal(x, y, equal_nan=True)),
            getattr(straight, name),
            getattr(resumed, name),
        )
        assert all(jax.tree.leaves(equal)), name
    np.testing.assert_array_equal(straight.env.obs, resumed.env.obs)
    metrics_b = read_jsonl(runs["b"] / "metrics.jsonl")
    assert [m["update"] for m in metrics_b] == [4, 8]


def test_existing_run_folder_is_refused_and_untouched(runs):
    run = runs["a"]
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.rglob("*") if p.is_file()}
    result = run_python("-m", "mjxwalk.train", "--config", str(TINY_CONFIG), "--run-dir", str(run))
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"mjxwalk.train: error: run folder {run} already exists; pass --resume to continue it"
        " or --overwrite to replace it"
    )
    after = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.rglob("*") if p.is_file()}
    assert after == before


def test_resume_refuses_other_changes(runs):
    result = run_python(
        "-m", "mjxwalk.train", "--run-dir", str(runs["b"]), "--resume", "--set", "agent.gamma=0.9"
    )
    assert result.returncode == 2
    assert "--set agent.gamma cannot change on --resume" in result.stderr


def test_sigterm_saves_a_checkpoint_and_exits_0(tmp_path, runs):
    run = tmp_path / "long"
    cmd = [sys.executable, "-m", "mjxwalk.train", "--config", str(TINY_CONFIG)]
    cmd += ["--run-dir", str(run), "--set", "train.total_updates=100000"]
    proc = subprocess.Popen(
        cmd,
        cwd=REPO,
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            metrics = run / "metrics.jsonl"
            if metrics.exists() and metrics.read_text().count("\n") >= 2:
                break
            time.sleep(0.5)
        else:
            pytest.fail("the run wrote no metrics within 600 s")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    assert "stop requested" in out
    last = read_jsonl(run / "metrics.jsonl")[-1]["update"]
    steps = sorted(int(p.name) for p in (run / "checkpoints").iterdir())
    assert steps[-1] == last


def test_non_finite_loss_skips_the_update(tiny_trainer, abstract_state, runs):
    state = restore(runs["a"], abstract_state, tiny_trainer)
    batch = jax.tree.map(lambda x: x[:8], state.replay.storage)
    poisoned = batch.replace(reward=batch.reward.at[3].set(jnp.nan))
    step = jax.jit(tiny_trainer.update_step)
    key = jax.random.PRNGKey(0)
    params, opt, skipped, _ = step(state.params, state.opt_state, state.params, poisoned, key)
    assert bool(skipped)
    same = jax.tree.map(lambda x, y: bool(jnp.array_equal(x, y)), params, state.params)
    assert all(jax.tree.leaves(same))
    params, _, skipped, aux = step(state.params, state.opt_state, state.params, batch, key)
    assert not bool(skipped) and np.isfinite(float(aux["cost"]))
    moved = jax.tree.map(lambda x, y: bool(jnp.any(x != y)), params, state.params)
    assert any(jax.tree.leaves(moved))


def test_truncated_transition_bootstraps_from_the_final_observation(low_env):
    env = low_env.env
    start = low_env.reset(jax.random.split(jax.random.PRNGKey(7), low_env.batch))
    state = start.replace(steps=start.steps.at[1].set(env.max_steps - 1))
    keep = jnp.zeros(low_env.batch, jnp.uint32)
    after = low_env.step(state, keep)
    tr = trainer_lib.make_transition(state, keep, after)
    assert bool(after.truncated[1]) and not bool(tr.terminal[1])
    np.testing.assert_array_equal(tr.next_obs[1], after.final_obs[1])
    assert not np.allclose(tr.next_obs[1], after.obs[1])  # not the next episode's start
    np.testing.assert_array_equal(tr.obs, state.obs)


def test_u64_counter_carries():
    c = jnp.array([0, 2**32 - 1], jnp.uint32)
    c = trainer_lib.add_u64(c, jnp.uint32(1))
    np.testing.assert_array_equal(c, [1, 0])
    c = trainer_lib.add_u64(c, jnp.uint32(4096))
    assert trainer_lib.u64_value(c) == 2**32 + 4096
    big = jnp.array([3, 2**32 - 100], jnp.uint32)
    assert trainer_lib.u64_value(trainer_lib.add_u64(big, jnp.uint32(200))) == 4 * 2**32 + 100


def test_base3_index():
    idx = base3_index
    enc = actions.encode
    assert int(idx(enc(jnp.zeros(15)))) == 0
    assert int(idx(enc(jnp.zeros(15).at[0].set(1.0)))) == 1
    assert int(idx(enc(jnp.zeros(15).at[0].set(-1.0)))) == 2
    assert int(idx(enc(jnp.zeros(15).at[1].set(1.0)))) == 3
    assert int(idx(enc(-jnp.ones(15)))) == 3**15 - 1
    codes = jax.vmap(actions.random_code)(jax.random.split(jax.random.PRNGKey(0), 2000))
    indices = np.asarray(jax.vmap(idx)(codes))
    assert len(np.unique(indices)) == len(np.unique(np.asarray(codes)))


def test_paper_mode_updates_once_per_valid_transition(low_env, runs, abstract_state):
    """``train.mode: paper``: no replay, one update per new transition in arrival order."""
    import dataclasses

    cfg = low_env.env.config
    paper = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, mode="paper"))
    trainer = trainer_lib.make_train(paper, low_env.env)
    replayed = trainer_lib.make_train(cfg, low_env.env)
    state = restore(runs["a"], abstract_state, replayed)
    fresh = jax.tree.map(lambda x: x[: low_env.batch], state.replay.storage)
    valid = jnp.array([True, False, True, True])
    learn = jax.jit(trainer._learn)
    after, sums = learn(state, fresh, valid, jax.random.PRNGKey(1))
    assert int(sums["updates"]) == 3 and int(after.updates) == int(state.updates) + 3
    # the same three single-transition updates, one after the other, by hand
    params, opt = state.params, state.opt_state
    keys = jax.random.split(jax.random.PRNGKey(1), low_env.batch)
    step = jax.jit(trainer.update_step)
    for i in (0, 2, 3):
        one = jax.tree.map(lambda x, i=i: x[i : i + 1], fresh)
        params, opt, skipped, _ = step(params, opt, params, one, keys[i])
        assert not bool(skipped)
    close = jax.tree.map(lambda x, y: bool(jnp.allclose(x, y, atol=1e-6)), after.params, params)
    assert all(jax.tree.leaves(close))


def test_lean_checkpoint_restores_an_empty_memory_and_fresh_episodes(tmp_path, low_env, runs):
    import dataclasses

    cfg = low_env.env.config
    lean_cfg = dataclasses.replace(
        cfg, train=dataclasses.replace(cfg.train, save_replay=False, save_env_state=False)
    )
    trainer = trainer_lib.make_train(lean_cfg, low_env.env)
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    full = restore(runs["a"], abstract, trainer_lib.make_train(cfg, low_env.env))
    with Checkpoints(tmp_path / "ckpt") as ckpts:
        save_state(ckpts, full, lean_cfg)
    with Checkpoints(tmp_path / "ckpt", read_only=True) as ckpts:
        back = restore_state(ckpts, abstract, trainer, lean_cfg)
    assert int(back.replay.size) == 0 and int(full.replay.size) > 0
    # fresh episodes in place of the saved ones
    assert np.all(np.asarray(back.env.steps) == 0) and np.any(np.asarray(full.env.steps) > 0)
    same = jax.tree.map(lambda x, y: bool(jnp.array_equal(x, y)), back.params, full.params)
    assert all(jax.tree.leaves(same))
    assert int(back.updates) == int(full.updates)


def test_shaped_transitions_are_flagged_in_the_memory(low_env):
    """With shaping per step at 0.5, a transition is flagged exactly when its action is the
    demonstration's; the others came from epsilon-greedy (random codes, or the greedy one)."""
    from mjxwalk.agent import replay
    from mjxwalk.shaping.explorer import Shaping

    cfg = low_env.env.config
    demo_code = actions.encode(jnp.array([1, -1, 0] * 5))
    shaping = Shaping(
        codes=jnp.full((1, 100), demo_code, jnp.uint32),
        goals=jnp.zeros((1, 2), jnp.float32),
        probability=0.5,
        per="step",
    )
    trainer = trainer_lib.make_train(cfg, low_env.env, shaping=shaping)
    params = trainer.network.init(
        jax.random.PRNGKey(0),
        jnp.zeros(low_env.env.observation_size),
        jnp.zeros(actions.NUM_JOINTS),
    )
    example = jax.tree.map(
        lambda x: x[0],
        trainer_lib.Transition(
            obs=jnp.zeros((1, low_env.env.observation_size)),
            action=jnp.zeros(1, jnp.uint32),
            reward=jnp.zeros(1),
            next_obs=jnp.zeros((1, low_env.env.observation_size)),
            terminal=jnp.zeros(1, bool),
            shaped=jnp.zeros(1, bool),
        ),
    )
    memory = replay.init_grouped(example, 64, 1)
    act = jax.jit(trainer.act)
    add = jax.jit(replay.add_grouped)
    state = low_env.reset(jax.random.split(jax.random.PRNGKey(1), low_env.batch))
    greedy_equal = []
    for i in range(4):
        acted = act(params, state, jax.random.PRNGKey(10 + i), jnp.int32(0))
        after = low_env.step(state, acted.action)
        memory = add(
            memory,
            trainer_lib.make_transition(state, acted.action, after, acted.shaped),
            ~after.invalid,
        )
        greedy = trainer.greedy(params, state.obs, jax.random.split(jax.random.PRNGKey(10 + i))[0])[
            0
        ]
        greedy_equal.append(np.asarray(acted.shaped & (greedy == demo_code)))
        np.testing.assert_array_equal(np.asarray(acted.demo_match), greedy_equal[-1])
        state = after
    n = int(memory.group_size[0])
    stored = jax.tree.map(lambda x: np.asarray(x)[:n], memory.storage)
    flagged = stored.shaped
    assert 0 < flagged.sum() < n  # both kinds are in the memory
    np.testing.assert_array_equal(flagged, stored.action == np.asarray(demo_code))
