"""A factorised Q-network for the low level: Q(s, a) is the mean of per-joint utilities (DecQN).

Beyond the paper (``agent.value: factorised``). The paper's network scores one whole action
(Sec. 3.3.3.2), so its best action among 3 ** 15 can only be approximated, by the joint-by-joint
builder of Sec. 3.6.3 (45 network passes). Here one pass gives a utility ``U_j(s, c)`` for each of
the 15 walking joints and each of its three choices c (keep, increase, decrease), and

    Q(s, a) = mean_j U_j(s, a_j).

Since each joint's utility depends on its own choice alone, the argmax over all 3 ** 15 actions
is the per-joint argmax, exactly, and costs one pass. The action code and its meaning are the
paper's (``mjxwalk.actions``); only how the value of an action is computed differs.

The module keeps the paper network's call signature, ``apply(params, obs, action_values)`` ->
Q of shape (), so the trainer's TD loss treats both alike.
"""

from __future__ import annotations

from collections.abc import Sequence

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp

from mjxwalk import actions
from mjxwalk.agent.network import activation_fn
from mjxwalk.agent.select import CHOICES


def choice_index(action_values: jax.Array) -> jax.Array:
    """Joint directions {0, +1, -1} (..., n) -> the index into ``select.CHOICES`` (keep 0,
    increase 1, decrease 2), int32 (..., n)."""
    return jnp.where(action_values > 0, 1, jnp.where(action_values < 0, 2, 0)).astype(jnp.int32)


class FactorisedQNetwork(nn.Module):
    """An MLP torso with one utility per joint and choice: obs (D,) -> U (num_joints, 3).

    Attributes:
        hidden: widths of the hidden layers, first to last (at least one).
        activation: name of the hidden activation (``network.ACTIVATIONS``).
        layer_norm: LayerNorm before each hidden activation.
        num_joints: joints in the action (15 walking joints).
    """

    hidden: Sequence[int]
    activation: str = "relu"
    layer_norm: bool = False
    num_joints: int = actions.NUM_JOINTS

    def setup(self) -> None:
        if len(self.hidden) < 1 or any(int(h) < 1 for h in self.hidden):
            raise ValueError(
                f"FactorisedQNetwork.hidden needs at least one positive width, got"
                f" {tuple(self.hidden)}"
            )
        self._act = activation_fn(self.activation)
        self.hidden_dense = [nn.Dense(int(h)) for h in self.hidden]
        self.norms = [nn.LayerNorm() for _ in self.hidden] if self.layer_norm else None
        self.out_dense = nn.Dense(self.num_joints * CHOICES.shape[0])

    def utilities(self, obs: jax.Array) -> jax.Array:
        """U_j(s, c) for one state: obs (D,) -> float32 (num_joints, 3), choices in ``CHOICES``
        order (keep, increase, decrease)."""
        chex.assert_rank(obs, 1)
        x = obs
        for i, layer in enumerate(self.hidden_dense):
            x = layer(x)
            if self.norms is not None:
                x = self.norms[i](x)
            x = self._act(x)
        return self.out_dense(x).reshape(self.num_joints, CHOICES.shape[0])

    def __call__(self, obs: jax.Array, action_values: jax.Array) -> jax.Array:
        """Q(obs, action) -> shape (): the mean over joints of the chosen utilities."""
        chex.assert_rank([obs, action_values], 1)
        u = self.utilities(obs)
        chosen = jnp.take_along_axis(u, choice_index(action_values)[:, None], axis=1)[:, 0]
        return jnp.mean(chosen)


def best_choices(
    utilities: jax.Array, allowed: jax.Array | None = None
) -> tuple[jax.Array, jax.Array]:
    """The exact argmax of ``mean_j U_j(a_j)``: each joint's best choice.

    Args:
        utilities: float (n, 3), choices in ``CHOICES`` order.
        allowed: optional bool (n, 3), the safeguard's mask; keep is always allowed.

    Returns:
        ``(values float32 (n,) in {0, +1, -1}, q float32 ())``; ties go to keep, then increase,
        as in the greedy builder.
    """
    chex.assert_rank(utilities, 2)
    scored = utilities
    if allowed is not None:
        scored = jnp.where(allowed.at[:, 0].set(True), utilities, -jnp.inf)
    best = jnp.argmax(scored, axis=-1)
    q = jnp.mean(jnp.take_along_axis(scored, best[:, None], axis=1))
    return CHOICES[best], q.astype(jnp.float32)


def greedy_from_params(
    module: FactorisedQNetwork,
    params: chex.ArrayTree,
    obs: jax.Array,
    key: jax.Array,
    allowed: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The best action for one state, with the greedy builder's signature and returns:
    ``(code uint32 (), values float32 (15,), q float32 ())``. ``key`` is unused: the argmax is
    exact, so no joint order is drawn."""
    del key
    u = module.apply(params, obs, method=FactorisedQNetwork.utilities)
    values, q = best_choices(u, allowed)
    return actions.encode(values), values, q
