"""The Q-network's split first layer, and greedy action selection (paper Sec. 3.6.3, Figure 11)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import actions
from mjxwalk.agent import network, select

OBS_DIM = 11


def _net(hidden=(32, 16), activation="tanh", action_dim=actions.NUM_JOINTS, seed=0):
    module = network.QNetwork(hidden=hidden, activation=activation)
    params = jax.jit(module.init)(
        jax.random.PRNGKey(seed), jnp.zeros(OBS_DIM), jnp.zeros(action_dim, jnp.float32)
    )
    return module, params


# ------------------------------------------------------------------------------------- network


@pytest.mark.parametrize("activation", sorted(network.ACTIVATIONS))
def test_split_first_layer_equals_concatenation(activation):
    module, params = _net(hidden=(64, 32), activation=activation, seed=3)
    # Random biases too (flax initialises them to zero, which would hide a dropped bias).
    # (Test data comes from numpy: eager jax.random calls each compile, which costs seconds.)
    rng = np.random.default_rng(7)
    params = jax.tree.map(
        lambda x: jnp.asarray(x + 0.3 * rng.normal(size=x.shape), x.dtype), params
    )
    obs = jnp.asarray(rng.normal(size=(20, OBS_DIM)), jnp.float32)
    acts = jnp.asarray(rng.integers(-1, 2, size=(20, actions.NUM_JOINTS)), jnp.float32)

    split = jax.jit(jax.vmap(lambda o, a: module.apply(params, o, a)))(obs, acts)
    plain = jax.jit(jax.vmap(lambda o, a: network.concat_q(module, params, o, a)))(obs, acts)
    assert split.shape == (20,)
    assert np.ptp(np.asarray(split)) > 1e-2  # the inputs really produce different Q values
    np.testing.assert_allclose(split, plain, atol=1e-6, rtol=1e-6)

    # embed once + head equals the full call.
    h0 = module.apply(params, obs[0], method=network.QNetwork.embed)
    assert h0.shape == (64,)
    q = module.apply(params, h0, acts[0], method=network.QNetwork.head)
    assert q.shape == ()
    np.testing.assert_allclose(q, split[0], atol=1e-6)


def test_param_tree_and_kernel_helpers():
    module, params = _net(hidden=(8, 4), action_dim=6)
    shapes = jax.tree.map(jnp.shape, params)["params"]
    assert shapes == {
        "state_dense": {"kernel": (OBS_DIM, 8), "bias": (8,)},
        "action_dense": {"kernel": (6, 8)},
        "hidden_dense_0": {"kernel": (8, 4), "bias": (4,)},
        "out_dense": {"kernel": (4, 1), "bias": (1,)},
    }
    kernel_shapes = sorted(k.shape for k in network.kernel_leaves(params))
    assert kernel_shapes == sorted([(OBS_DIM, 8), (6, 8), (8, 4), (4, 1)])
    mask = network.kernel_mask(params)["params"]
    assert mask["state_dense"] == {"kernel": True, "bias": False}
    assert mask["out_dense"] == {"kernel": True, "bias": False}


def test_bad_network_settings_raise():
    with pytest.raises(ValueError, match="'sigmoidish'"):
        network.QNetwork(hidden=(4,), activation="sigmoidish").init(
            jax.random.PRNGKey(0), jnp.zeros(3), jnp.zeros(2)
        )
    with pytest.raises(ValueError, match="at least one"):
        network.QNetwork(hidden=()).init(jax.random.PRNGKey(0), jnp.zeros(3), jnp.zeros(2))


# ------------------------------------------------------------------- joint-by-joint construction


def _choice_index(values):
    """Joint directions (..., 15) -> index into (keep, increase, decrease)."""
    return jnp.where(values > 0, 1, jnp.where(values < 0, 2, 0))


def test_additive_q_gives_the_exact_argmax_over_all_3_to_the_15_actions():
    table = np.random.default_rng(0).normal(size=(actions.NUM_JOINTS, 3)).astype(np.float32)
    table_j = jnp.asarray(table)

    def q_of_action(values):
        return jnp.sum(table_j[jnp.arange(actions.NUM_JOINTS), _choice_index(values)])

    # Every one of the 14,348,907 actions, scored in float64; C order puts joint 0 first.
    all_q = functools.reduce(lambda acc, row: np.add.outer(acc, row).ravel(), table.astype(float))
    assert all_q.shape == (3**15,)
    best = np.unravel_index(np.argmax(all_q), (3,) * actions.NUM_JOINTS)
    best_values = np.array([0.0, 1.0, -1.0])[np.array(best)]

    run = jax.jit(functools.partial(select.greedy_joint_action, q_of_action))
    for seed in range(3):
        code, values, q = run(jax.random.PRNGKey(seed))
        np.testing.assert_array_equal(values, best_values)
        assert int(code) == int(actions.encode(best_values))
        np.testing.assert_allclose(q, all_q.max(), rtol=1e-5)
        assert code.dtype == jnp.uint32 and values.dtype == jnp.float32 and q.dtype == jnp.float32


def _reference_figure_11(q_fn, order):
    """Figure 11 in plain Python: one joint at a time, keep / increase / decrease, first max."""
    values = [0.0] * actions.NUM_JOINTS
    steps = []
    for joint in order:
        scores = []
        for choice in (0.0, 1.0, -1.0):
            candidate = list(values)
            candidate[joint] = choice
            scores.append(float(q_fn(jnp.array(candidate, jnp.float32))))
        best = max(range(3), key=lambda i: (scores[i], -i))  # first of the maxima
        values[joint] = (0.0, 1.0, -1.0)[best]
        steps.append((scores, best))
    return np.array(values, np.float32), steps


def test_network_construction_matches_python_reference_step_by_step():
    module, params = _net(hidden=(64, 64), activation="relu", seed=5)
    obs = jnp.asarray(np.random.default_rng(2).normal(size=OBS_DIM), jnp.float32)
    order = jnp.array([4, 11, 0, 7, 14, 2, 9, 5, 12, 1, 6, 13, 3, 10, 8], jnp.int32)
    full_q = jax.jit(lambda a: module.apply(params, obs, a))  # the un-split network

    ref_values, ref_steps = _reference_figure_11(full_q, [int(j) for j in order])
    # The network is not additive: the reference's choices must not all be keep.
    assert np.count_nonzero(ref_values) >= 3

    code, values, q = jax.jit(select.greedy_from_params_in_order, static_argnums=0)(
        module, params, obs, order
    )
    np.testing.assert_array_equal(values, ref_values)
    assert int(code) == int(actions.encode(jnp.asarray(ref_values)))
    np.testing.assert_allclose(q, full_q(jnp.asarray(ref_values)), atol=1e-5)

    h0 = module.apply(params, obs, method=network.QNetwork.embed)
    _, step_q, step_choice = select.greedy_joint_action_trace(
        lambda a: module.apply(params, h0, a, method=network.QNetwork.head), order
    )
    np.testing.assert_allclose(step_q, np.array([s for s, _ in ref_steps]), atol=1e-5)
    np.testing.assert_array_equal(step_choice, [b for _, b in ref_steps])
    np.testing.assert_allclose(q, step_q[-1, step_choice[-1]])

    # The keyed version uses permutation(key) as its order.
    key = jax.random.PRNGKey(9)
    keyed = select.greedy_from_params(module, params, obs, key)
    ordered = select.greedy_from_params_in_order(
        module, params, obs, jax.random.permutation(key, actions.NUM_JOINTS)
    )
    assert int(keyed[0]) == int(ordered[0])


def _interaction_q(values):
    """Q = a0 + 0.5 a1 - 3 a0 a1: the best choice for one of joints 0, 1 depends on the other."""
    return values[0] + 0.5 * values[1] - 3.0 * values[0] * values[1]


def test_interaction_q_exact_action_and_not_the_independent_argmax():
    # Joint 0 first: a0 = +1 (Q 1 against 0 and -1), then with a0 = +1, a1 = -1 (Q 3.5).
    order = jnp.array([0, 1, *range(2, 15)], jnp.int32)
    code, values, q = select.greedy_joint_action_in_order(_interaction_q, order)
    expected = np.zeros(15, np.float32)
    expected[:2] = [1.0, -1.0]
    np.testing.assert_array_equal(values, expected)
    assert int(code) == 0b10_01  # joint 0 increase (01), joint 1 decrease (10)
    assert float(q) == pytest.approx(3.5)

    # Choosing each joint on its own, the others at keep, gives (+1, +1): Q -1.5, much worse.
    independent = np.zeros(15, np.float32)
    for j in range(15):
        scores = [float(_interaction_q(jnp.zeros(15).at[j].set(c))) for c in (0.0, 1.0, -1.0)]
        independent[j] = (0.0, 1.0, -1.0)[int(np.argmax(scores))]
    np.testing.assert_array_equal(independent[:2], [1.0, 1.0])
    assert not np.array_equal(independent, values)
    assert float(_interaction_q(jnp.asarray(independent))) == pytest.approx(-1.5)


def test_joint_order_follows_the_key_and_can_change_the_action():
    perms = [np.asarray(jax.random.permutation(jax.random.PRNGKey(s), 15)) for s in range(20)]
    for p in perms:
        np.testing.assert_array_equal(np.sort(p), np.arange(15))
    assert not np.array_equal(perms[0], perms[1])

    zero_first = next(s for s, p in enumerate(perms) if list(p).index(0) < list(p).index(1))
    one_first = next(s for s, p in enumerate(perms) if list(p).index(1) < list(p).index(0))
    _, v0, q0 = select.greedy_joint_action(_interaction_q, jax.random.PRNGKey(zero_first))
    _, v1, q1 = select.greedy_joint_action(_interaction_q, jax.random.PRNGKey(one_first))
    np.testing.assert_array_equal(v0[:2], [1.0, -1.0])
    # Joint 1 first: a1 = +1 (Q 0.5), then with a1 = +1, a0 = -1 (Q 2.5), a worse local optimum.
    np.testing.assert_array_equal(v1[:2], [-1.0, 1.0])
    assert float(q0) == pytest.approx(3.5) and float(q1) == pytest.approx(2.5)
    np.testing.assert_array_equal(v0[2:], 0.0)  # ties go to keep
    np.testing.assert_array_equal(v1[2:], 0.0)


def test_greedy_from_params_vmaps_over_states_and_keys():
    module, params = _net(hidden=(16,), activation="elu")
    obs = jnp.asarray(np.random.default_rng(0).normal(size=(6, OBS_DIM)), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(1), 6)
    codes, values, qs = jax.jit(
        jax.vmap(lambda o, k: select.greedy_from_params(module, params, o, k))
    )(obs, keys)
    assert codes.shape == (6,) and codes.dtype == jnp.uint32
    assert values.shape == (6, 15) and qs.shape == (6,)
    np.testing.assert_array_equal(actions.decode(codes), values)
    direct = jax.vmap(lambda o, a: module.apply(params, o, a))(obs, values)
    np.testing.assert_allclose(qs, direct, atol=1e-5)


# --------------------------------------------------------------------------- discrete actions


def test_best_discrete_action_is_the_argmax_over_six():
    scores = jnp.array([0.3, -1.0, 2.5, 2.5, 0.0, 1.0])
    action_id, onehot, q = select.best_discrete_action(lambda h: scores @ h, 6)
    assert int(action_id) == 2  # ties go to the lowest id
    np.testing.assert_array_equal(onehot, np.eye(6)[2])
    assert float(q) == pytest.approx(2.5)
    assert action_id.dtype == jnp.int32 and onehot.dtype == jnp.float32

    module, params = _net(hidden=(16, 16), action_dim=6, seed=4)
    obs = jnp.asarray(np.random.default_rng(0).normal(size=(8, OBS_DIM)), jnp.float32)
    all_q = jax.jit(jax.vmap(lambda o: jax.vmap(lambda h: module.apply(params, o, h))(jnp.eye(6))))(
        obs
    )
    action_id, onehot, q = jax.jit(
        jax.vmap(lambda o: select.best_discrete_from_params(module, params, o, 6))
    )(obs)
    np.testing.assert_array_equal(action_id, np.argmax(all_q, axis=1))
    assert len(set(np.asarray(action_id).tolist())) >= 2  # not one id for every state
    np.testing.assert_array_equal(onehot, np.eye(6)[np.asarray(action_id)])
    np.testing.assert_allclose(q, np.max(all_q, axis=1), atol=1e-6)

    with pytest.raises(ValueError, match="0"):
        select.best_discrete_action(lambda h: h[0], 0)
