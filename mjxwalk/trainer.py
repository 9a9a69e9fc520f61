"""``make_train(cfg)``: the whole act-store-sample-update cycle as one jitted, scanned chunk.

``Trainer.init(key)`` builds a ``TrainState``; ``Trainer.chunk(state)`` runs
``train.iterations_per_chunk`` iterations inside one ``lax.scan``, each of which

1. selects an action for every env with the acting parameters (the greedy per-joint builder of
   Sec. 3.6.3 at the low level) and lets the explorer replace some (Sec. 3.6.4);
2. steps every env (``vmap`` of the env's pure ``step``; the trainer knows an env only by the
   ``mjxwalk.env.base.Env`` protocol, and a phase only by its ``mjxwalk.phases.Phase``: the
   ``agent.spaces.ActionSpace`` it acts in and its explorer);
3. adds the valid transitions to the replay memory (``invalid`` ones, from non-finite physics,
   never enter it);
4. runs ``train.updates_per_iteration`` TD updates on minibatches sampled from it (or, with
   ``train.mode: paper``, one update per new transition in arrival order, with no replay);
5. refreshes the acting parameters every ``agent.acting_refresh`` updates (Sec. 3.6.7).

There is no host round-trip inside a chunk; it returns per-chunk sums and a uniform sample of the
episodes that finished (``mjxwalk.chunk_metrics``), which the host loop (``mjxwalk.host_loop``)
turns into means. Saving and restoring a ``TrainState`` is ``mjxwalk.checkpoint``'s.
"""

from __future__ import annotations

import copy
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from mjxwalk import chunk_metrics, parallel, phases
from mjxwalk.agent import loss, nstep, replay
from mjxwalk.config import Config, Plan, derive
from mjxwalk.env.base import Env, TransitionCore
from mjxwalk.policy import Acted, make_policy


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


@struct.dataclass
class TrainState:
    params: dict
    acting_params: dict  # the copy the envs act with, refreshed every acting_refresh updates
    target_params: dict  # Q(s', .) of the TD target; equal to params when target_refresh is 0
    opt_state: optax.OptState
    replay: replay.GroupedReplay
    env: TransitionCore  # batched
    key: jax.Array
    updates: jax.Array  # int32: optax steps taken (2**31 of them would take years)
    iterations: jax.Array  # int32: batched env steps taken
    env_steps: jax.Array  # uint32 (2,): (high, low) words of agent steps summed over envs
    episodes: jax.Array  # uint32 (2,): finished episodes, as a 64-bit count
    # int32: updates dropped for a non-finite loss or gradient, or because they would have left a
    # parameter or optimiser-state entry non-finite
    skipped_updates: jax.Array
    coverage: jax.Array  # uint8 (3**15,) at the low level: 1 for each action taken at least once
    # every env's last agent.n_step transitions (mjxwalk.agent.nstep); None for one-step returns
    window: nstep.Window | None = None


def make_transition(
    before: TransitionCore,
    action: jax.Array,
    after: TransitionCore,
    shaped: jax.Array | None = None,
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


def all_finite(tree) -> jax.Array:
    """bool (): whether every floating-point leaf of ``tree`` is finite. Integer leaves (an
    optimiser's step count) always are, so they are not looked at."""
    checks = [
        jnp.all(jnp.isfinite(x))
        for x in jax.tree.leaves(tree)
        if jnp.issubdtype(jnp.result_type(x), jnp.inexact)
    ]
    return jnp.all(jnp.stack(checks)) if checks else jnp.bool_(True)


def u64_value(counter) -> int:
    """The Python int of a (high, low) uint32 pair."""
    high, low = (int(v) for v in np.asarray(counter))
    return (high << 32) | low


class Trainer:
    """The pure functions of one training config (see the module docstring).

    With a ``mesh`` (``mjxwalk.parallel.make_mesh``) the env batch and the replay memory are
    sharded over its ``data`` axis and everything else replicated (``state_sharding``); jit the
    functions with ``jit_init`` and ``jit_chunk``. Without one, nothing is sharded.
    """

    def __init__(self, cfg: Config, env: Env, plan: Plan, mesh=None, shaping=None):
        if cfg.env.num_envs == "auto":
            raise ValueError("resolve the config (mjxwalk.config.resolve) before make_train")
        if plan.devices != (1 if mesh is None else mesh.size):
            raise ValueError(f"a plan for {plan.devices} devices, a mesh of {mesh}")
        self.cfg = cfg
        self.mesh = mesh
        self.plan = plan
        self.groups = plan.replay_groups
        self.env = env
        # init's shapes, per key type (``init_shapes``): traced once for the trainer's life
        self._init_shapes: dict = {}
        phase = phases.of(cfg)
        # the greedy choice and the safeguard, shared with evaluation (mjxwalk.policy)
        self.policy = make_policy(cfg, env)
        self.space = self.policy.space
        self.network = self.policy.network
        self.num_envs = self.plan.num_envs
        self.metric_names = tuple(self.env.reward_metrics)
        self.optimizer = self._optimizer()
        self.explorer = phase.explorer(cfg, self.space)
        # mjxwalk.shaping.explorer.Shaping, or None: overrides the explorer's action when it fires
        self.shaping = None
        if shaping is not None:
            self._shape_with(shaping)
        t = cfg.train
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

    def init_shapes(self, key: jax.Array | None = None) -> TrainState:
        """``jax.eval_shape`` of ``init``, traced once per key type: the (global) shapes depend
        on nothing else, and tracing ``init`` (every env's reset, MJX's forward with it) costs
        seconds each time, where a CLI start needs the shapes four times (the memory check, the
        checkpoint template, and the layouts of ``init`` and ``chunk``)."""
        key = jax.random.PRNGKey(0) if key is None else key
        cache_key = (key.shape, str(key.dtype))
        if cache_key not in self._init_shapes:
            self._init_shapes[cache_key] = jax.eval_shape(self.init, key)
        return self._init_shapes[cache_key]

    def with_shaping(self, shaping) -> Trainer:
        """This trainer, shaping with ``shaping`` (``mjxwalk.shaping.explorer.Shaping``): the
        same env, plan and (shared) init shapes, since shaping changes the chunk alone. The run
        folder that holds the demonstrations is claimed after the memory check, which needs
        the trainer, so shaping comes last."""
        shaped = copy.copy(self)
        shaped._shape_with(shaping)
        return shaped

    def _shape_with(self, shaping) -> None:
        if not phases.of(self.cfg).shaping:
            raise ValueError(f"phase {self.cfg.phase} takes no shaping (the low level does)")
        self.shaping = shaping

    def abstract_state(self, key: jax.Array) -> TrainState:
        """``jax.eval_shape`` of ``init``, with each leaf's sharding when there is a mesh (the
        template a checkpoint restores into, re-sharded for this device count)."""
        abstract = self.init_shapes(key)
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
        return jax.jit(self.init, out_shardings=self.state_sharding(self.init_shapes()))

    def jit_chunk(self, donate: bool = True):
        """``chunk`` jitted, the state in and out laid out by ``state_sharding`` and the
        chunk's outputs replicated (every process can read them)."""
        donate_argnums = (0,) if donate else ()
        if self.mesh is None:
            return jax.jit(self.chunk, donate_argnums=donate_argnums)
        sharding = self.state_sharding(self.init_shapes())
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
        params = self.policy.init_params(net_key)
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
        return self.policy.q_values(params, obs, action_values)

    def greedy(self, params, obs: jax.Array, key: jax.Array, allowed: jax.Array | None = None):
        """The greedy action and its Q for a batch (``GreedyPolicy.greedy``)."""
        return self.policy.greedy(params, obs, key, allowed)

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
            agree = self.shaping.agreement(greedy, demo)
            match = shaped & jnp.all(agree, axis=-1)
            joint_match = jnp.where(shaped, jnp.mean(agree, axis=-1, dtype=jnp.float32), 0.0)
        action, attempted = self.policy.safeguard(params, env_state, action, act_key)
        return Acted(action, explored, attempted, shaped, match, joint_match)

    def update_step(self, params, opt_state, target_params, batch: Transition, key: jax.Array):
        """One TD update on a minibatch (Eq. 5-7). Returns the new params and optimiser state
        (unchanged, with ``skipped`` True, when the loss, a gradient, or a new parameter or
        optimiser-state entry is not finite) and the loss metrics."""
        a = self.cfg.agent
        # max over a' of Q(s', a'), approximated by the same greedy builder the agent acts with
        if a.double_q:
            # double Q-learning: the online parameters choose a', the target ones score it
            _, next_values, _ = self.greedy(params, batch.next_obs, key)
            q_next = self.q_values(target_params, batch.next_obs, next_values)
        else:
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
        finite = jnp.isfinite(cost) & all_finite(grads)
        grads = jax.tree.map(lambda g: jnp.where(finite, g, 0.0), grads)
        deltas, new_opt = self.optimizer.update(grads, opt_state, params)
        new_params = optax.apply_updates(params, deltas)
        # A finite loss and gradient can still overflow in the step itself (a huge learning rate
        # times a gradient, or Adam squaring a large one), which would leave every later update
        # non-finite too: judge what the update would leave as well. One isfinite pass over the
        # parameters and the optimiser state, small beside the network's forward and backward.
        finite = finite & all_finite(new_params) & all_finite(new_opt)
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
        sums = chunk_metrics.add(sums, chunk_metrics.Iteration(learn, env, acted, valid))
        sample = chunk_metrics.sample_episodes(sample, env, finished, sample_key)
        return (ts, sums, sample), None

    def chunk(self, ts: TrainState) -> tuple[TrainState, dict]:
        """``iterations_per_chunk`` iterations in one scan. Returns the state and a dict with the
        per-chunk ``sums``, the episode ``sample`` and the action ``coverage`` fraction."""
        carry = (
            ts,
            chunk_metrics.empty_sums(self.metric_names),
            chunk_metrics.empty_sample(self.cfg.train.episodes_per_chunk),
        )
        (ts, sums, sample), _ = jax.lax.scan(
            self._iteration, carry, None, length=self.cfg.train.iterations_per_chunk
        )
        coverage = jnp.sum(ts.coverage, dtype=jnp.int32) / self.space.num_actions
        return ts, {"sums": sums, "sample": sample, "coverage": coverage}


def make_train(cfg: Config, env: Env | None = None, mesh=None, shaping=None) -> Trainer:
    """The trainer of a resolved config (``mjxwalk.config.resolve``) on ``env`` (the phase's
    own, built here, when None), sharded over ``mesh`` (``mjxwalk.parallel.make_mesh``) when one
    is given, shaping with ``shaping`` (``mjxwalk.shaping.explorer.Shaping``) when one is given.

    The run's ``Plan`` is derived here, the one place outside ``mjxwalk.config`` that does, and
    the trainer hands it on (``Trainer.plan``): a command builds one env and one trainer.

    Raises:
        ConfigError: The batch does not split over the mesh's devices.
    """
    plan = derive(cfg, jax.default_backend(), 1 if mesh is None else mesh.size)
    env = env if env is not None else phases.make_env(cfg)
    return Trainer(cfg, env, plan, mesh, shaping)


def chunks_needed(trainer: Trainer, total_updates: int) -> int:
    """Chunks that reach ``total_updates`` once the replay memory is warm (a lower bound)."""
    return math.ceil(total_updates / max(1, trainer.updates_per_chunk_max))


__all__ = [
    "TrainState",
    "Trainer",
    "Transition",
    "add_u64",
    "all_finite",
    "make_train",
    "u64_value",
]
