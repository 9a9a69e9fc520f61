"""The high and mixed levels' pure pieces: the six actions' safeguard and displacement model,
the tiered reward, the annealing explorer (Eq. 8-9) and the masked selections. No MJX."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import actions, macro
from mjxwalk.agent import anneal, select
from mjxwalk.env import step_reward

NONE = macro.NO_ACTION


@pytest.mark.parametrize(
    ("last", "action", "expected"),
    [
        (0, 0, True),  # left forward twice
        (0, 2, True),  # left forward, then the (front) left foot "brought forward" again
        (1, 1, True),
        (1, 3, True),
        (2, 0, True),
        (0, 1, False),  # left then right: walking
        (0, 3, False),  # left forward, right brought beside it: a whole step
        (1, 2, False),
        (4, 4, False),  # turns end with the feet together
        (0, 4, False),
        (5, 1, False),
        (NONE, 0, False),  # the first action of an episode
        (NONE, 5, False),
    ],
)
def test_dangerous_is_the_same_leg_twice(last, action, expected):
    assert bool(macro.dangerous(jnp.int32(last), jnp.int32(action))) is expected


def test_dangerous_mask_lists_the_same_leg_actions():
    np.testing.assert_array_equal(macro.dangerous_mask(jnp.int32(0)), [1, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(macro.dangerous_mask(jnp.int32(3)), [0, 1, 0, 1, 0, 0])
    np.testing.assert_array_equal(macro.dangerous_mask(jnp.int32(4)), [0] * 6)
    np.testing.assert_array_equal(macro.dangerous_mask(jnp.int32(NONE)), [0] * 6)


def test_history_is_newest_first_and_one_hot():
    h = jnp.full(3, NONE, jnp.int32)
    h = macro.push_history(macro.push_history(h, jnp.int32(2)), jnp.int32(5))
    np.testing.assert_array_equal(h, [5, 2, NONE])
    expected = np.zeros(18, np.float32)
    expected[5] = 1.0  # newest: action 5
    expected[6 + 2] = 1.0  # then action 2; the empty slot stays all zero
    np.testing.assert_array_equal(macro.one_hot_history(h), expected)


def test_predict_moves_half_a_step_or_turns_in_place():
    step, turn = 0.2, math.radians(10)
    d, a = macro.predict(jnp.float32(2.0), jnp.float32(0.0), jnp.int32(0), step, turn)
    assert float(d) == pytest.approx(1.9) and float(a) == pytest.approx(0.0)
    # goal straight to the left, 1 m: after 0.1 m forward it is behind-left
    d, a = macro.predict(jnp.float32(1.0), jnp.float32(math.pi / 2), jnp.int32(3), step, turn)
    assert float(d) == pytest.approx(math.hypot(1.0, 0.1), rel=1e-6)
    assert float(a) == pytest.approx(math.pi / 2 + math.atan(0.1), rel=1e-6)
    # a left turn brings a goal on the left 10 degrees closer to straight ahead
    d, a = macro.predict(jnp.float32(3.0), jnp.float32(0.5), jnp.int32(4), step, turn)
    assert float(d) == pytest.approx(3.0) and float(a) == pytest.approx(0.5 - turn, rel=1e-6)
    d, a = macro.predict(jnp.float32(3.0), jnp.float32(0.0), jnp.int32(5), step, turn)
    assert float(a) == pytest.approx(turn, rel=1e-6)
    # wrapping: turning right with the goal right behind on the left
    d, a = macro.predict(jnp.float32(1.0), jnp.float32(math.pi - 0.05), jnp.int32(5), step, turn)
    assert float(a) == pytest.approx(-math.pi + turn - 0.05, rel=1e-5)


TIER = {"angle_threshold": math.radians(10), "max_turn": math.radians(10), "max_advance": 0.1}


@pytest.mark.parametrize(
    ("angle", "distance", "fell", "reached", "expected", "turning"),
    [
        # facing away (0.5 rad > 10 deg): the angle's decrease over 10 degrees
        ((0.5, 0.4), (5.0, 5.0), False, False, 0.1 / math.radians(10), True),
        ((-0.5, -0.6), (5.0, 4.0), False, False, -0.1 / math.radians(10), True),
        # facing the goal: the distance's decrease over 0.1 m
        ((0.05, 0.06), (5.0, 4.95), False, False, 0.5, False),
        ((0.05, 0.3), (5.0, 5.03), False, False, -0.3, False),
        ((0.0, 0.0), (5.0, 4.0), False, False, 1.0, False),  # clipped to 1
        ((0.0, 0.0), (5.0, 4.95), True, False, -1.0, False),  # a fall is the minimum
        ((0.0, 0.0), (0.6, 0.45), False, True, 1.0, False),  # the goal is the maximum
    ],
)
def test_tiered_reward(angle, distance, fell, reached, expected, turning):
    r, tier = step_reward.tiered_reward(
        jnp.float32(angle[0]),
        jnp.float32(angle[1]),
        jnp.float32(distance[0]),
        jnp.float32(distance[1]),
        jnp.bool_(fell),
        jnp.bool_(reached),
        **TIER,
    )
    assert float(r) == pytest.approx(expected, rel=1e-5, abs=1e-6)
    assert bool(tier) is turning


def test_annealing_energy_eq8():
    e = anneal.energy(jnp.float32(1.0), jnp.float32(math.pi / 4), jnp.float32(2.0), False)
    assert float(e) == pytest.approx(0.5 + 0.5)
    e = anneal.energy(jnp.float32(3.0), jnp.float32(-math.pi), jnp.float32(3.0), False)
    assert float(e) == pytest.approx(3.0)  # the largest safe energy equals the dangerous one
    e = anneal.energy(jnp.float32(0.1), jnp.float32(0.0), jnp.float32(2.0), True)
    assert float(e) == 3.0


def test_annealing_acceptance_eq9():
    assert float(anneal.acceptance(jnp.float32(1.0), jnp.float32(2.0), 0.5)) == 1.0
    p = anneal.acceptance(jnp.float32(2.0), jnp.float32(1.0), jnp.float32(0.5))
    assert float(p) == pytest.approx(math.exp(-2.0))
    p = anneal.acceptance(jnp.float32(1.3), jnp.float32(1.3), jnp.float32(0.01))
    assert float(p) == pytest.approx(1.0)  # an equal energy: exp(0)
    assert float(anneal.temperature(0, 1.0, 0.1, 100)) == pytest.approx(1.0)
    assert float(anneal.temperature(50, 1.0, 0.1, 100)) == pytest.approx(0.55)
    assert float(anneal.temperature(10_000, 1.0, 0.1, 100)) == pytest.approx(0.1)


def _anneal(key, start, distance, angle, last, temp, iterations):
    return anneal.anneal(
        key,
        jnp.int32(start),
        jnp.float32(distance),
        jnp.float32(angle),
        jnp.float32(5.0),
        jnp.int32(last),
        jnp.float32(temp),
        iterations,
        0.2,
        math.radians(10),
    )


def test_cold_annealing_finds_the_best_predicted_action():
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    run = jax.jit(
        jax.vmap(_anneal, in_axes=(0, None, None, None, None, None, None)), static_argnums=6
    )
    # the goal on the left: turning left lowers the energy most
    picked = np.asarray(run(keys, 0, 4.0, 1.5, NONE, 1e-4, 200))
    assert np.all(picked == 4)
    # the goal ahead after a left step: the right leg's steps (1, 3) advance; 0 and 2 are
    # dangerous (energy 3) and never kept
    picked = np.asarray(run(keys, 0, 4.0, 0.0, 0, 1e-4, 200))
    assert set(picked.tolist()) <= {1, 3}


def test_hot_annealing_with_one_iteration_accepts_at_the_eq9_rate():
    # The goal 4 m ahead, the last action 0 (left forward), the greedy start action 1 (right
    # forward). The one candidate is uniform over the six: 0 and 2 are dangerous (E = 3), 3
    # advances as far as 1 (same energy: always accepted), 4 and 5 turn away without advancing.
    keys = jax.random.split(jax.random.PRNGKey(1), 20_000)
    temp = 0.1
    run = jax.jit(
        jax.vmap(_anneal, in_axes=(0, None, None, None, None, None, None)), static_argnums=6
    )
    picked = np.asarray(run(keys, 1, 4.0, 0.0, 0, temp, 1))
    e_start = (4.0 - 0.1) / 5.0
    rise_turn = (4.0 / 5.0 + 2 * math.radians(10) / math.pi) - e_start
    rise_danger = 3.0 - e_start
    expected = {
        0: math.exp(-rise_danger / temp) / 6,
        2: math.exp(-rise_danger / temp) / 6,
        3: 1 / 6,
        4: math.exp(-rise_turn / temp) / 6,
        5: math.exp(-rise_turn / temp) / 6,
    }
    for action, p in expected.items():
        assert np.mean(picked == action) == pytest.approx(p, abs=0.01), action


def test_masked_discrete_argmax_takes_the_next_best_safe_action():
    qs = jnp.array([5.0, 1.0, 4.0, 0.0, -1.0, 0.5])
    q_of = lambda onehot: onehot @ qs  # noqa: E731
    best, onehot, q = select.best_discrete_action(q_of, 6)
    assert int(best) == 0 and float(q) == 5.0
    allowed = ~macro.dangerous_mask(jnp.int32(0))  # 0 and 2 barred
    best, onehot, q = select.best_discrete_action(q_of, 6, allowed)
    assert int(best) == 1 and float(q) == 1.0
    np.testing.assert_array_equal(onehot, np.eye(6)[1])
    best, _, _ = select.best_discrete_action(q_of, 6, jnp.zeros(6, bool))
    assert int(best) == 0  # nothing allowed: the unmasked argmax


def test_masked_greedy_builder_respects_the_safeguard():
    # Q is a sum of per-joint terms preferring increase on every joint: unmasked, all increase.
    prefs = jnp.tile(jnp.array([0.0, 1.0, 0.5]), (15, 1))

    def q_of(values):
        choice = jnp.where(values > 0, 1, jnp.where(values < 0, 2, 0))
        return jnp.sum(jnp.take_along_axis(prefs, choice[:, None], axis=1))

    order = jnp.arange(15)
    code, values, _ = select.greedy_joint_action_in_order(q_of, order)
    np.testing.assert_array_equal(values, np.ones(15))
    allowed = jnp.ones((15, 3), bool).at[3, 1].set(False).at[7, 1:].set(False)
    code, values, q = select.greedy_joint_action_in_order(q_of, order, allowed)
    expected = np.ones(15)
    expected[3] = -1.0  # increase barred: the next best, decrease
    expected[7] = 0.0  # both moves barred: keep
    np.testing.assert_array_equal(values, expected)
    assert float(q) == pytest.approx(13 * 1.0 + 0.5)
    assert int(code) == int(actions.encode(jnp.asarray(expected, jnp.float32)))
