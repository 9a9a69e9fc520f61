"""The shaping explorer (Sec. 3.6.4): demonstration actions, possibly mutated, instead of the net's.

"Shaping" in the paper fed the learner action sequences recorded from the step generator, then
small mutations of them. Here a ``Shaping`` holds a demonstration set (``codes``: D sequences of
K low-level action codes, and the goal each walked toward) and decides, per env and step:

- which demonstration the episode follows: the one whose goal is nearest the episode's (every
  episode and every demonstration starts at the origin facing +x, so that is the demonstration
  that turns the right way);
- where in it the episode is: the episode's step count, so step k takes demonstration action k,
  and an episode longer than the demonstration (``lengths``: up to where the generator fell) is
  not shaped past its end;
- whether to shape: with ``per: episode``, one coin per episode decides for all of its steps
  (an episode follows the demonstration from its start, the paper's way); with ``per: step``, a
  coin per step. The episode's coin is seeded from its goal, which a fresh episode draws from its
  own key, so it needs no extra state;
- mutation: each joint's choice is replaced, with probability ``mutation``, by one of keep,
  increase and decrease drawn uniformly (so it differs from the demonstration's with probability
  ``mutation * 2 / 3``).

``__call__`` is pure and unbatched (``vmap`` it); the trainer lets it override the action that
epsilon-greedy settled on, and flags the shaped transitions in the replay memory.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjxwalk import actions

PER = ("episode", "step")


@struct.dataclass
class Shaping:
    codes: jax.Array  # uint32 (D, K) the demonstrations' action codes
    goals: jax.Array  # float32 (D, 2) the goal each demonstration walked toward
    lengths: jax.Array | None = None  # int32 (D,) valid actions per row; None: all K
    probability: float = struct.field(pytree_node=False, default=0.5)
    per: str = struct.field(pytree_node=False, default="episode")
    mutation: float = struct.field(pytree_node=False, default=0.0)

    def __post_init__(self):
        if self.per not in PER:
            raise ValueError(f"per must be one of {list(PER)}, got {self.per!r}")
        for name in ("probability", "mutation"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")

    @property
    def length(self) -> int:
        return self.codes.shape[1]

    def demonstration(self, goal: jax.Array) -> jax.Array:
        """int32 (): the demonstration an episode toward ``goal`` follows (the nearest goal)."""
        return jnp.argmin(jnp.sum((self.goals - goal) ** 2, axis=-1)).astype(jnp.int32)

    def demo_action(self, env_state) -> tuple[jax.Array, jax.Array]:
        """``(code, available)``: the demonstration's action at the episode's progress, and
        whether the demonstration is that long."""
        step = env_state.steps
        index = self.demonstration(env_state.goal)
        length = self.length if self.lengths is None else self.lengths[index]
        available = step < length
        return self.codes[index, jnp.clip(step, 0, self.length - 1)], available

    def _episode_coin(self, goal: jax.Array) -> jax.Array:
        # The goal's bits are a fresh draw per episode; folding them in gives a key per episode.
        bits = jax.lax.bitcast_convert_type(goal.astype(jnp.float32), jnp.uint32)
        key = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(0x5A9), bits[0]), bits[1])
        return jax.random.uniform(key)

    def mutate(self, key: jax.Array, code: jax.Array) -> jax.Array:
        """``code`` with each joint's choice redrawn uniformly with probability ``mutation``."""
        if self.mutation == 0.0:
            return code
        flip_key, value_key = jax.random.split(key)
        redraw = jax.random.uniform(flip_key, (actions.NUM_JOINTS,)) < self.mutation
        random = jax.random.randint(value_key, (actions.NUM_JOINTS,), -1, 2)
        return actions.encode(jnp.where(redraw, random, actions.decode(code)))

    @staticmethod
    def agreement(action: jax.Array, demo: jax.Array) -> jax.Array:
        """bool (..., 15): which joints' choices ``action`` shares with the demonstration's."""
        return actions.fields(action) == actions.fields(demo)

    def __call__(self, key: jax.Array, env_state) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``(action, shaped, demo)`` for one env: the (mutated) demonstration action, whether
        to use it instead of the explorer's, and the unmutated demonstration action."""
        coin_key, mutate_key = jax.random.split(key)
        demo, available = self.demo_action(env_state)
        if self.per == "episode":
            coin = self._episode_coin(env_state.goal)
        else:
            coin = jax.random.uniform(coin_key)
        shaped = available & (coin < self.probability)
        return self.mutate(mutate_key, demo), shaped, demo
