"""TD targets, the Eq. 5 cost, a learning signal, the paper's rooms example, and exploration."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjxwalk import actions
from mjxwalk.agent import explore, loss, network, replay

# ---------------------------------------------------------------------------------- TD target


def test_td_target_hand_values():
    r = jnp.array([1.0, -2.0, 0.5, 3.0])
    q_t = jnp.array([10.0, 4.0, -6.0, 100.0])
    terminal = jnp.array([False, False, False, True])
    target = loss.td_target(r, terminal, q_t, 0.5)
    # 1 + 0.5*10, -2 + 0.5*4, 0.5 + 0.5*(-6), and a terminal row keeps only its reward.
    np.testing.assert_allclose(target, [6.0, 0.0, -2.5, 3.0])
    # A float terminal flag means the same.
    np.testing.assert_allclose(loss.td_target(r, terminal.astype(jnp.float32), q_t, 0.5), target)
    # gamma 0: the target is the reward alone.
    np.testing.assert_allclose(loss.td_target(r, terminal, q_t, 0.0), r)
    # Paper Eq. 2: Q(1, 5) = R(1, 5) + 0.8 * max Q(5, .) = 100 + 0.8 * 0.
    assert float(loss.td_target(jnp.array(100.0), jnp.array(False), jnp.array(0.0), 0.8)) == 100.0


def _hand_network():
    """QNetwork((2,), relu) on obs (2,), action (1,), with every parameter set by hand."""
    module = network.QNetwork(hidden=(2,), activation="relu")
    params = {
        "params": {
            "state_dense": {
                "kernel": jnp.array([[1.0, -2.0], [0.5, -0.25]]),
                "bias": jnp.array([0.1, -0.1]),
            },
            "action_dense": {"kernel": jnp.array([[3.0, -1.0]])},
            "out_dense": {"kernel": jnp.array([[2.0], [-1.0]]), "bias": jnp.array([0.5])},
        }
    }
    init = jax.eval_shape(module.init, jax.random.PRNGKey(0), jnp.zeros(2), jnp.zeros(1))
    assert jax.tree.structure(init) == jax.tree.structure(params)
    assert jax.tree.map(jnp.shape, init) == jax.tree.map(jnp.shape, params)
    return module, params


def test_td_loss_and_penalty_hand_values():
    module, params = _hand_network()
    # pre = [1*1 + 2*0.5 + 0.1 + 3, 1*(-2) + 2*(-0.25) - 0.1 - 1] = [5.1, -3.6]; relu; 2*5.1 + 0.5.
    q_hand = float(module.apply(params, jnp.array([1.0, 2.0]), jnp.array([1.0])))
    assert q_hand == pytest.approx(10.7, abs=1e-5)

    # Kernels only (biases would add 0.7 and 0.27): |w| = 1+2+0.5+0.25 + 3+1 + 2+1 = 10.75,
    # w^2 = 1+4+0.25+0.0625 + 9+1 + 4+1 = 20.3125.
    assert float(loss.l1_l2_penalty(params, 1.0, 0.0)) == pytest.approx(10.75)
    assert float(loss.l1_l2_penalty(params, 0.0, 1.0)) == pytest.approx(20.3125)
    assert float(loss.l1_l2_penalty(params, 0.01, 0.001)) == pytest.approx(0.1278125)

    q_tm1 = jnp.array([q_hand, 1.0, -2.0])
    r_t = jnp.array([1.0, 0.5, 2.0])
    terminal_t = jnp.array([False, True, False])
    q_t = jnp.array([4.0, 100.0, -1.0])
    cost, aux = jax.jit(loss.td_loss)(q_tm1, r_t, terminal_t, q_t, 0.5, params, 0.01, 0.001)
    # targets [3, 0.5 (terminal), 1.5]; errors [-7.7, -0.5, 3.5]; mean square 71.79 / 3 = 23.93.
    assert float(aux["td_loss"]) == pytest.approx(23.93, abs=1e-4)
    assert float(aux["penalty"]) == pytest.approx(0.1278125)
    assert float(cost) == pytest.approx(23.93 + 0.1278125, abs=1e-4)
    assert float(aux["td_error_abs_mean"]) == pytest.approx(11.7 / 3, abs=1e-5)
    assert float(aux["q_mean"]) == pytest.approx(9.7 / 3, abs=1e-5)
    assert float(aux["target_mean"]) == pytest.approx(5.0 / 3, abs=1e-5)

    # No 1/2 on the square: d cost / d q_tm1 = -2 * error / B; the target gets no gradient.
    g_q_tm1, g_q_t, g_params = jax.jit(
        jax.grad(
            lambda a, b, p: loss.td_loss(a, r_t, terminal_t, b, 0.5, p, l1=0.01, l2=0.001)[0],
            argnums=(0, 1, 2),
        )
    )(q_tm1, q_t, params)
    np.testing.assert_allclose(g_q_tm1, -2.0 * np.array([-7.7, -0.5, 3.5]) / 3, rtol=1e-5)
    np.testing.assert_array_equal(g_q_t, 0.0)
    # The penalty's gradient: l1 * sign(w) + 2 * l2 * w on kernels, nothing on biases.
    g = g_params["params"]
    w = params["params"]["state_dense"]["kernel"]
    np.testing.assert_allclose(
        g["state_dense"]["kernel"], 0.01 * np.sign(w) + 0.002 * w, rtol=1e-6, atol=1e-7
    )
    np.testing.assert_array_equal(g["state_dense"]["bias"], 0.0)
    np.testing.assert_array_equal(g["out_dense"]["bias"], 0.0)


def test_gamma_zero_regression_drives_q_to_the_rewards():
    module = network.QNetwork(hidden=(32, 32), activation="tanh")
    rng = np.random.default_rng(0)  # numpy: eager jax.random calls each cost a compile
    obs = jnp.asarray(rng.normal(size=(8, 6)), jnp.float32)
    acts = jnp.asarray(rng.integers(-1, 2, size=(8, actions.NUM_JOINTS)), jnp.float32)
    rewards = jnp.asarray(rng.uniform(-1.0, 1.0, size=8), jnp.float32)
    # Arbitrary bootstrap values: with gamma 0 they must not matter.
    q_t = jnp.asarray(50.0 * rng.normal(size=8), jnp.float32)
    terminal = jnp.zeros(8, bool)
    params = jax.jit(module.init)(jax.random.PRNGKey(0), obs[0], acts[0])
    opt = optax.adam(1e-2)

    def cost(p):
        q_tm1 = jax.vmap(lambda o, a: module.apply(p, o, a))(obs, acts)
        return loss.td_loss(q_tm1, rewards, terminal, q_t, 0.0, p)

    @jax.jit
    def train(params):
        def step(carry, _):
            p, s = carry
            (c, _), g = jax.value_and_grad(cost, has_aux=True)(p)
            updates, s = opt.update(g, s, p)
            return (optax.apply_updates(p, updates), s), c

        (params, _), costs = jax.lax.scan(step, (params, opt.init(params)), None, length=1500)
        return params, costs

    start = float(cost(params)[0])
    params, costs = train(params)
    q = jax.vmap(lambda o, a: module.apply(params, o, a))(obs, acts)
    assert start > 0.05  # there was something to learn
    assert float(costs[-1]) < 1e-4
    np.testing.assert_allclose(q, rewards, atol=1e-2)


# ------------------------------------------------------------------------- rooms (Sec. 2.4.1)

# Figure 4: R[state, action]; the action is the room moved into, -1 where there is no door.
ROOMS_R = np.array(
    [
        [-1, -1, -1, -1, 0, -1],
        [-1, -1, -1, 0, -1, 100],
        [-1, -1, -1, 0, -1, -1],
        [-1, 0, 0, -1, 0, -1],
        [0, -1, -1, 0, -1, 100],
        [-1, 0, -1, -1, 0, 100],
    ],
    np.float32,
)
# Figure 5: the converged Q-matrix, normalised to a maximum of 100 and rounded.
ROOMS_Q = np.array(
    [
        [0, 0, 0, 0, 80, 0],
        [0, 0, 0, 64, 0, 100],
        [0, 0, 0, 64, 0, 0],
        [0, 80, 51, 0, 80, 0],
        [64, 0, 0, 64, 0, 100],
        [0, 80, 0, 0, 80, 100],
    ]
)
GOAL = 5


def _learn_rooms(goal_is_terminal: bool, steps: int = 3000, seed: int = 0) -> np.ndarray:
    """Tabular Q-learning on the rooms through replay, explore and td_target (Appendix A).

    Each step the agent moves through a door (epsilon-greedy on the table), the transition goes
    into the replay buffer, and a sampled minibatch sets Q(s, a) to its TD target, the paper's
    Eq. 1 (a learning rate of one). Reaching room 5 ends the episode and restarts in a random
    room; whether that transition bootstraps is ``goal_is_terminal``.
    """
    valid = jnp.asarray(ROOMS_R >= 0)
    rewards = jnp.asarray(np.maximum(ROOMS_R, 0.0))

    def random_door(key, s):
        return jax.random.choice(key, 6, p=valid[s] / valid[s].sum()).astype(jnp.int32)

    def best_q(q, s):
        return jnp.max(jnp.where(valid[s], q[s], -jnp.inf))

    example = {
        "s": jnp.int32(0),
        "a": jnp.int32(0),
        "r": jnp.float32(0),
        "terminal": jnp.bool_(False),
    }
    batch = 16

    def step(carry, t):
        q, buf, s, key = carry
        key, k_explore, k_rand, k_sample, k_reset = jax.random.split(key, 5)
        greedy = jnp.argmax(jnp.where(valid[s], q[s], -jnp.inf)).astype(jnp.int32)
        explorer = explore.make_epsilon_greedy(1.0, 0.3, steps // 2, lambda k: random_door(k, s))
        a, _ = explorer(k_explore, greedy, t)
        transition = {
            "s": s,
            "a": a,
            "r": rewards[s, a],
            "terminal": jnp.logical_and(goal_is_terminal, a == GOAL),
        }
        buf = replay.add(buf, jax.tree.map(lambda x: x[None], transition), jnp.array([True]))

        mb = replay.sample(buf, k_sample, batch)
        q_next = jax.vmap(best_q, in_axes=(None, 0))(q, mb["a"])  # the next room is the action
        target = loss.td_target(mb["r"], mb["terminal"], q_next, 0.8)
        learn = replay.can_sample(buf, batch)
        # Duplicate (s, a) rows in a minibatch carry identical targets, so the scatter is exact.
        q = jnp.where(learn, q.at[mb["s"], mb["a"]].set(target), q)

        s_next = jnp.where(a == GOAL, jax.random.randint(k_reset, (), 0, 6), a).astype(jnp.int32)
        return (q, buf, s_next, key), None

    @jax.jit
    def run(key):
        k_start, key = jax.random.split(key)
        carry = (
            jnp.zeros((6, 6), jnp.float32),
            replay.init(example, 512),
            jax.random.randint(k_start, (), 0, 6).astype(jnp.int32),
            key,
        )
        (q, buf, _, _), _ = jax.lax.scan(step, carry, jnp.arange(steps))
        return q, buf

    q, buf = run(jax.random.PRNGKey(seed))
    assert int(buf.size) == 512  # the ring filled and wrapped
    return np.asarray(q)


def test_rooms_converge_to_the_papers_q_matrix():
    q = _learn_rooms(goal_is_terminal=False)
    # The goal room's self-door bootstraps on itself: Q(5, 5) = 100 + 0.8 Q(5, 5) = 500.
    assert q[5, 5] == pytest.approx(500.0, rel=1e-4)
    assert q[3, 2] == pytest.approx(256.0, rel=1e-4)
    np.testing.assert_array_equal(np.rint(100 * q / q.max()).astype(int), ROOMS_Q)
    assert np.all(q[ROOMS_R < 0] == 0.0)  # doors that do not exist are never learned

    # Using the table alone: 2 -> 3 -> (1 or 4) -> 5, three moves, as the paper reads it.
    room, path = 2, [2]
    while room != GOAL:
        room = int(np.argmax(np.where(ROOMS_R[room] >= 0, q[room], -np.inf)))
        path.append(room)
    assert path in ([2, 3, 1, 5], [2, 3, 4, 5])


def test_rooms_with_a_terminal_goal_give_the_same_matrix_unnormalised():
    # Entering room 5 ends the future (gamma zeroed): Q(., 5) = 100, and the rest scale by 0.8.
    q = _learn_rooms(goal_is_terminal=True, seed=1)
    np.testing.assert_allclose(q.max(), 100.0, rtol=1e-5)
    np.testing.assert_array_equal(np.rint(q).astype(int), ROOMS_Q)


# -------------------------------------------------------------------------------- exploration


def test_epsilon_greedy_extremes_and_rate():
    keys = jax.random.split(jax.random.PRNGKey(0), 2000)
    greedy = {"code": jnp.uint32(0b01_10), "id": jnp.int32(4)}
    random = {"code": jnp.uint32(0b10_10_10), "id": jnp.int32(1)}
    run = jax.jit(jax.vmap(explore.epsilon_greedy, in_axes=(0, None, None, None)))

    action, explored = run(keys, greedy, random, 0.0)
    assert not bool(explored.any())
    np.testing.assert_array_equal(action["code"], 0b01_10)
    np.testing.assert_array_equal(action["id"], 4)
    assert action["code"].dtype == jnp.uint32 and action["id"].dtype == jnp.int32

    action, explored = run(keys, greedy, random, 1.0)
    assert bool(explored.all())
    np.testing.assert_array_equal(action["code"], 0b10_10_10)
    np.testing.assert_array_equal(action["id"], 1)

    action, explored = run(keys, greedy, random, 0.25)
    assert float(explored.mean()) == pytest.approx(0.25, abs=0.03)
    # The flag says exactly which rows were replaced.
    np.testing.assert_array_equal(action["id"], np.where(explored, 1, 4))


def test_linear_epsilon_hand_values():
    values = [float(explore.linear_epsilon(s, 1.0, 0.1, 100)) for s in (0, 25, 50, 100, 250)]
    np.testing.assert_allclose(values, [1.0, 0.775, 0.55, 0.1, 0.1], rtol=1e-6)
    assert float(explore.linear_epsilon(jnp.uint32(40), 0.5, 0.5, 10)) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="0"):
        explore.linear_epsilon(0, 1.0, 0.1, 0)
    with pytest.raises(ValueError, match="1.5"):
        explore.make_epsilon_greedy(1.5, 0.1, 10, actions.random_code)


def test_make_epsilon_greedy_explorer():
    explorer = explore.make_epsilon_greedy(1.0, 0.0, 100, actions.random_code)
    keys = jax.random.split(jax.random.PRNGKey(3), 500)
    greedy = jnp.uint32(0)
    run = jax.jit(jax.vmap(explorer, in_axes=(0, None, None)))

    codes, explored = run(keys, greedy, jnp.int32(0))  # epsilon 1: every action random
    assert bool(explored.all()) and codes.dtype == jnp.uint32
    np.testing.assert_array_equal(actions.invalid_fields(codes), 0)
    assert len(np.unique(np.asarray(codes))) > 450  # 3**15 choices: nearly all distinct

    codes, explored = run(keys, greedy, jnp.int32(100))  # epsilon 0 from the end of the ramp on
    assert not bool(explored.any())
    np.testing.assert_array_equal(codes, 0)

    codes, explored = run(keys, greedy, jnp.int32(50))  # epsilon 0.5
    assert float(explored.mean()) == pytest.approx(0.5, abs=0.07)
    np.testing.assert_array_equal(codes[~np.asarray(explored)], 0)
