"""The low-level environment (Sec. 3.6): per-joint commands for the 15 walking joints at 2 Hz.

``LowLevelEnv.reset(key)`` and ``LowLevelEnv.step(state, action)`` are pure and unbatched; the
trainer ``vmap``s them. One ``step`` lasts one command period (0.5 s at the default 2 Hz): it
turns the action into servo targets (the Command Generator, Sec. 3.6.5), holds them over the
physics sub-steps inside one ``lax.scan`` (the Loop Control), then measures the state, the reward
and the end of the episode (End Control), and resets a finished episode in place.
``step_traced`` does the same and also returns the poses in between, for video playback. The env
implements ``mjxwalk.env.base.Env``; its start, goals and measurement are the shared
``mjxwalk.env.scene.Scene``'s.

Episode ends:

- ``terminal``: the robot fell (pelvis below ``fall_pelvis_z`` or torso tilted past
  ``fall_tilt_deg``, checked at the end of each step) or reached the goal (pelvis within
  ``goal_radius`` of it on the ground). The learner does not bootstrap.
- ``truncated``: the time limit, or the goal with ``env.goal_terminal`` false. The learner
  bootstraps from ``final_obs``. With ``env.on_goal: next`` the goal ends nothing: the step that
  reaches it is paid for it, and the next goal is drawn around the pelvis.
- ``invalid``: non-finite physics (qpos, qvel or the observation). The env alone is reset; the
  transition is neither terminal nor bootstrapped and must stay out of replay. Its ``final_obs``
  is zeroed, so no NaN reaches the learner.

After any of them, ``obs`` is the first observation of the next episode and ``final_obs`` the one
the finished episode reached; otherwise the two are equal.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from mjxwalk import actions, sim
from mjxwalk.config import Config, whole_steps
from mjxwalk.env import base, episode, observe, reward
from mjxwalk.env.atlas_env import AtlasEnv

#: ``fold_in``'s data for the key of a goal drawn mid-episode (``env.on_goal: next``).
NEXT_GOAL_STREAM = 1


@struct.dataclass
class EnvState(base.TransitionCore):
    """One low-level episode (no batch axis): the transition core and the low level's own."""

    data: mjx.Data
    goal: jax.Array  # (2,) m, world x, y
    start_distance: jax.Array  # () m, d0 of Eq. 11
    time: jax.Array  # () float32 s of episode time
    history: jax.Array  # (history, 15) float32 past actions in {-1, 0, 1}, newest first
    prev_directions: jax.Array  # (15,) float32 the previous action (for Eq. 13)
    weight_shifted: jax.Array  # () bool: the milestone of ``EpisodeInfo.weight_shifted`` so far


class LowLevelEnv(AtlasEnv):
    """The low-level Atlas environment for one config (pure ``reset`` and ``step``)."""

    def __init__(
        self,
        config: Config,
        mj_model: mujoco.MjModel | None = None,
        mjx_model: mjx.Model | None = None,
    ):
        # the models, tables, sensors, start and measurement the high and mixed levels share
        super().__init__(config, mj_model, mjx_model)
        self.sensors, self.tables = self.scene.sensors, self.scene.tables
        self.reward_metrics = (
            *(f"reward/{k}" for k in reward.term_names(config.reward)),
            "reward/fall",
        )

    @staticmethod
    def timing(config: Config, dt: float) -> tuple[int, int, float]:
        """One env step is one command period (``1 / env.control_hz``, a whole number of physics
        steps), an episode lasts ``env.episode_seconds``, and the reward spans
        ``reward.max_total``."""
        substeps = whole_steps("config.env", 1.0 / config.env.control_hz, dt)
        max_steps = math.ceil(config.env.episode_seconds / (substeps * dt) - 1e-9)
        return substeps, max_steps, config.reward.max_total

    # --- pieces -------------------------------------------------------------------------------

    def measure(self, data: mjx.Data, goal: jax.Array) -> observe.Features:
        """The scene's measurement (``Scene.measure``)."""
        return self.scene.measure(data, goal)

    def command(self, data: mjx.Data, directions: jax.Array) -> jax.Array:
        """The Command Generator (Sec. 3.6.5): the new ``ctrl`` for an action's directions.

        A joint told to increase or decrease gets its measured angle (or, with
        ``command_base: target``, its previous target) plus or minus ``step_fraction`` of its
        range, clipped to the range. A kept joint holds its previous target (or, with
        ``keep_target: measured``, takes its measured angle). With ``command_base: stand`` the
        target is the stand pose plus the direction times ``step_fraction`` of the range: a
        bounded offset that needs no memory of earlier actions, so keep means the stand angle.
        The neck and arms hold the stand pose.
        """
        env, t = self.config.env, self.tables
        span = t.walking_range[:, 1] - t.walking_range[:, 0]
        if env.command_base == "stand":
            target = jnp.clip(
                t.stand_ctrl[t.walking_actuators] + directions * (env.step_fraction * span),
                t.walking_range[:, 0],
                t.walking_range[:, 1],
            )
        else:
            measured = data.qpos[t.walking_qpos_adr]
            previous = data.ctrl[t.walking_actuators]
            base = measured if env.command_base == "measured" else previous
            moved = jnp.clip(
                base + directions * (env.step_fraction * span),
                t.walking_range[:, 0],
                t.walking_range[:, 1],
            )
            kept = previous if env.keep_target == "hold" else measured
            target = jnp.where(directions != 0, moved, kept)
        ctrl = data.ctrl.at[t.walking_actuators].set(target)
        return ctrl.at[t.held_actuators].set(t.stand_ctrl[t.held_actuators])

    def _physics(self, data: mjx.Data, every: int | None = None):
        """The physics sub-steps of one command period, then one forward pass.

        Args:
            data: The state after the new ``ctrl`` is set.
            every: With None (what ``step`` uses), no trace. Otherwise ``qpos`` is also recorded
                after sub-steps ``every``, ``2 * every``, ..., ``substeps``; it must divide
                ``substeps``.

        Returns:
            ``(data, trace)``: ``trace`` is None, or float (substeps // every, nq).
        """

        def substep(d, _):
            return sim.physics_step(self.mjx_model, d), None

        if every is None:
            # step's own program: one flat scan, exactly as before tracing existed
            data, _ = jax.lax.scan(substep, data, None, length=self.substeps)
            trace = None
        else:

            def block(d, _):
                d, _ = jax.lax.scan(substep, d, None, length=every)
                return d, d.qpos

            data, trace = jax.lax.scan(block, data, None, length=self.substeps // every)
        # mjx.step leaves the derived quantities (body poses, contacts, forces, accelerations) at
        # the state before its last integration; one forward pass (about 1% of the 100 steps)
        # makes everything the observation reads belong to the final qpos and qvel.
        return sim.physics_forward(self.mjx_model, data), trace

    def _next_goal(self, state: EnvState, data: mjx.Data, features, reached):
        """``env.on_goal: next``: where ``reached``, a fresh goal around the pelvis (drawn as an
        episode's first, ``Scene.sample_goal``) with its distance as Eq. 11's d0, and
        ``features`` with the goal's distance and angle measured to it; elsewhere all as they
        were. The goal's key is folded from the state's, apart from the split ``finish`` makes.

        Returns ``(goal, start_distance, features)``."""
        pelvis = self.atlas.pelvis_body
        key = jax.random.fold_in(state.key, NEXT_GOAL_STREAM)
        fresh = self.scene.sample_goal(key, data.xpos[pelvis, :2])
        goal = jnp.where(reached, fresh, state.goal)
        distance, angle = observe.goal_geometry(data.xpos[pelvis], data.xmat[pelvis], goal)
        start_distance = jnp.where(reached, distance, state.start_distance)
        return goal, start_distance, features.replace(goal_distance=distance, goal_angle=angle)

    def _rewards(self, features, directions, previous, time_s, start_distance, prev_distance):
        t = self.tables
        return reward.reward_terms(
            time_s=time_s,
            start_distance=start_distance,
            distance=features.goal_distance,
            angle=features.goal_angle,
            directions=directions,
            previous_directions=previous,
            com_xy=features.com[:2],
            support_xy=features.support_xy,
            support_mask=features.support_mask,
            walking_angles=features.joint_pos[t.walking],
            walking_range=t.walking_range,
            walking_torques=features.joint_torque[t.walking],
            walking_effort=t.walking_effort,
            cfg=self.config.reward,
            previous_distance=prev_distance,
            period=self.period,
        )

    def observe(self, features: observe.Features, history: jax.Array) -> jax.Array:
        """The state vector of ``features`` and the action ``history``, its positions in
        ``env.observation_frame``, the goal seen at most ``env.goal_sight`` away
        (``observe.low_level_observation``)."""
        env = self.config.env
        return observe.low_level_observation(
            features, history, env.observation_frame, env.goal_sight
        )

    def observation_scale(self) -> np.ndarray:
        """The per-entry scale to O(1) of the state vector (``observe.low_level_scale``)."""
        env = self.config.env
        return observe.low_level_scale(self.atlas.effort_limit, env.history, env.observation_frame)

    # --- the safeguard (Sec. 3.3.2.7) ------------------------------------------------------------

    def allowed(self, state: EnvState) -> jax.Array:
        """bool (15, 3): keep / increase / decrease per walking joint that the safeguard allows.

        A joint already past an Eq. 15 threshold (``reward.angle_margin`` of its range in from a
        limit) may not move further towards that limit; keep is always allowed.
        """
        t = self.tables
        angles = state.data.qpos[t.walking_qpos_adr]
        lower, upper, _ = reward.angle_thresholds(
            jnp.asarray(t.walking_range), self.config.reward.angle_margin
        )
        ones = jnp.ones_like(angles, dtype=bool)
        return jnp.stack([ones, angles <= upper, angles >= lower], axis=-1)

    def dangerous(self, state: EnvState, action: jax.Array) -> jax.Array:
        """Whether ``action`` moves any walking joint further past its Eq. 15 threshold."""
        fields = actions.fields(action)
        choice = jnp.where(fields == actions.INVALID, 0, fields).astype(jnp.int32)
        barred = ~jnp.take_along_axis(self.allowed(state), choice[:, None], axis=1)[:, 0]
        return jnp.any(barred)

    def dangerous_directions(self, state: EnvState, directions: jax.Array) -> jax.Array:
        """``dangerous`` for real-valued ``directions`` (15,): whether any walking joint past an
        Eq. 15 threshold is told to move further towards that limit (a positive direction past
        the upper threshold, a negative one past the lower). On directions in {-1, 0, 1} it is
        ``dangerous`` of their code."""
        t = self.tables
        angles = state.data.qpos[t.walking_qpos_adr]
        lower, upper, _ = reward.angle_thresholds(
            jnp.asarray(t.walking_range), self.config.reward.angle_margin
        )
        return jnp.any(
            ((directions > 0) & (angles > upper)) | ((directions < 0) & (angles < lower))
        )

    # --- the API ------------------------------------------------------------------------------

    def start(self, key: jax.Array):
        """An episode's start (``Scene.start``), shared with the high and mixed levels."""
        return self.scene.start(key)

    def reset(self, key: jax.Array) -> EnvState:
        """A new episode (``start``) with an empty action history."""
        h = self.config.env.history
        key, data, goal, features = self.start(key)
        history = jnp.zeros((h, actions.NUM_JOINTS), jnp.float32)
        obs = self.observe(features, history)
        zero_f, zero_i = jnp.float32(0), jnp.int32(0)
        terms = {f"reward/{k}": zero_f for k in reward.term_names(self.config.reward)}
        return base.first(
            EnvState,
            obs=obs,
            distance=features.goal_distance,
            metrics={
                **terms,
                "reward/fall": zero_f,
                "invalid_action_fields": zero_i,
                "dangerous_attempts": zero_i,
            },
            key=key,
            data=data,
            goal=goal,
            start_distance=features.goal_distance,
            time=zero_f,
            history=history,
            prev_directions=jnp.zeros(actions.NUM_JOINTS, jnp.float32),
            weight_shifted=jnp.bool_(False),
        )

    def step(
        self, state: EnvState, action: jax.Array, attempted_dangerous: jax.Array | None = None
    ) -> EnvState:
        """One command period under ``action`` (a uint32 code, see ``mjxwalk.actions``).

        ``attempted_dangerous``: whether the action the selector first wanted was dangerous (with
        the safeguard on, ``action`` is then its safe replacement); None judges ``action``.
        """
        return self._step(state, action, None, attempted_dangerous)[0]

    def step_traced(
        self,
        state: EnvState,
        action: jax.Array,
        every: int,
        attempted_dangerous: jax.Array | None = None,
    ) -> tuple[EnvState, jax.Array]:
        """``step``, and the robot's ``qpos`` during it, for playback (``mjxwalk.render``).

        Args:
            state: As for ``step``.
            action: As for ``step``.
            every: Record ``qpos`` after every ``every``-th physics sub-step; a divisor of
                ``substeps`` (a Python int: it fixes the trace's shape).
            attempted_dangerous: As for ``step``.

        Returns:
            ``(state, trace)``: the state ``step`` returns, and float (substeps // every, nq), the
            ``qpos`` after sub-steps ``every``, ``2 * every``, ..., ``substeps``. The trace is of
            the episode that was stepped, before any auto-reset: its last row is the pose the
            step reached.

        Raises:
            ValueError: ``every`` does not divide ``substeps``.
        """
        every = base.trace_every(every, self.substeps)
        return self._step(state, action, every, attempted_dangerous)

    def step_directions(
        self,
        state: EnvState,
        directions: jax.Array,
        attempted_dangerous: jax.Array | None = None,
        every: int | None = None,
    ):
        """One command period under real-valued joint ``directions`` (15,) in [-1, 1].

        ``step`` decodes its code to directions in {-1, 0, 1} and runs this same body, so a
        continuous-action learner (``mjxwalk.baselines``) and the Q-learner share the Command
        Generator, the physics, the reward and the episode ends. The directions are used as
        given: the caller bounds them (``command`` clips the targets to the joint ranges).
        They enter the action history and Eq. 13's sign switches as they are.

        ``attempted_dangerous``: None judges ``directions`` (``dangerous_directions``).
        ``every``: None returns the state; an int also returns the trace, as ``step_traced``.
        """
        if attempted_dangerous is None:
            attempted_dangerous = self.dangerous_directions(state, directions)
        every = None if every is None else base.trace_every(every, self.substeps)
        stepped, trace = self._step_directions(state, directions, every, attempted_dangerous)
        return stepped if every is None else (stepped, trace)

    def _step(self, state: EnvState, action: jax.Array, every: int | None, attempted=None):
        """``step`` and ``step_traced``: the code's directions through ``_step_directions``."""
        attempted_dangerous = self.dangerous(state, action) if attempted is None else attempted
        directions = actions.decode(action)
        return self._step_directions(state, directions, every, attempted_dangerous, code=action)

    def _step_directions(
        self, state: EnvState, directions, every: int | None, attempted_dangerous, code=None
    ):
        """One body for every step, so the discrete and continuous paths cannot drift apart.
        ``code``: the action code the directions were decoded from (its invalid fields are
        counted), or None for real-valued directions."""
        env, cfg, plan = self.config.env, self.config.reward, self.plan
        data = state.data.replace(ctrl=self.command(state.data, directions))
        data, trace = self._physics(data, every)

        steps = state.steps + 1
        time_s = steps.astype(jnp.float32) * self.period
        features = self.measure(data, state.goal)
        history = jnp.concatenate([directions[None], state.history[:-1]], axis=0)
        obs = self.observe(features, history)
        end = episode.outcome(
            data,
            obs,
            features,
            env.goal_radius,
            steps,
            self.max_steps,
            env.goal_terminal,
            goal_ends=env.on_goal == "end",
        )
        finite, fell = end.finite, end.fell
        # the distance before the step, from the state it began in (after an auto-reset that is
        # the new episode's start; info still describes the episode that ended)
        pelvis = self.atlas.pelvis_body
        prev_distance, _ = observe.goal_geometry(
            state.data.xpos[pelvis], state.data.xmat[pelvis], state.goal
        )
        terms = self._rewards(
            features,
            directions,
            state.prev_directions,
            time_s,
            state.start_distance,
            prev_distance,
        )
        goal, start_distance = state.goal, state.start_distance
        if env.on_goal == "next":  # the step is paid for the goal it began with, then the next
            goal, start_distance, features = self._next_goal(state, data, features, end.reached)
            obs = self.observe(features, history)
        unscaled = reward.total(terms, fell, cfg)
        rew = jnp.where(finite, reward.scaled(unscaled, plan.reward_scale, plan.reward_span), 0.0)
        shifted = state.weight_shifted | (episode.weight_shifted(features) & finite)
        stepped = base.finish(
            state,
            end,
            self.reset,
            obs=obs,
            reward=rew,
            distance=features.goal_distance,
            attempted=attempted_dangerous,
            milestone=shifted,
            metrics={
                **{f"reward/{k}": jnp.where(finite, v, 0.0) for k, v in terms.items()},
                "reward/fall": fell.astype(jnp.float32),
                "invalid_action_fields": (
                    jnp.int32(0) if code is None else actions.invalid_fields(code)
                ),
                "dangerous_attempts": jnp.asarray(attempted_dangerous, jnp.int32),
            },
            data=data,
            goal=goal,
            start_distance=start_distance,
            time=time_s,
            history=history,
            prev_directions=directions,
            weight_shifted=shifted,
        )
        return stepped, trace
