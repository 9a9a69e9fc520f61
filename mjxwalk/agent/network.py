"""The Q-network: Q(s, a) -> one scalar, from a plain multilayer perceptron (paper Sec. 3.3.3.2).

The paper passes "a vector consisting of the elements of the state and action" through a fully
connected network with a one-element output. A concatenated input ``[s, a]`` times the first
kernel equals ``s @ K_s + a @ K_a``, so the first layer is held as two Dense layers: a state half
(with the bias) and an action half (no bias). The low-level action search (``select.py``) asks
for Q of 45 actions in one state; splitting the layer lets it compute the state half once
(``embed``) and only the cheap action half per candidate (``head``). ``concat_q`` evaluates the
same parameters as one concatenated layer, which the tests use to show the split changes nothing.

Parameters are plain flax variable dicts (``module.init(key, obs, action)``); the per-method entry
points are called with ``module.apply(params, x, method=QNetwork.embed)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp

#: The hidden-layer activations a config may name.
ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "relu": jax.nn.relu,
    "tanh": jnp.tanh,
    "elu": jax.nn.elu,
    "gelu": jax.nn.gelu,
    "swish": jax.nn.swish,
}


def activation_fn(name: str) -> Callable[[jax.Array], jax.Array]:
    """The activation called ``name``.

    Raises:
        ValueError: ``name`` is not one of ``ACTIVATIONS``.
    """
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown activation {name!r}; expected one of {sorted(ACTIVATIONS)}"
        ) from None


class QNetwork(nn.Module):
    """An MLP scoring one (state, action) pair: Q(s, a) -> shape ().

    Attributes:
        hidden: widths of the hidden layers, first to last, e.g. ``(256, 256)``. At least one;
            the first is the split state/action layer.
        activation: name of the hidden activation, one of ``ACTIVATIONS``.

    Inputs are unbatched, obs (D,) float and action (A,) float (A = 15 joint directions for the
    low level, a 6-way one-hot for the high level). One leading batch axis also works, as every
    layer is a Dense, but the trainer vmaps instead.
    """

    hidden: Sequence[int]
    activation: str = "relu"
    layer_norm: bool = False  # beyond the paper: LayerNorm before each hidden activation

    def setup(self) -> None:
        if len(self.hidden) < 1 or any(int(h) < 1 for h in self.hidden):
            raise ValueError(
                f"QNetwork.hidden needs at least one positive width, got {tuple(self.hidden)}"
            )
        self.norms = [nn.LayerNorm() for _ in self.hidden] if self.layer_norm else None
        # Validated here, not at call time, so a bad name fails at init with the name in it.
        self._act = activation_fn(self.activation)
        width0 = int(self.hidden[0])
        self.state_dense = nn.Dense(width0, use_bias=True)
        # No bias: the state half already carries the first layer's single bias.
        self.action_dense = nn.Dense(width0, use_bias=False)
        self.hidden_dense = [nn.Dense(int(h)) for h in self.hidden[1:]]
        self.out_dense = nn.Dense(1)

    def embed(self, obs: jax.Array) -> jax.Array:
        """State half of the first layer, before the activation: obs (D,) or (B, D) -> h0."""
        chex.assert_rank(obs, {1, 2})
        return self.state_dense(obs)

    def head(self, h0: jax.Array, action: jax.Array) -> jax.Array:
        """Q from a state embedding and an action: h0 (..., H0), action (..., A) -> q (...)."""
        chex.assert_equal_rank([h0, action])
        chex.assert_equal_shape_prefix([h0, action], h0.ndim - 1)
        return self.trunk(h0 + self.action_dense(action))

    def trunk(self, pre: jax.Array) -> jax.Array:
        """Everything after the first layer's affine map: pre-activation (..., H0) -> q (...)."""
        x = self._act(self._norm(0, pre))
        for i, layer in enumerate(self.hidden_dense, start=1):
            x = self._act(self._norm(i, layer(x)))
        return jnp.squeeze(self.out_dense(x), axis=-1)

    def _norm(self, i: int, x: jax.Array) -> jax.Array:
        return x if self.norms is None else self.norms[i](x)

    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        """Q(obs, action) -> shape () for unbatched inputs."""
        return self.head(self.embed(obs), action)


def concat_q(module: QNetwork, params: chex.ArrayTree, obs: jax.Array, action: jax.Array):
    """Q(obs, action) with the first layer applied as ONE Dense on ``concat([obs, action])``.

    This is the paper's network literally (Sec. 3.3.3.2); ``QNetwork.__call__`` must agree with it
    to rounding. Only the first layer is recomputed here; the rest runs through ``trunk``.

    Args:
        module: the network definition.
        params: its variables, as returned by ``module.init``.
        obs: float (D,).
        action: float (A,).

    Returns:
        q, float32 of shape ().
    """
    chex.assert_rank([obs, action], 1)
    first = params["params"]
    kernel = jnp.concatenate(
        [first["state_dense"]["kernel"], first["action_dense"]["kernel"]], axis=0
    )
    pre = jnp.concatenate([obs, action]) @ kernel + first["state_dense"]["bias"]
    return module.apply(params, pre, method=QNetwork.trunk)


def is_kernel_path(path: tuple) -> bool:
    """Whether a pytree key path ends in a weight matrix (``kernel``), not a bias.

    The L1/L2 penalty of Eq. 5 is over the weights only ("the multiplicative values in the
    network"), so biases must be told apart by name; shapes would not do (a 1-wide kernel).
    """
    if not path:
        return False
    last = path[-1]
    name = getattr(last, "key", getattr(last, "name", None))
    return name == "kernel"


def kernel_mask(params: chex.ArrayTree) -> chex.ArrayTree:
    """A pytree like ``params`` with True at every kernel leaf and False at every bias.

    Shaped for ``optax.masked`` / ``optax.add_decayed_weights(mask=...)`` as well as for the loss.
    """
    return jax.tree_util.tree_map_with_path(lambda p, _: is_kernel_path(p), params)


def kernel_leaves(params: chex.ArrayTree) -> list[jax.Array]:
    """The weight matrices (kernels) of ``params``, in pytree order; biases left out."""
    with_path, _ = jax.tree_util.tree_flatten_with_path(params)
    return [leaf for path, leaf in with_path if is_kernel_path(path)]
