"""``make_train(cfg)``: the whole act-store-sample-update cycle as one jitted, scanned chunk.

``Trainer.init(key)`` builds a ``TrainState``; ``Trainer.chunk(state)`` runs
``train.iterations_per_chunk`` iterations inside one ``lax.scan``, each of which

1. selects an action for every env with the acting parameters (the greedy per-joint builder of
   Sec. 3.6.3 at the low level) and lets the explorer replace some (Sec. 3.6.4);
2. steps every env (``vmap`` of the env's pure ``step``);
3. adds the valid transitions to the replay memory (``invalid`` ones, from non-finite physics,
   never enter it);
4. runs ``train.updates_per_iteration`` TD updates on minibatches sampled from it (or, with
   ``train.mode: paper``, one update per new transition in arrival order, with no replay);
5. refreshes the acting parameters every ``agent.acting_refresh`` updates (Sec. 3.6.7).

There is no host round-trip inside a chunk; it returns per-chunk sums that the host loop
(``mjxwalk.train``) turns into means, plus a uniform sample of the episodes that finished.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from mjxwalk import parallel
from mjxwalk.agent import anneal, explore, factorised, loss, nstep, replay, select
from mjxwalk.agent.network import QNetwork
from mjxwalk.config import Config
from mjxwalk.env import actions, macro, observe
from mjxwalk.env.low_level import EnvState, LowLevelEnv


@struct.dataclass
class Transition:
    obs: jax.Array  # (D,) state the action was taken in
    action: jax.Array  # uint32 code (low level) or int32 id (high level)
    reward: jax.Array  # () scaled reward
    next_obs: jax.Array  # (D,) the state reached, before any auto-reset
    terminal: jax.Array  # () bool: no bootstrap (fell or reached the goal)
    shaped: jax.Array  # () bool: the action came from a shaping demonstration (Sec. 3.6.4)
    # () float32, the bootstrap factor of an n-step transition (``agent.n_step`` > 1; it then
    # replaces gamma * (1 - terminal)); None for the one-step transitions of Eq. 6
    discount: jax.Array | None = None


class Acted(NamedTuple):
    """``Trainer.act``'s choice for a batch of envs, and where it came from."""

    action: jax.Array
    explored: jax.Array  # bool: not the greedy action, by the explorer's or shaping's choice
    attempted: jax.Array  # bool: the safeguard judged the chosen action dangerous
    shaped: jax.Array  # bool: a shaping demonstration's action (possibly mutated)
    demo_match: jax.Array  # bool: on a shaped step, the greedy action equals the demonstration's
    demo_joint_match: jax.Array  # float32: on a shaped step, the fraction of joints that agree


@struct.dataclass
class TrainState:
    params: dict
    acting_params: dict  # the copy the envs act with, refreshed every acting_refresh updates
    target_params: dict  # Q(s', .) of the TD target; equal to params when target_refresh is 0
    opt_state: optax.OptState
    replay: replay.GroupedReplay
    env: EnvState  # batched
    key: jax.Array
    updates: jax.Array  # int32: optax steps taken (2**31 of them would take years)
    iterations: jax.Array  # int32: batched env steps taken
    env_steps: jax.Array  # uint32 (2,): (high, low) words of agent steps summed over envs
    episodes: jax.Array  # uint32 (2,): finished episodes, as a 64-bit count
    skipped_updates: jax.Array  # int32: updates dropped for a non-finite loss or gradient
    coverage: jax.Array  # uint8 (3**15,) at the low level: 1 for each action taken at least once
    # every env's last agent.n_step transitions (mjxwalk.agent.nstep); None for one-step returns
    window: nstep.Window | None = None


def make_transition(
    before: EnvState, action: jax.Array, after: EnvState, shaped: jax.Array | None = None
) -> Transition:
    """The transition of one step. ``next_obs`` is the observation the step reached
    (``final_obs``), never the next episode's first one, so a time-limit truncation bootstraps
    from where the robot really was; only ``terminal`` (fell or reached the goal) stops the
    bootstrap."""
    return Transition(
        obs=before.obs,
        action=action,
        reward=after.reward,
        next_obs=after.final_obs,
        terminal=after.terminal,
        shaped=jnp.zeros_like(after.terminal) if shaped is None else shaped,
    )


def add_u64(counter: jax.Array, amount: jax.Array) -> jax.Array:
    """Adds a non-negative ``amount`` (< 2**32) to a (high, low) uint32 pair, carrying."""
    low = counter[1] + amount.astype(jnp.uint32)
    carry = (low < counter[1]).astype(jnp.uint32)
    return jnp.stack([counter[0] + carry, low])


def u64_value(counter) -> int:
    """The Python int of a (high, low) uint32 pair."""
    high, low = (int(v) for v in np.asarray(counter))
    return (high << 32) | low


@dataclasses.dataclass(frozen=True)
class ActionSpace:
    """What the trainer needs to know of a phase's actions."""

    num_values: int  # width of the network's action input
    num_actions: int
    #: (module, params, scaled obs, key) -> (action, values, q), unbatched
    greedy: Callable
    random: Callable  # key -> action
    values: Callable  # action -> the network's action input
    index: Callable | None  # action -> int32 in [0, num_actions), for the coverage map
    dtype: type = jnp.uint32  # of an action in the replay memory


def base3_index(code: jax.Array) -> jax.Array:
    """The low-level action's index in [0, 3**15): joint i's choice (keep 0, increase 1,
    decrease 2) is its base-3 digit i. Invalid fields count as keep."""
    fields = actions.fields(code)
    digits = jnp.where(fields == actions.INVALID, 0, fields).astype(jnp.int32)
    powers = jnp.asarray(3 ** np.arange(actions.NUM_JOINTS), jnp.int32)
    return jnp.sum(digits * powers)


LOW_LEVEL_ACTIONS = ActionSpace(
    num_values=actions.NUM_JOINTS,
    num_actions=actions.NUM_ACTIONS,
    greedy=select.greedy_from_params,
    random=actions.random_code,
    values=actions.decode,
    index=base3_index,
)

#: The same actions scored by a factorised network (``agent.value: factorised``): exact argmax.
FACTORISED_ACTIONS = dataclasses.replace(LOW_LEVEL_ACTIONS, greedy=factorised.greedy_from_params)


def _best_step_action(module, params, obs, key, allowed=None):
    del key  # the exact argmax needs no randomness
    return select.best_discrete_from_params(module, params, obs, macro.NUM_ACTIONS, allowed)


#: The high and mixed levels' six ids, one-hot to the network, scored exactly (Sec. 3.4.1).
STEP_ACTIONS = ActionSpace(
    num_values=macro.NUM_ACTIONS,
    num_actions=macro.NUM_ACTIONS,
    greedy=_best_step_action,
    random=lambda key: jax.random.randint(key, (), 0, macro.NUM_ACTIONS, jnp.int32),
    values=lambda a: jax.nn.one_hot(a, macro.NUM_ACTIONS, dtype=jnp.float32),
    index=lambda a: jnp.asarray(a, jnp.int32),
    dtype=jnp.int32,
)


@struct.dataclass
class ChunkSums:
    """Per-chunk sums on the device; the host divides (``Trainer.summarise``)."""

    updates: jax.Array
    skipped: jax.Array
    loss: jax.Array
    q: jax.Array
    td_abs: jax.Array
    transitions: jax.Array  # valid ones
    invalid: jax.Array
    invalid_action_fields: jax.Array
    dangerous: jax.Array  # actions the safeguard judged dangerous (replaced under safe mode)
    explored: jax.Array
    shaped: jax.Array  # transitions whose action came from a demonstration
    shaped_reward: jax.Array  # their summed reward (valid ones)
    demo_match: jax.Array  # shaped steps whose greedy action equals the demonstration's
    demo_joint_match: jax.Array  # their summed fraction of agreeing joints
    reward: jax.Array
    terms: dict
    episodes: jax.Array
    episode_return: jax.Array
    falls: jax.Array
    fall_actions: jax.Array
    goals: jax.Array
    weight_shifts: jax.Array  # finished episodes that reached the weight-shift milestone


@struct.dataclass
class EpisodeSample:
    """Up to ``episodes_per_chunk`` finished episodes, uniformly sampled by random priority."""

    priority: jax.Array  # (C,) -1 marks an empty slot
    steps: jax.Array
    fell: jax.Array
    reached_goal: jax.Array
    total_return: jax.Array
    distance: jax.Array
    truncated: jax.Array
    dangerous: jax.Array
    weight_shifted: jax.Array


def make_env(cfg: Config, mj_model=None, mjx_model=None):
    """The env of the config's phase: ``LowLevelEnv`` or ``StepLevelEnv`` (high, mixed)."""
    if cfg.phase == "low_level":
        return LowLevelEnv(cfg, mj_model, mjx_model)
    from mjxwalk.env.step_level import StepLevelEnv

    return StepLevelEnv(cfg, mj_model, mjx_model)


class Trainer:
    """The pure functions of one training config (see the module docstring).

    With a ``mesh`` (``mjxwalk.parallel.make_mesh``) the env batch and the replay memory are
    sharded over its ``data`` axis and everything else replicated (``state_sharding``); jit the
    functions with ``jit_init`` and ``jit_chunk``. Without one, nothing is sharded.
    """

    def __init__(self, cfg: Config, env=None, mesh=None, shaping=None):
        if cfg.env.num_envs == "auto":
            raise ValueError("resolve the config (mjxwalk.config.resolve) before make_train")
        self.cfg = cfg
        self.mesh = mesh
        self.groups = parallel.replay_groups(cfg)
        if mesh is not None:
            parallel.check_divisible(cfg, mesh.size)
        self.env = env if env is not None else make_env(cfg)
        low = cfg.phase == "low_level"
        a = cfg.agent
        if a.value == "factorised":
            self.space = FACTORISED_ACTIONS
            self.network = factorised.FactorisedQNetwork(
                hidden=tuple(a.hidden), activation=a.activation, layer_norm=a.layer_norm
            )
        else:
            self.space = LOW_LEVEL_ACTIONS if low else STEP_ACTIONS
            self.network = QNetwork(
                hidden=tuple(a.hidden), activation=a.activation, layer_norm=a.layer_norm
            )
        self.num_envs = int(cfg.env.num_envs)
        self.obs_scale = jnp.asarray(self.env.observation_scale())
        self.metric_names = tuple(self.env.reward_metrics)
        self.safe_mode = cfg.steps.safe_mode
        self.optimizer = self._optimizer()
        t, st = cfg.train, cfg.steps
        if st.explorer == "annealing" and not low:
            self.explorer = anneal.make_annealing(
                st.anneal_iterations,
                st.anneal_temperature_start,
                st.anneal_temperature_end,
                st.anneal_decay_updates,
                self.env.gait.step_length,
                self.env.gait.turn_angle,
            )
        else:
            self.explorer = explore.make_epsilon_greedy(
                t.epsilon_start, t.epsilon_end, t.epsilon_decay_updates, self.space.random
            )
        # mjxwalk.shaping.explorer.Shaping, or None: overrides the explorer's action when it fires
        self.shaping = shaping
        if shaping is not None and not low:
            raise ValueError("shaping is for the low level only")
        self.updates_per_chunk_max = t.iterations_per_chunk * (
            self.num_envs if t.mode == "paper" else t.updates_per_iteration
        )

    def _optimizer(self) -> optax.GradientTransformation:
        a = self.cfg.agent
        opt = optax.sgd(a.learning_rate) if a.optimizer == "sgd" else optax.adam(a.learning_rate)
        return optax.chain(optax.clip_by_global_norm(a.grad_clip), opt) if a.grad_clip else opt

    # --- sharding -----------------------------------------------------------------------------

    def _per_shard(self, f, in_specs, out_specs):
        """``f`` run by every device on its own shard (``shard_map``); ``f`` itself without a
        mesh. ``f`` must be one that gives the same rows on a shard as on the whole batch."""
        if self.mesh is None:
            return f
        return jax.shard_map(
            f, mesh=self.mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False
        )

    def _constrain(self, x, spec):
        if self.mesh is None:
            return x
        return jax.lax.with_sharding_constraint(x, NamedSharding(self.mesh, spec))

    def state_sharding(self, state: TrainState) -> TrainState:
        """The ``NamedSharding`` of every leaf of ``state`` (arrays or abstract): the env batch
        and the replay memory split over the ``data`` axis, the rest replicated."""
        rep, data = NamedSharding(self.mesh, P()), NamedSharding(self.mesh, P(parallel.AXIS))
        shardings = jax.tree.map(lambda _: rep, state)
        # train.mode paper keeps a one-slot placeholder memory: replicated
        memory = data if self.cfg.train.mode == "replay" else rep
        # the n-step window's leaves are (n, envs, ...): split on their env axis
        by_env = NamedSharding(self.mesh, P(None, parallel.AXIS))
        return shardings.replace(
            env=jax.tree.map(lambda _: data, state.env),
            replay=jax.tree.map(lambda _: memory, state.replay),
            window=jax.tree.map(lambda x: by_env if len(x.shape) > 1 else rep, state.window),
        )

    def abstract_state(self, key: jax.Array) -> TrainState:
        """``jax.eval_shape`` of ``init``, with each leaf's sharding when there is a mesh (the
        template a checkpoint restores into, re-sharded for this device count)."""
        abstract = jax.eval_shape(self.init, key)
        if self.mesh is None:
            return abstract
        return jax.tree.map(
            lambda a, s: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=s),
            abstract,
            self.state_sharding(abstract),
        )

    def jit_init(self):
        """``init`` jitted, its output laid out by ``state_sharding``."""
        if self.mesh is None:
            return jax.jit(self.init)
        abstract = jax.eval_shape(self.init, jax.random.PRNGKey(0))
        return jax.jit(self.init, out_shardings=self.state_sharding(abstract))

    def jit_chunk(self, donate: bool = True):
        """``chunk`` jitted, the state in and out laid out by ``state_sharding`` and the
        chunk's outputs replicated (every process can read them)."""
        donate_argnums = (0,) if donate else ()
        if self.mesh is None:
            return jax.jit(self.chunk, donate_argnums=donate_argnums)
        sharding = self.state_sharding(jax.eval_shape(self.init, jax.random.PRNGKey(0)))
        rep = NamedSharding(self.mesh, P())
        return jax.jit(
            self.chunk,
            in_shardings=(sharding,),
            out_shardings=(sharding, rep),
            donate_argnums=donate_argnums,
        )

    def _env_step(self, env_state, action, attempted):
        """Every env's step; each device steps its own envs."""
        spec = P(parallel.AXIS)
        return self._per_shard(jax.vmap(self.env.step), (spec, spec, spec), spec)(
            env_state, action, attempted
        )

    # --- construction -------------------------------------------------------------------------

    def init(self, key: jax.Array) -> TrainState:
        key, net_key, env_key = jax.random.split(key, 3)
        # env i resets with key i of the global batch, on whichever device holds it
        env_keys = self._constrain(jax.random.split(env_key, self.num_envs), P(parallel.AXIS))
        env_state = self._per_shard(jax.vmap(self.env.reset), P(parallel.AXIS), P(parallel.AXIS))(
            env_keys
        )
        dummy_obs = jnp.zeros(self.env.observation_size, jnp.float32)
        params = self.network.init(net_key, dummy_obs, jnp.zeros(self.space.num_values))
        example = Transition(
            obs=dummy_obs,
            action=jnp.zeros((), self.space.dtype),
            reward=jnp.float32(0),
            next_obs=dummy_obs,
            terminal=jnp.bool_(False),
            shaped=jnp.bool_(False),
            discount=jnp.float32(0) if self.cfg.agent.n_step > 1 else None,
        )
        window = None
        if self.cfg.agent.n_step > 1:
            one_step = example.replace(discount=None)
            batch = jax.tree.map(lambda x: jnp.zeros((self.num_envs, *x.shape), x.dtype), one_step)
            window = nstep.init(batch, self.cfg.agent.n_step)
        t = self.cfg.train
        capacity = t.replay_capacity if t.mode == "replay" else 1
        coverage_size = self.space.num_actions if self.space.index is not None else 1
        zero64 = jnp.zeros(2, jnp.uint32)
        return TrainState(
            params=params,
            acting_params=params,
            target_params=params,
            opt_state=self.optimizer.init(params),
            replay=replay.init_grouped(example, capacity, self.groups),
            env=env_state,
            key=key,
            updates=jnp.int32(0),
            iterations=jnp.int32(0),
            env_steps=zero64,
            episodes=zero64,
            skipped_updates=jnp.int32(0),
            coverage=jnp.zeros(coverage_size, jnp.uint8),
            window=window,
        )

    # --- learning -----------------------------------------------------------------------------

    def q_values(self, params, obs: jax.Array, action_values: jax.Array) -> jax.Array:
        """Q(s, a) for a batch of raw observations and network action inputs."""
        return jax.vmap(self.network.apply, in_axes=(None, 0, 0))(
            params, self.network_input(obs), action_values
        )

    def network_input(self, obs: jax.Array) -> jax.Array:
        """The raw state, scaled to O(1) and clipped (``observe.low_level_scale``)."""
        return jnp.clip(obs * self.obs_scale, -observe.OBS_CLIP, observe.OBS_CLIP)

    def greedy(self, params, obs: jax.Array, key: jax.Array, allowed: jax.Array | None = None):
        """The greedy action and its Q for a batch of raw observations (one key each); with a
        batch of ``allowed`` masks (the safeguard's), the best allowed action."""
        keys = jax.random.split(key, obs.shape[0])
        if allowed is None:
            return jax.vmap(self.space.greedy, in_axes=(None, None, 0, 0))(
                self.network, params, self.network_input(obs), keys
            )
        return jax.vmap(self.space.greedy, in_axes=(None, None, 0, 0, 0))(
            self.network, params, self.network_input(obs), keys, allowed
        )

    def act(self, params, env_state, key: jax.Array, updates: jax.Array, explore_on: bool = True):
        """Actions for a batch of envs: greedy, then the explorer, then the safeguard.

        Returns an ``Acted``. With shaping, a shaped env takes the demonstration's action
        instead of the explorer's (Sec. 3.6.4); the greedy action is compared with the
        unmutated demonstration's there, the paper's "learned actions were repeated" (Sec. 4.4).
        The safeguard judges the action settled on; with ``steps.safe_mode`` a dangerous one is
        replaced by the best safe action by Q (Sec. 3.3.2.7, 4.2). Either way the attempt is
        returned, so that the env counts it.
        """
        act_key, explore_key = jax.random.split(key)
        shape_key = jax.random.fold_in(key, 2)  # apart, so runs without shaping draw as before
        greedy, _, _ = self.greedy(params, env_state.obs, act_key)
        n = env_state.obs.shape[0]
        action, explored = greedy, jnp.zeros(n, bool)
        shaped, match, joint_match = explored, explored, jnp.zeros(n, jnp.float32)
        if explore_on:
            explore_keys = jax.random.split(explore_key, n)
            action, explored = jax.vmap(self.explorer, in_axes=(0, 0, None, 0))(
                explore_keys, action, updates, env_state
            )
        if explore_on and self.shaping is not None:
            demo_action, shaped, demo = jax.vmap(self.shaping)(
                jax.random.split(shape_key, n), env_state
            )
            action = jnp.where(shaped, demo_action, action)
            explored = explored | shaped
            agree = actions.fields(greedy) == actions.fields(demo)
            match = shaped & jnp.all(agree, axis=-1)
            joint_match = jnp.where(shaped, jnp.mean(agree, axis=-1, dtype=jnp.float32), 0.0)
        attempted = jax.vmap(self.env.dangerous)(env_state, action)
        if self.safe_mode:
            allowed = jax.vmap(self.env.allowed)(env_state)
            safe, _, _ = self.greedy(params, env_state.obs, act_key, allowed)
            action = jnp.where(attempted, safe, action)
        return Acted(action, explored, attempted, shaped, match, joint_match)

    def update_step(self, params, opt_state, target_params, batch: Transition, key: jax.Array):
        """One TD update on a minibatch (Eq. 5-7). Returns the new params and optimiser state
        (unchanged, with ``skipped`` True, when the loss or a gradient is not finite) and the
        loss metrics."""
        a = self.cfg.agent
        if a.double_q:
            # double Q-learning: the online parameters choose a', the target ones score it
            _, next_values, _ = self.greedy(params, batch.next_obs, key)
            q_next = self.q_values(target_params, batch.next_obs, next_values)
        else:
            # max over a' of Q(s', a'), by the same greedy builder the agent acts with
            _, _, q_next = self.greedy(target_params, batch.next_obs, key)
        q_next = jax.lax.stop_gradient(q_next)
        action_values = jax.vmap(self.space.values)(batch.action)

        def cost_fn(p):
            q_tm1 = self.q_values(p, batch.obs, action_values)
            return loss.td_loss(
                q_tm1,
                batch.reward,
                batch.terminal,
                q_next,
                a.gamma,
                p,
                a.l1,
                a.l2,
                discount_t=batch.discount,
            )

        (cost, aux), grads = jax.value_and_grad(cost_fn, has_aux=True)(params)
        finite = jnp.isfinite(cost) & jnp.all(
            jnp.stack([jnp.all(jnp.isfinite(g)) for g in jax.tree.leaves(grads)])
        )
        grads = jax.tree.map(lambda g: jnp.where(finite, g, 0.0), grads)
        deltas, new_opt = self.optimizer.update(grads, opt_state, params)
        new_params = optax.apply_updates(params, deltas)
        keep = lambda new, old: jax.tree.map(lambda n, o: jnp.where(finite, n, o), new, old)  # noqa: E731
        aux = {**aux, "cost": cost}
        return keep(new_params, params), keep(new_opt, opt_state), ~finite, aux

    def _learn(self, ts: TrainState, fresh: Transition, fresh_valid: jax.Array, key):
        """The updates of one iteration: replay minibatches, or the paper's one per transition."""
        t, a = self.cfg.train, self.cfg.agent

        def one_update(carry, inputs):
            params, opt_state, target, updates, sums = carry
            batch, key, active = inputs
            new_p, new_o, skipped, aux = self.update_step(params, opt_state, target, batch, key)
            taken = active & ~skipped
            params = jax.tree.map(lambda n, o: jnp.where(taken, n, o), new_p, params)
            opt_state = jax.tree.map(lambda n, o: jnp.where(taken, n, o), new_o, opt_state)
            updates = updates + taken.astype(jnp.int32)
            if a.target_refresh:
                refresh = taken & (updates % a.target_refresh == 0)
                target = jax.tree.map(lambda n, o: jnp.where(refresh, n, o), params, target)
            else:
                target = params
            w = taken.astype(jnp.float32)
            sums = {
                "updates": sums["updates"] + taken.astype(jnp.int32),
                "skipped": sums["skipped"] + (active & skipped).astype(jnp.int32),
                "loss": sums["loss"] + w * jnp.nan_to_num(aux["td_loss"]),
                "q": sums["q"] + w * jnp.nan_to_num(aux["q_mean"]),
                "td_abs": sums["td_abs"] + w * jnp.nan_to_num(aux["td_error_abs_mean"]),
            }
            return (params, opt_state, target, updates, sums), None

        zeros = {
            "updates": jnp.int32(0),
            "skipped": jnp.int32(0),
            "loss": jnp.float32(0),
            "q": jnp.float32(0),
            "td_abs": jnp.float32(0),
        }
        if t.mode == "paper":
            # one update per new transition, in arrival (env index) order, with no replay
            batches = jax.tree.map(lambda x: x[:, None], fresh)
            keys = jax.random.split(key, self.num_envs)
            inputs = (batches, keys, fresh_valid)
        else:
            ready = ts.replay.size >= max(t.min_replay, 1)
            keys = jax.random.split(key, 2 * t.updates_per_iteration).reshape(
                t.updates_per_iteration, 2, -1
            )
            # (updates, G, minibatch / G): row j of a minibatch comes from group j // (M / G)
            slots = jax.vmap(lambda k: replay.sample_indices(ts.replay, k, t.minibatch))(keys[:, 0])
            slots = self._constrain(slots, P(None, parallel.AXIS))
            # each device gathers its rows from its own groups
            batches = self._per_shard(
                lambda rb, s: jax.vmap(replay.gather, in_axes=(None, 0))(rb, s),
                (P(parallel.AXIS), P(None, parallel.AXIS)),
                P(None, parallel.AXIS),
            )(ts.replay, slots)
            inputs = (batches, keys[:, 1], jnp.broadcast_to(ready, (t.updates_per_iteration,)))
        carry = (ts.params, ts.opt_state, ts.target_params, ts.updates, zeros)
        (params, opt_state, target, updates, sums), _ = jax.lax.scan(one_update, carry, inputs)
        crossed = (updates // a.acting_refresh) != (ts.updates // a.acting_refresh)
        acting = jax.tree.map(lambda n, o: jnp.where(crossed, n, o), params, ts.acting_params)
        ts = ts.replace(
            params=params,
            opt_state=opt_state,
            target_params=target,
            acting_params=acting,
            updates=updates,
            skipped_updates=ts.skipped_updates + sums["skipped"],
        )
        return ts, sums

    # --- the chunk ----------------------------------------------------------------------------

    def _iteration(self, carry, _):
        ts, sums, sample = carry
        key, act_key, learn_key, sample_key = jax.random.split(ts.key, 4)
        acted = self.act(ts.acting_params, ts.env, act_key, ts.updates)
        action = self._constrain(acted.action, P(parallel.AXIS))
        env = self._env_step(ts.env, action, acted.attempted)
        fresh = make_transition(ts.env, action, env, acted.shaped)
        valid = ~env.invalid
        rb, window = ts.replay, ts.window
        if self.cfg.train.mode == "replay":
            stored, keep = fresh, valid
            if window is not None:
                # the n-step transition of each env's step n - 1 iterations ago
                window = nstep.push(window, fresh, env.terminal | env.truncated, valid)
                stored, discount, keep = nstep.emit(window, self.cfg.agent.gamma)
                stored = stored.replace(discount=discount)
            # each device adds its own envs' transitions to its own groups
            spec = P(parallel.AXIS)
            rb = self._per_shard(replay.add_grouped, (spec, spec, spec), spec)(rb, stored, keep)
        ts = ts.replace(env=env, replay=rb, key=key, window=window)
        ts, learn = self._learn(ts, fresh, valid, learn_key)

        coverage = ts.coverage
        if self.space.index is not None:
            coverage = coverage.at[jax.vmap(self.space.index)(action)].set(jnp.uint8(1))
        finished = env.terminal | env.truncated
        n_finished = jnp.sum(finished, dtype=jnp.int32)
        ts = ts.replace(
            coverage=coverage,
            iterations=ts.iterations + 1,
            env_steps=add_u64(ts.env_steps, jnp.uint32(self.num_envs)),
            episodes=add_u64(ts.episodes, n_finished.astype(jnp.uint32)),
        )
        v = valid.astype(jnp.float32)
        fell = finished & env.info.fell
        sums = ChunkSums(
            updates=sums.updates + learn["updates"],
            skipped=sums.skipped + learn["skipped"],
            loss=sums.loss + learn["loss"],
            q=sums.q + learn["q"],
            td_abs=sums.td_abs + learn["td_abs"],
            transitions=sums.transitions + jnp.sum(valid, dtype=jnp.int32),
            invalid=sums.invalid + jnp.sum(env.invalid, dtype=jnp.int32),
            invalid_action_fields=sums.invalid_action_fields
            + jnp.sum(env.metrics.get("invalid_action_fields", jnp.int32(0))),
            dangerous=sums.dangerous + jnp.sum(acted.attempted, dtype=jnp.int32),
            explored=sums.explored + jnp.sum(acted.explored, dtype=jnp.int32),
            shaped=sums.shaped + jnp.sum(acted.shaped, dtype=jnp.int32),
            shaped_reward=sums.shaped_reward + jnp.sum(v * acted.shaped * env.reward),
            demo_match=sums.demo_match + jnp.sum(acted.demo_match, dtype=jnp.int32),
            demo_joint_match=sums.demo_joint_match + jnp.sum(acted.demo_joint_match),
            reward=sums.reward + jnp.sum(v * env.reward),
            terms={k: sums.terms[k] + jnp.sum(v * env.metrics[k]) for k in sums.terms},
            episodes=sums.episodes + n_finished,
            episode_return=sums.episode_return + jnp.sum(finished * env.info.total_return),
            falls=sums.falls + jnp.sum(fell, dtype=jnp.int32),
            fall_actions=sums.fall_actions + jnp.sum(jnp.where(fell, env.info.steps, 0)),
            goals=sums.goals + jnp.sum(finished & env.info.reached_goal, dtype=jnp.int32),
            weight_shifts=sums.weight_shifts
            + jnp.sum(finished & env.info.weight_shifted, dtype=jnp.int32),
        )
        sample = self._sample_episodes(sample, env, finished, sample_key)
        return (ts, sums, sample), None

    def _sample_episodes(self, sample: EpisodeSample, env: EnvState, finished, key):
        """Keeps the ``C`` finished episodes of highest random priority: a uniform sample of all
        the chunk's episodes, without replacement, in fixed memory."""
        priority = jnp.where(finished, jax.random.uniform(key, finished.shape), -1.0)
        info = env.info
        pool = EpisodeSample(
            priority=jnp.concatenate([sample.priority, priority]),
            steps=jnp.concatenate([sample.steps, info.steps]),
            fell=jnp.concatenate([sample.fell, info.fell]),
            reached_goal=jnp.concatenate([sample.reached_goal, info.reached_goal]),
            total_return=jnp.concatenate([sample.total_return, info.total_return]),
            distance=jnp.concatenate([sample.distance, info.distance]),
            truncated=jnp.concatenate([sample.truncated, env.truncated]),
            dangerous=jnp.concatenate([sample.dangerous, info.dangerous]),
            weight_shifted=jnp.concatenate([sample.weight_shifted, info.weight_shifted]),
        )
        _, keep = jax.lax.top_k(pool.priority, sample.priority.shape[0])
        return jax.tree.map(lambda x: x[keep], pool)

    def empty_sums(self) -> ChunkSums:
        zi, zf = jnp.int32(0), jnp.float32(0)
        terms = {name: zf for name in self.metric_names}
        return ChunkSums(
            updates=zi,
            skipped=zi,
            loss=zf,
            q=zf,
            td_abs=zf,
            transitions=zi,
            invalid=zi,
            invalid_action_fields=zi,
            dangerous=zi,
            explored=zi,
            shaped=zi,
            shaped_reward=zf,
            demo_match=zi,
            demo_joint_match=zf,
            reward=zf,
            terms=terms,
            episodes=zi,
            episode_return=zf,
            falls=zi,
            fall_actions=zi,
            goals=zi,
            weight_shifts=zi,
        )

    def empty_sample(self) -> EpisodeSample:
        c = self.cfg.train.episodes_per_chunk
        return EpisodeSample(
            priority=jnp.full(c, -1.0),
            steps=jnp.zeros(c, jnp.int32),
            fell=jnp.zeros(c, bool),
            reached_goal=jnp.zeros(c, bool),
            total_return=jnp.zeros(c, jnp.float32),
            distance=jnp.zeros(c, jnp.float32),
            truncated=jnp.zeros(c, bool),
            dangerous=jnp.zeros(c, jnp.int32),
            weight_shifted=jnp.zeros(c, bool),
        )

    def chunk(self, ts: TrainState) -> tuple[TrainState, dict]:
        """``iterations_per_chunk`` iterations in one scan. Returns the state and a dict with the
        per-chunk ``sums``, the episode ``sample`` and the action ``coverage`` fraction."""
        carry = (ts, self.empty_sums(), self.empty_sample())
        (ts, sums, sample), _ = jax.lax.scan(
            self._iteration, carry, None, length=self.cfg.train.iterations_per_chunk
        )
        coverage = jnp.sum(ts.coverage, dtype=jnp.int32) / self.space.num_actions
        return ts, {"sums": sums, "sample": sample, "coverage": coverage}

    # --- host side ----------------------------------------------------------------------------

    @staticmethod
    def summarise(out: dict) -> dict:
        """Per-chunk means from a chunk's device sums (``None`` where nothing was counted)."""
        s = jax.tree.map(np.asarray, out["sums"])

        def ratio(num, den):
            return float(num) / float(den) if int(den) > 0 else None

        metrics = {
            "loss": ratio(s.loss, s.updates),
            "q_mean": ratio(s.q, s.updates),
            "td_error_abs": ratio(s.td_abs, s.updates),
            "chunk_updates": int(s.updates),
            "skipped_updates_chunk": int(s.skipped),
            "reward_mean": ratio(s.reward, s.transitions),
            "episodes_chunk": int(s.episodes),
            "episode_return_mean": ratio(s.episode_return, s.episodes),
            "actions_before_fall_mean": ratio(s.fall_actions, s.falls),
            "fall_rate": ratio(s.falls, s.episodes),
            "goal_rate": ratio(s.goals, s.episodes),
            "explored_fraction": ratio(s.explored, s.transitions + s.invalid),
            "shaped_fraction": ratio(s.shaped, s.transitions + s.invalid),
            "shaped_reward_mean": ratio(s.shaped_reward, s.shaped),
            "demo_agreement": ratio(s.demo_match, s.shaped),
            "demo_joint_agreement": ratio(s.demo_joint_match, s.shaped),
            "weight_shift_rate": ratio(s.weight_shifts, s.episodes),
            "invalid_transitions": int(s.invalid),
            "invalid_action_fields": int(s.invalid_action_fields),
            "dangerous_attempts": int(s.dangerous),
            "action_coverage": float(out["coverage"]),
        }
        for name, value in s.terms.items():
            metrics[name] = ratio(value, s.transitions)
        return metrics

    @staticmethod
    def episodes(out: dict) -> list[dict]:
        """The sampled finished episodes of a chunk, one dict each (episodes.jsonl lines)."""
        e = jax.tree.map(np.asarray, out["sample"])
        rows = []
        for i in np.flatnonzero(e.priority >= 0):
            rows.append(
                {
                    "actions": int(e.steps[i]),
                    "fell": bool(e.fell[i]),
                    "reached_goal": bool(e.reached_goal[i]),
                    "truncated": bool(e.truncated[i]),
                    "return": float(e.total_return[i]),
                    "final_distance": float(e.distance[i]),
                    "dangerous_attempts": int(e.dangerous[i]),
                    "weight_shifted": bool(e.weight_shifted[i]),
                }
            )
        return rows


def _strip_empty(tree):
    """Orbax cannot store arrays with no elements (MJX data has several): drop them."""
    return jax.tree.map(lambda x: None if np.prod(x.shape) == 0 else x, tree)


def _fill_empty(stripped, template):
    """Puts back the empty arrays ``_strip_empty`` dropped, from the abstract state (with its
    sharding, where it has one)."""
    leaves, treedef = jax.tree.flatten(template)
    kept = iter(jax.tree.leaves(stripped))

    def empty(leaf):
        sharding = getattr(leaf, "sharding", None)
        make = lambda: jnp.zeros(leaf.shape, leaf.dtype)  # noqa: E731
        return jax.jit(make, out_shardings=sharding)() if sharding is not None else make()

    out = [empty(leaf) if np.prod(leaf.shape) == 0 else next(kept) for leaf in leaves]
    return treedef.unflatten(out)


def _lean(state, cfg: Config):
    """``state`` without the parts the config leaves out of checkpoints."""
    if not cfg.train.save_replay:
        state = state.replace(replay=None)
    if not cfg.train.save_env_state:
        # the n-step window holds the envs' last steps: it goes with them
        state = state.replace(env=None, window=None)
    return state


def save_state(ckpts, state: TrainState, cfg: Config) -> None:
    """Saves the state under its update count, without the replay memory when
    ``train.save_replay`` is false (a resumed run refills it) and without the env states when
    ``train.save_env_state`` is false (a resumed run starts fresh episodes).

    The arrays are saved whole, whatever the device count, so any device count can restore them
    (``restore_state`` re-shards them). In a multi-host run every process must call this (the
    sharded arrays are gathered first), and only process 0 writes."""
    lean = parallel.to_host(_strip_empty(_lean(state, cfg)))
    if parallel.is_writer():
        ckpts.save(int(state.updates), lean)


def restore_state(
    ckpts, abstract: TrainState, trainer: Trainer, cfg: Config, step=None, *, refill=True
):
    """The state of checkpoint ``step`` (the latest when None), shaped like ``abstract``.

    With ``abstract`` from ``Trainer.abstract_state`` each array is read straight into this
    trainer's sharding (orbax reads each device's slice), so a checkpoint written on any device
    count resumes on any other that divides the batch sizes.

    With ``refill`` false, the parts the config leaves out of checkpoints stay None (evaluation
    needs only the parameters, and a fresh replay memory and env batch cost memory and a compile).
    """
    template = _lean(abstract, cfg)
    restored = _fill_empty(ckpts.restore(_strip_empty(template), step), template)
    if not refill or (cfg.train.save_replay and cfg.train.save_env_state):
        return restored
    # The left-out parts come from a fresh init; its key is derived from the restored one, so a
    # resumed run's new episodes differ from the first run's.
    fresh = trainer.jit_init()(jax.random.fold_in(restored.key, 1))
    if not cfg.train.save_replay:
        restored = restored.replace(replay=fresh.replay)
    if not cfg.train.save_env_state:
        restored = restored.replace(env=fresh.env, window=fresh.window)
    return restored


def restore_policy(ckpts, abstract: TrainState, step=None) -> TrainState:
    """The parameters and counters of checkpoint ``step`` (the latest when None), read without
    the replay memory and the env states (None in the result): what evaluation needs, and
    readable after a model change that alters the env state's layout."""
    lean = _strip_empty(abstract.replace(env=None, replay=None, window=None))
    return ckpts.restore(lean, step, partial=True)


def make_train(cfg: Config, env: LowLevelEnv | None = None, mesh=None, shaping=None) -> Trainer:
    """The trainer of a resolved config (``mjxwalk.config.resolve``), sharded over ``mesh``
    (``mjxwalk.parallel.make_mesh``) when one is given, shaping with ``shaping``
    (``mjxwalk.shaping.explorer.Shaping``) when one is given."""
    return Trainer(cfg, env, mesh, shaping)


def chunks_needed(trainer: Trainer, total_updates: int) -> int:
    """Chunks that reach ``total_updates`` once the replay memory is warm (a lower bound)."""
    return math.ceil(total_updates / max(1, trainer.updates_per_chunk_max))


__all__ = [
    "ActionSpace",
    "TrainState",
    "Trainer",
    "Transition",
    "add_u64",
    "base3_index",
    "make_train",
    "u64_value",
]
