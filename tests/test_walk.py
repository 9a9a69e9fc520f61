"""The walking recipe's ingredients (configs/low_level_walk.yaml, issue 16) against hand values:
the factorised value and its exact argmax, n-step returns, the progress term, goals at a fixed
distance, stand-offset commands, bootstrapping at the goal, and two chunks of training."""

from __future__ import annotations

import dataclasses
import itertools
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import chunk_metrics, evaluation
from mjxwalk import config as config_lib
from mjxwalk.agent import factorised, loss, nstep
from mjxwalk.agent.select import CHOICES
from mjxwalk.config import RewardConfig
from mjxwalk.env import episode, reward
from mjxwalk.errors import ConfigError, UserError

REPO = Path(__file__).resolve().parent.parent
WALK = REPO / "configs" / "low_level_walk.yaml"
#: The walk config at a size a CPU test can afford; every ingredient stays on.
TINY_WALK = (
    "env.num_envs=4",
    "agent.hidden=[32, 32]",
    "train.minibatch=8",
    "train.min_replay=8",
    "train.replay_capacity=256",
    "train.iterations_per_chunk=4",
    "train.updates_per_iteration=2",
    "train.episodes_per_chunk=16",
)


# --- the factorised value -------------------------------------------------------------------


@pytest.fixture(scope="module")
def three_joints():
    """A factorised network over 3 joints, its parameters, and 6 random states."""
    net = factorised.FactorisedQNetwork(hidden=(16,), layer_norm=True, num_joints=3)
    obs = jax.random.normal(jax.random.PRNGKey(1), (6, 5))
    params = net.init(jax.random.PRNGKey(0), obs[0], jnp.zeros(3))
    return net, params, obs


def exhaustive_best(net, params, obs, allowed=None):
    """The best of all 27 actions by calling the network on each: (values, q)."""
    best, best_q = None, -np.inf
    for combo in itertools.product(range(3), repeat=3):
        if allowed is not None and not all(allowed[j, c] or c == 0 for j, c in enumerate(combo)):
            continue
        values = CHOICES[jnp.asarray(combo)]
        q = float(net.apply(params, obs, values))
        if q > best_q:
            best, best_q = values, q
    return np.asarray(best), best_q


def test_factorised_argmax_equals_the_exhaustive_argmax(three_joints):
    net, params, obs = three_joints
    for s in obs:
        u = net.apply(params, s, method=factorised.FactorisedQNetwork.utilities)
        values, q = factorised.best_choices(u)
        want, want_q = exhaustive_best(net, params, s)
        np.testing.assert_array_equal(np.asarray(values), want)
        np.testing.assert_allclose(float(q), want_q, rtol=1e-6, atol=1e-7)


def test_factorised_argmax_respects_the_safeguard_mask(three_joints):
    net, params, obs = three_joints
    allowed = np.array([[True, False, True], [True, True, False], [True, False, False]])
    for s in obs:
        u = net.apply(params, s, method=factorised.FactorisedQNetwork.utilities)
        values, q = factorised.best_choices(u, jnp.asarray(allowed))
        want, want_q = exhaustive_best(net, params, s, allowed)
        np.testing.assert_array_equal(np.asarray(values), want)
        np.testing.assert_allclose(float(q), want_q, rtol=1e-6, atol=1e-7)
        assert float(values[2]) == 0.0  # joint 2 may only keep


def test_factorised_q_is_the_mean_of_the_chosen_utilities(three_joints):
    net, params, obs = three_joints
    u = np.asarray(net.apply(params, obs[0], method=factorised.FactorisedQNetwork.utilities))
    values = jnp.asarray([1.0, 0.0, -1.0])  # increase, keep, decrease
    want = (u[0, 1] + u[1, 0] + u[2, 2]) / 3
    np.testing.assert_allclose(float(net.apply(params, obs[0], values)), want, rtol=1e-6)


# --- n-step returns -------------------------------------------------------------------------

R = jnp.asarray([1.0, 2.0, 3.0])
NO = jnp.zeros(3, bool)
YES = jnp.ones(3, bool)


@pytest.mark.parametrize(
    ("terminal", "ended", "valid", "want"),
    [
        # nothing ends: 1 + 0.5 * 2 + 0.25 * 3, bootstrapped with 0.5 ** 3 from step 2
        (NO, NO, YES, (2.75, 0.125, 2)),
        # a fall at step 1: 1 + 0.5 * 2 and no bootstrap
        (NO.at[1].set(True), NO.at[1].set(True), YES, (2.0, 0.0, 1)),
        # a time limit at step 1: the same return, bootstrapped with 0.5 ** 2 from step 1
        (NO, NO.at[1].set(True), YES, (2.0, 0.25, 1)),
        # non-finite physics at step 2: stop before it, bootstrap from step 1
        (NO, NO, YES.at[2].set(False), (2.0, 0.25, 1)),
        # a fall at the oldest step itself: its reward alone, no bootstrap
        (NO.at[0].set(True), NO.at[0].set(True), YES, (1.0, 0.0, 0)),
        # a later episode's steps never count: the time limit at 0 cuts the return there
        (NO.at[2].set(True), NO.at[0].set(True).at[2].set(True), YES, (1.0, 0.5, 0)),
    ],
)
def test_n_step_return_by_hand(terminal, ended, valid, want):
    total, discount, last = nstep.n_step_return(R, terminal, ended, valid, 0.5)
    assert (float(total), float(discount), int(last)) == pytest.approx(want)


def test_window_emits_the_oldest_step_once_full():
    from mjxwalk.trainer import Transition

    def step(i, reward, terminal=False):
        # two envs; obs and next_obs carry the step index so the test can see which one is used
        return Transition(
            obs=jnp.full((2, 1), float(i)),
            action=jnp.zeros(2, jnp.uint32),
            reward=jnp.asarray([reward, 10 * reward]),
            next_obs=jnp.full((2, 1), float(i + 1)),
            terminal=jnp.asarray([terminal, False]),
            shaped=jnp.zeros(2, bool),
        )

    window = nstep.init(step(0, 0.0), 3)
    masks = []
    for i, (r, term) in enumerate([(1.0, False), (2.0, True), (4.0, False)]):
        window = nstep.push(window, step(i, r, term), jnp.asarray([term, False]), jnp.ones(2, bool))
        emitted, discount, mask = nstep.emit(window, 0.5)
        masks.append(np.asarray(mask).tolist())
    assert masks == [[False, False], [False, False], [True, True]]
    # env 0 fell at step 1: 1 + 0.5 * 2, no bootstrap, next_obs of step 1; env 1 ran on
    np.testing.assert_allclose(np.asarray(emitted.reward), [2.0, 10 + 10 + 10])
    np.testing.assert_allclose(np.asarray(discount), [0.0, 0.125])
    np.testing.assert_array_equal(np.asarray(emitted.obs)[:, 0], [0.0, 0.0])
    np.testing.assert_array_equal(np.asarray(emitted.next_obs)[:, 0], [2.0, 3.0])
    np.testing.assert_array_equal(np.asarray(emitted.terminal), [True, False])


def test_td_target_with_a_discount_replaces_gamma_and_terminal():
    r, q = jnp.asarray([1.0, 1.0]), jnp.asarray([4.0, 4.0])
    terminal = jnp.asarray([True, False])  # ignored once discounts are given
    got = loss.td_target(r, terminal, q, 0.9, discount_t=jnp.asarray([0.25, 0.0]))
    np.testing.assert_allclose(np.asarray(got), [2.0, 1.0])
    np.testing.assert_allclose(np.asarray(loss.td_target(r, terminal, q, 0.5)), [1.0, 3.0])


# --- reward, goals and commands -------------------------------------------------------------


def test_progress_term_by_hand():
    cfg = RewardConfig(progress=150.0, progress_speed=0.5)
    # 1 cm closer in 20 ms is 0.5 m/s: the whole weight
    assert float(reward.progress_reward(5.0, 4.99, 0.02, cfg)) == pytest.approx(150.0, rel=1e-4)
    assert float(reward.progress_reward(5.0, 4.995, 0.02, cfg)) == pytest.approx(75.0, rel=1e-4)
    assert float(reward.progress_reward(5.0, 4.9, 0.02, cfg)) == 150.0  # clipped
    assert float(reward.progress_reward(5.0, 5.01, 0.02, cfg)) == pytest.approx(-150.0, rel=1e-4)


@pytest.mark.parametrize(
    "angle, want",
    [(0.0, 75.0), (np.pi / 3, 37.5), (-np.pi / 3, 37.5), (np.pi / 2, 0.0), (np.pi, 0.0)],
)
def test_progress_facing_pays_an_approach_by_the_cosine_of_the_bearing(angle, want):
    cfg = RewardConfig(progress=150.0, progress_speed=0.5, progress_facing=True)
    # 0.25 m/s towards the goal: 75 facing it, half that at 60 degrees, nothing from beside or
    # behind (backing towards it)
    paid = float(reward.progress_reward(5.0, 4.995, 0.02, cfg, jnp.float32(angle)))
    assert paid == pytest.approx(want, rel=1e-4, abs=1e-4)
    # a step away costs in full whichever way the robot faces
    away = float(reward.progress_reward(5.0, 5.01, 0.02, cfg, jnp.float32(angle)))
    assert away == pytest.approx(-150.0, rel=1e-4)
    # the same step without the option pays 75 whatever the bearing
    plain = RewardConfig(progress=150.0, progress_speed=0.5)
    assert float(reward.progress_reward(5.0, 4.995, 0.02, plain, jnp.float32(angle))) == (
        pytest.approx(75.0, rel=1e-4)
    )


def test_progress_facing_needs_the_progress_term_and_a_bearing():
    with pytest.raises(ConfigError, match="progress_facing needs config.reward.progress"):
        RewardConfig(progress_facing=True).validate("config.reward")
    with pytest.raises(ValueError, match="bearing"):
        reward.progress_reward(5.0, 4.9, 0.02, RewardConfig(progress=1.0, progress_facing=True))


def test_progress_term_joins_the_total_only_when_weighted():
    paper, walk = RewardConfig(), RewardConfig(progress=150.0)
    assert reward.term_names(paper) == reward.TERMS and paper.max_total == 150.0
    assert reward.term_names(walk) == (*reward.TERMS, "progress") and walk.max_total == 300.0
    terms = {name: jnp.float32(1.0) for name in reward.term_names(walk)}
    assert float(reward.total(terms, jnp.bool_(False), walk)) == 8.0
    assert float(reward.scaled_total(terms, jnp.bool_(True), walk)) == -0.25


def test_goal_is_terminal_or_bootstrapped_as_configured():
    data = types.SimpleNamespace(qpos=jnp.zeros(3), qvel=jnp.zeros(3))
    at_goal = types.SimpleNamespace(fallen=jnp.bool_(False), goal_distance=jnp.float32(0.3))
    paper = episode.outcome(data, jnp.zeros(2), at_goal, 0.5, 7, 100)
    walk = episode.outcome(data, jnp.zeros(2), at_goal, 0.5, 7, 100, goal_terminal=False)
    assert (bool(paper.terminal), bool(paper.truncated), bool(paper.reached)) == (True, False, True)
    assert (bool(walk.terminal), bool(walk.truncated), bool(walk.reached)) == (False, True, True)
    assert bool(walk.done)
    fallen = at_goal.__class__(fallen=jnp.bool_(True), goal_distance=jnp.float32(3.0))
    fall = episode.outcome(data, jnp.zeros(2), fallen, 0.5, 7, 100, goal_terminal=False)
    assert (bool(fall.terminal), bool(fall.truncated)) == (True, False)


def test_a_goal_ends_nothing_with_on_goal_next():
    data = types.SimpleNamespace(qpos=jnp.zeros(3), qvel=jnp.zeros(3))
    at_goal = types.SimpleNamespace(fallen=jnp.bool_(False), goal_distance=jnp.float32(0.3))
    goes_on = episode.outcome(data, jnp.zeros(2), at_goal, 0.5, 7, 100, False, goal_ends=False)
    assert bool(goes_on.reached) and not bool(goes_on.done)
    # the time limit still ends it, as truncated, on the very step a goal is reached too
    last = episode.outcome(data, jnp.zeros(2), at_goal, 0.5, 100, 100, False, goal_ends=False)
    assert (bool(last.terminal), bool(last.truncated), bool(last.reached)) == (False, True, True)


@pytest.fixture(scope="module")
def walk_env(mj_model, mjx_model):
    from mjxwalk.env.low_level import LowLevelEnv

    cfg = config_lib.resolve(config_lib.load(WALK, TINY_WALK), "cpu")
    return LowLevelEnv(cfg, mj_model, mjx_model)


def test_goals_at_a_fixed_distance_in_every_direction(walk_env):
    env = LowLevelEnv_with_goal_distance(walk_env, 5.0)
    start = jnp.asarray([0.3, -0.2])
    goals = jax.jit(jax.vmap(env.scene.sample_goal, in_axes=(0, None)))(
        jax.random.split(jax.random.PRNGKey(0), 256), start
    )
    offsets = np.asarray(goals - start)
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 5.0, rtol=1e-6)
    angles = np.arctan2(offsets[:, 1], offsets[:, 0])
    counts = np.histogram(angles, bins=4, range=(-np.pi, np.pi))[0]
    assert counts.min() > 40  # every quadrant about a quarter of 256


def LowLevelEnv_with_goal_distance(env, distance):  # noqa: N802 (reads as a constructor)
    from mjxwalk.env.low_level import LowLevelEnv

    cfg = evaluation.with_goal_distance(env.config, distance)
    return LowLevelEnv(cfg, env.mj_model, env.mjx_model)


def test_goal_distance_flag_checks_the_radius(walk_env):
    cfg = evaluation.with_goal_distance(walk_env.config, 5.0)
    assert cfg.env.goal_distance == 5.0 and walk_env.config.env.goal_distance == 0.0
    with pytest.raises(UserError, match="must exceed the run's goal radius"):
        evaluation.with_goal_distance(walk_env.config, 0.5)


def test_stand_offset_commands(walk_env, mjx_model):
    from mujoco import mjx

    t = walk_env.tables
    data = mjx.make_data(mjx_model)
    data = data.replace(ctrl=jnp.asarray(t.stand_ctrl) + 0.3)  # earlier targets do not matter
    directions = jnp.zeros(15).at[0].set(1.0).at[3].set(-1.0)
    ctrl = np.asarray(walk_env.command(data, directions))
    span = t.walking_range[:, 1] - t.walking_range[:, 0]
    want = np.clip(
        t.stand_ctrl[t.walking_actuators] + np.asarray(directions) * 0.1 * span,
        t.walking_range[:, 0],
        t.walking_range[:, 1],
    )
    np.testing.assert_allclose(ctrl[t.walking_actuators], want, rtol=1e-6)
    np.testing.assert_array_equal(ctrl[t.held_actuators], t.stand_ctrl[t.held_actuators])


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("env.goal_distance=0.4", "must exceed goal_radius"),
        ("phase=high_level", "factorised is for the low level"),
        ("train.mode=paper", "n_step > 1 needs train.mode: replay"),
        ("agent.value=best", "agent.value must be one of"),
        ("agent.n_step=0", "agent.n_step must be in [1, 64]"),
        ("env.on_goal=stay", "env.on_goal must be one of ['end', 'next']"),
        (["env.on_goal=next", "env.goal_terminal=true"], "it needs goal_terminal: false"),
        (
            ["env.on_goal=next", "phase=mixed_level", "agent.value=greedy"]
            + ["env.observation_frame=world"],
            "on_goal 'next' is for the low level only",
        ),
    ],
)
def test_walk_config_errors(override, message):
    overrides = override if isinstance(override, list) else [override]
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        config_lib.load(WALK, overrides)


# --- env.on_goal: next ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def next_goal_steps(walk_env):
    """One step of the walk env and of its ``on_goal: next`` twin from the same state, whose goal
    is 0.1 m ahead of the pelvis, so the step reaches it; then a second step of the twin."""
    from mjxwalk.env.low_level import LowLevelEnv

    cfg = config_lib.resolve(config_lib.load(WALK, [*TINY_WALK, "env.on_goal=next"]), "cpu")
    twin = LowLevelEnv(cfg, walk_env.mj_model, walk_env.mjx_model)
    state = jax.jit(walk_env.reset)(jax.random.PRNGKey(3))
    pelvis = np.asarray(state.data.xpos[walk_env.atlas.pelvis_body, :2])
    goal = jnp.asarray(pelvis + [0.1, 0.0], jnp.float32)
    state = state.replace(goal=goal, start_distance=jnp.float32(0.1))
    keep = jnp.uint32(0)  # every joint keeps its stand target
    ended = jax.jit(walk_env.step)(state, keep)
    step = jax.jit(twin.step)
    went_on = step(state, keep)
    return twin, state, ended, went_on, step(went_on, keep)


def test_on_goal_next_draws_a_new_goal_and_goes_on(next_goal_steps):
    from mjxwalk.env import observe

    twin, state, ended, went_on, _ = next_goal_steps
    # the walk config ends the episode at the goal (and bootstraps); the twin goes on
    assert bool(ended.truncated) and bool(ended.info.reached_goal) and int(ended.steps) == 0
    assert not bool(went_on.done) and bool(went_on.info.reached_goal)
    assert int(went_on.steps) == 1 and int(went_on.info.steps) == 1
    # the step is paid for the goal it began with: the reward and its terms are the walk env's
    assert float(went_on.reward) == float(ended.reward)
    for name, value in ended.metrics.items():
        assert float(went_on.metrics[name]) == float(value), name
    # the next goal: on the goal square around the pelvis, at least goal_min_distance off
    env = twin.config.env
    pelvis = went_on.data.xpos[twin.atlas.pelvis_body]
    offset = np.asarray(went_on.goal - pelvis[:2])
    assert np.abs(offset).max() <= env.goal_square / 2
    assert np.linalg.norm(offset) >= env.goal_min_distance
    # the physics is the walk env's: its finished step's final observation, but for the goal's
    # distance and angle (two neighbouring entries), which are the new goal's; so is Eq. 11's d0
    obs, ended_obs = np.asarray(went_on.obs), np.asarray(ended.final_obs)
    differs = np.flatnonzero(obs != ended_obs)
    assert len(differs) == 2 and differs[1] == differs[0] + 1
    xmat = went_on.data.xmat[twin.atlas.pelvis_body]
    distance, angle = observe.goal_geometry(pelvis, xmat, went_on.goal)
    np.testing.assert_array_equal(obs[differs], np.asarray([distance, angle], np.float32))
    assert float(went_on.start_distance) == float(distance) == float(went_on.info.distance)
    old_distance, _ = observe.goal_geometry(pelvis, xmat, state.goal)
    assert ended_obs[differs[0]] == np.float32(old_distance) < env.goal_radius
    np.testing.assert_array_equal(obs, np.asarray(went_on.final_obs))


def test_on_goal_next_keeps_a_goal_not_yet_reached(next_goal_steps):
    _, _, _, went_on, second = next_goal_steps
    assert not bool(second.done) and not bool(second.info.reached_goal)
    np.testing.assert_array_equal(np.asarray(second.goal), np.asarray(went_on.goal))
    assert float(second.start_distance) == float(went_on.start_distance)
    assert int(second.steps) == 2


def test_chunk_counts_every_goal_reached(next_goal_steps):
    from mjxwalk import chunk_metrics

    _, _, ended, went_on, second = next_goal_steps
    envs = jax.tree.map(lambda *x: jnp.stack(x), ended, went_on, second)
    false = jnp.zeros(3, bool)
    acted = types.SimpleNamespace(
        attempted=false, explored=false, shaped=false, demo_match=false, demo_joint_match=0.0
    )
    learn = {"updates": 0, "skipped": 0, "loss": 0.0, "q": 0.0, "td_abs": 0.0}
    it = chunk_metrics.Iteration(learn, envs, acted, jnp.ones(3, bool))
    sums = chunk_metrics.add(chunk_metrics.empty_sums(()), it)
    # the walk env's goal ended its episode; the twin's did not, and only goals_reached sees it
    assert (int(sums.episodes), int(sums.goals), int(sums.goals_reached)) == (1, 1, 2)


def test_the_evaluation_ends_a_trial_at_its_goal(next_goal_steps):
    twin = next_goal_steps[0]
    assert twin.config.env.on_goal == "next"
    assert evaluation.trial_config(twin.config).env.on_goal == "end"
    assert evaluation.with_goal_distance(twin.config, 5.0).env.on_goal == "end"


# --- two chunks of training ------------------------------------------------------------------


def test_walk_config_trains_two_chunks_on_the_cpu(walk_env):
    from mjxwalk import trainer as trainer_lib

    cfg = walk_env.config
    trainer = trainer_lib.make_train(cfg, walk_env)
    state = trainer.jit_init()(jax.random.PRNGKey(0))
    before = jax.tree.map(np.asarray, state.params)
    chunk = trainer.jit_chunk()
    summaries = []
    for _ in range(2):
        state, out = chunk(state)
        summaries.append(chunk_metrics.summarise(out))
    # 4 envs x 4 iterations a chunk, each env's step stored 2 iterations late (3-step returns)
    assert int(state.replay.size) == 4 * (8 - 2)
    # updates start once 8 are stored (chunk 1's last iteration), then every iteration has 2
    assert [s["chunk_updates"] for s in summaries] == [2, 8]
    assert int(state.updates) == 10
    gamma = cfg.agent.gamma
    rb = state.replay
    ring = rb.capacity // rb.groups
    discount = np.asarray(rb.storage.discount)
    stored = np.concatenate(
        [discount[g * ring : g * ring + n] for g, n in enumerate(np.asarray(rb.group_size))]
    )
    assert stored.size == 24
    allowed = np.asarray([0.0, gamma, gamma**2, gamma**3], np.float32)
    assert (np.abs(stored[:, None] - allowed).min(axis=1) < 1e-6).all(), stored
    assert "reward/progress" in summaries[-1] and np.isfinite(summaries[-1]["loss"])
    after = jax.tree.map(np.asarray, state.params)
    changed = jax.tree.map(lambda a, b: not np.array_equal(a, b), before, after)
    assert all(jax.tree.leaves(changed))
    assert all(np.isfinite(x).all() for x in jax.tree.leaves(after))


def test_figure14_from_chunk_means(tmp_path):
    from mjxwalk import plots

    metrics = [
        {"update": 10 * i, "actions_before_fall_mean": float(i), "episode_return_mean": 0.5 * i}
        for i in range(1, 4)
    ]
    path = plots.plot_figure14_chunks(metrics, tmp_path / "fig14.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    x, y = plots.series(metrics, "actions_before_fall_mean")
    np.testing.assert_array_equal(x, [10, 20, 30])
    np.testing.assert_array_equal(y, [1.0, 2.0, 3.0])
    # runs logged before goals_per_episode show the goal rate; later ones the goals per episode
    assert plots.goal_panel(metrics)[0] == "goal_rate"
    chained = [{**m, "goal_rate": 0.0, "goals_per_episode": 1.5} for m in metrics]
    assert plots.goal_panel(chained)[0] == "goals_per_episode"


def _ablation():
    """benchmarks/low_level_ablation.py as a module."""
    from benchmarks import low_level_ablation

    return low_level_ablation


def test_ablation_budget_is_wall_time_or_updates(capsys):
    ablation = _ablation()
    assert ablation.within_budget(19.9, 5, seconds=20.0, budget=None)
    assert not ablation.within_budget(20.0, 5, seconds=20.0, budget=None)
    # with an update budget the wall time does not count: a slow row still gets its updates
    assert ablation.within_budget(1e6, 99, seconds=None, budget=100)
    assert not ablation.within_budget(0.0, 100, seconds=None, budget=100)
    for argv, says in (
        (["--updates", "0"], "--updates must be at least 1, got 0"),
        (["--seconds", "0"], "--seconds must be positive, got 0"),
        (["--seconds", "5", "--updates", "5"], "not allowed with argument"),
    ):
        with pytest.raises(SystemExit) as stop:
            ablation.main(argv)
        assert stop.value.code == 2 and says in capsys.readouterr().err


def test_ablation_ladder_adds_one_ingredient_a_row_and_ends_at_the_walk_config():
    ablation = _ablation()
    rows = ablation.ladder()
    assert [name for name, _ in rows] == [name for name, _ in ablation.INGREDIENTS]
    for (_, before), (_, after) in zip(rows, rows[1:], strict=False):
        assert after[: len(before)] == before and len(after) > len(before)
    last = config_lib.to_dict(config_lib.load(ablation.PAPER, rows[-1][1]))
    walk = config_lib.to_dict(config_lib.load(WALK))
    # the budget and what checkpoints keep are the run's, not the recipe's
    for key in ("total_updates", "save_replay", "save_env_state"):
        last["train"].pop(key), walk["train"].pop(key)
    assert last == walk
    # the rows beyond are the walk config's row plus their own keys, after the ladder
    every = ablation.all_rows()
    assert every[: len(rows)] == rows and len(every) == len(rows) + len(ablation.BEYOND)
    (_, facing), (_, chained), (_, both) = every[len(rows) :]
    # the last two ingredients: the body-frame state, added to the world-frame row before it,
    # then the discount 0.99 in place of the 0.97 that the rows before it keep
    assert rows[-2][1][len(rows[-3][1]) :] == ['env.observation_frame="body"']
    assert config_lib.load(ablation.PAPER, rows[-3][1]).env.observation_frame == "world"
    assert rows[-1][1][len(rows[-2][1]) :] == ["agent.gamma=0.99"]
    gammas = [config_lib.load(ablation.PAPER, o).agent.gamma for _, o in rows]
    assert gammas == [0.5, 0.5, 0.5] + [0.97] * 7 + [0.99]
    assert facing == [*rows[-1][1], "reward.progress_facing=true"]
    assert config_lib.load(ablation.PAPER, facing).reward.progress_facing is True
    assert chained == [*rows[-1][1], "env.on_goal=next"]
    cfg = config_lib.load(ablation.PAPER, both)
    assert cfg.env.on_goal == "next" and cfg.reward.progress_facing is True
    # --only runs the rows in the order it names them, and refuses what names no row
    assert ablation.pick_rows("9,8", 14) == [9, 8] and ablation.pick_rows(None, 3) == [0, 1, 2]
    for bad, says in (
        ("14", "no row 14; the rows are 0 to 13"),
        ("8,x", "not a comma"),
        ("8,8", "names a row twice"),
    ):
        with pytest.raises(UserError, match=says):
            ablation.pick_rows(bad, 14)


# --- env.observation_frame: body ------------------------------------------------------------


def test_body_frame_by_hand(walk_env):
    """The pelvis at (2, 1) facing +y (a quarter turn left): a point 0.5 m further along +y is
    0.5 m ahead of it, one at +x 0.3 m to its right; heights and vertical speeds stay."""
    from mjxwalk.env import observe

    state = jax.jit(walk_env.reset)(jax.random.PRNGKey(0))
    f = walk_env.measure(state.data, state.goal)
    quarter = jnp.asarray([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    f = f.replace(
        pelvis_pos=jnp.asarray([2.0, 1.0, 0.9]),
        pelvis_xmat=quarter,
        com=jnp.asarray([2.0, 1.5, 0.8]),
        cop=jnp.asarray([2.3, 1.0]),
        foot_pos=jnp.asarray([[1.9, 1.2, 0.1], [2.1, 0.8, 0.12]]),
        foot_vel=jnp.asarray([[0.0, 1.0, 0.2], [1.0, 0.0, -0.1]]),
        base_vel=jnp.asarray([0.0, 0.7, 0.05, 0.1, 0.2, 0.3]),
        support_xy=jnp.zeros_like(f.support_xy).at[0].set(jnp.asarray([2.0, 2.0])),
        support_mask=jnp.zeros_like(f.support_mask).at[0].set(True),
    )
    b = observe.in_body_frame(f)
    np.testing.assert_allclose(b.com, [0.5, 0.0, 0.8], atol=1e-6)
    np.testing.assert_allclose(b.cop, [0.0, -0.3], atol=1e-6)
    np.testing.assert_allclose(b.foot_pos, [[0.2, 0.1, 0.1], [-0.2, -0.1, 0.12]], atol=1e-6)
    np.testing.assert_allclose(b.foot_vel, [[1.0, 0.0, 0.2], [0.0, -1.0, -0.1]], atol=1e-6)
    np.testing.assert_allclose(b.base_vel, [0.7, 0.0, 0.05, 0.1, 0.2, 0.3], atol=1e-6)
    np.testing.assert_allclose(b.support_xy[0], [1.0, 0.0], atol=1e-6)
    assert not np.asarray(b.support_xy[1:]).any()  # padding stays zero
    # the vector: the world layout plus the pelvis's up axis and velocity before the history
    obs = observe.low_level_observation(f, jnp.zeros((4, 15)), "body")
    slices = observe.low_level_slices(4, "body")
    assert obs.shape == (observe.low_level_size(4) + 9,)
    np.testing.assert_allclose(obs[slices["base_up"]], [0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(obs[slices["com"]], [0.5, 0.0, 0.8], atol=1e-6)
    world = observe.low_level_observation(f, jnp.zeros((4, 15)))
    np.testing.assert_array_equal(world[observe.low_level_slices(4)["com"]], f.com)
    scale = observe.low_level_scale(walk_env.atlas.effort_limit, 4, "body")
    assert scale.shape == obs.shape and scale[slices["com"]].tolist() == [1.0] * 3


# --- env.goal_sight ----------------------------------------------------------------------------


def test_goal_sight_caps_the_goal_distance_the_state_sees(walk_env):
    """A sight of 5 m: a goal 10 m away reads 5 m, one 3 m away 3 m; the bearing and every
    other entry stay as they were, and the env's own state follows its config."""
    from mjxwalk.env import observe
    from mjxwalk.env.low_level import LowLevelEnv

    state = jax.jit(walk_env.reset)(jax.random.PRNGKey(0))
    f = walk_env.measure(state.data, state.goal)
    history = jnp.zeros((4, 15))
    where = observe.low_level_slices(4, "body")["goal_distance"]
    for distance, seen in ((10.0, 5.0), (3.0, 3.0)):
        far = f.replace(goal_distance=jnp.asarray(distance), goal_angle=jnp.asarray(0.7))
        plain = observe.low_level_observation(far, history, "body")
        sighted = observe.low_level_observation(far, history, "body", 5.0)
        assert float(plain[where][0]) == distance and float(sighted[where][0]) == seen
        rest = np.ones(plain.shape, bool)
        rest[where] = False
        np.testing.assert_array_equal(np.asarray(sighted)[rest], np.asarray(plain)[rest])
    cfg = dataclasses.replace(
        walk_env.config, env=dataclasses.replace(walk_env.config.env, goal_sight=5.0)
    )
    sighted_env = LowLevelEnv(cfg, walk_env.mj_model, walk_env.mjx_model)
    far = f.replace(goal_distance=jnp.asarray(10.0))
    assert float(sighted_env.observe(far, history)[where][0]) == 5.0
    assert float(walk_env.observe(far, history)[where][0]) == 10.0


def test_goal_sight_flag(walk_env):
    cfg = evaluation.with_goal_sight(walk_env.config, 5.0)
    assert cfg.env.goal_sight == 5.0 and walk_env.config.env.goal_sight == 0.0
    flags = types.SimpleNamespace(goal_distance=10.0, goal_sight=5.0)
    both = evaluation.with_goal_flags(walk_env.config, flags)
    assert (both.env.goal_distance, both.env.goal_sight) == (10.0, 5.0)
    high = config_lib.load(REPO / "configs" / "high_level.yaml")
    with pytest.raises(UserError, match="--goal-sight is for the low level only"):
        evaluation.with_goal_sight(high, 5.0)


def test_goal_sight_config():
    assert config_lib.load(WALK).env.goal_sight == 0.0
    assert config_lib.load(WALK, ["env.goal_sight=5"]).env.goal_sight == 5.0
    with pytest.raises(ConfigError, match="goal_sight .0.5 m. must exceed goal_radius"):
        config_lib.load(WALK, ["env.goal_sight=0.5"])
    with pytest.raises(ConfigError, match="goal_sight must be in"):
        config_lib.load(WALK, ["env.goal_sight=-1"])
    with pytest.raises(ConfigError, match="goal_sight is for the low level only"):
        config_lib.load(
            WALK,
            [
                "env.goal_sight=5",
                "phase=mixed_level",
                "agent.value=greedy",
                "env.observation_frame=world",
            ],
        )


def test_body_frame_config():
    cfg = config_lib.load(WALK, ["env.observation_frame=body"])
    assert cfg.env.observation_frame == "body"
    with pytest.raises(ConfigError, match="observation_frame must be one of"):
        config_lib.load(WALK, ["env.observation_frame=pelvis"])
    with pytest.raises(ConfigError, match="observation_frame 'body' is for the low level only"):
        config_lib.load(
            WALK, ["env.observation_frame=body", "phase=mixed_level", "agent.value=greedy"]
        )
