"""The low-level environment (Sec. 3.6): per-joint commands for the 15 walking joints at 2 Hz.

``LowLevelEnv.reset(key)`` and ``LowLevelEnv.step(state, action)`` are pure and unbatched; the
trainer ``vmap``s them. One ``step`` lasts one command period (0.5 s at the default 2 Hz): it
turns the action into servo targets (the Command Generator, Sec. 3.6.5), holds them over the
physics sub-steps inside one ``lax.scan`` (the Loop Control), then measures the state, the reward
and the end of the episode (End Control), and resets a finished episode in place.
``step_traced`` does the same and also returns the poses in between, for video playback.

Episode ends:

- ``terminal``: the robot fell (pelvis below ``fall_pelvis_z`` or torso tilted past
  ``fall_tilt_deg``, checked at the end of each step) or reached the goal (pelvis within
  ``goal_radius`` of it on the ground). The learner does not bootstrap.
- ``truncated``: the time limit. The learner bootstraps from ``final_obs``.
- ``invalid``: non-finite physics (qpos, qvel or the observation). The env alone is reset; the
  transition is neither terminal nor bootstrapped and must stay out of replay. Its ``final_obs``
  is zeroed, so no NaN reaches the learner.

After any of them, ``obs`` is the first observation of the next episode and ``final_obs`` the one
the finished episode reached; otherwise the two are equal.
"""

from __future__ import annotations

import dataclasses
import math
import operator

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from mjxwalk import atlas as atlas_lib
from mjxwalk import sim
from mjxwalk.config import Config
from mjxwalk.env import actions, episode, observe, reward


@struct.dataclass
class EpisodeInfo:
    """Running totals of the current episode; on a finished transition, of the one that ended."""

    steps: jax.Array  # int32, actions performed
    total_return: jax.Array  # float32, sum of scaled rewards
    fell: jax.Array  # bool
    reached_goal: jax.Array  # bool
    distance: jax.Array  # float32, m to the goal at the end of the step
    dangerous: jax.Array  # int32, dangerous actions attempted (the safeguard's count)
    # bool: at some command step, the CoM over one foot with the other off the floor (Sec. 4.4,
    # ``episode.weight_shifted``); measured at the low level only, False at the high and mixed
    weight_shifted: jax.Array


@struct.dataclass
class EnvState:
    """One low-level episode (no batch axis)."""

    data: mjx.Data
    obs: jax.Array  # (obs_size,) float32
    final_obs: jax.Array  # (obs_size,) the observation reached, before any auto-reset
    reward: jax.Array  # () float32, scaled to [-0.25, 0.25]
    terminal: jax.Array  # () bool: fell or reached the goal
    truncated: jax.Array  # () bool: time limit
    invalid: jax.Array  # () bool: non-finite physics
    goal: jax.Array  # (2,) m, world x, y
    start_distance: jax.Array  # () m, d0 of Eq. 11
    time: jax.Array  # () float32 s of episode time
    steps: jax.Array  # () int32 actions in this episode
    history: jax.Array  # (history, 15) float32 past actions in {-1, 0, 1}, newest first
    prev_directions: jax.Array  # (15,) float32 the previous action (for Eq. 13)
    episode_return: jax.Array  # () float32 so far
    dangerous: jax.Array  # () int32 dangerous actions attempted in this episode
    weight_shifted: jax.Array  # () bool: the milestone of ``EpisodeInfo.weight_shifted`` so far
    info: EpisodeInfo  # of the transition just taken
    metrics: dict[str, jax.Array]  # reward/<term> (unscaled) and counters, of the last step
    key: jax.Array

    @property
    def done(self) -> jax.Array:
        return self.terminal | self.truncated | self.invalid


@dataclasses.dataclass(frozen=True)
class Tables:
    """Static per-joint arrays of the command generator and the reward (numpy, DRC order unless
    named ``walking``)."""

    walking_qpos_adr: np.ndarray  # (15,)
    walking_actuators: np.ndarray  # (15,)
    held_actuators: np.ndarray  # (15,)
    walking_range: np.ndarray  # (15, 2)
    walking_effort: np.ndarray  # (15,)
    walking: np.ndarray  # (15,) positions of the walking joints in the DRC order
    qpos_adr: np.ndarray  # (30,)
    joint_range: np.ndarray  # (30, 2)
    stand_qpos: np.ndarray  # (nq,)
    stand_ctrl: np.ndarray  # (nu,)


class LowLevelEnv:
    """The low-level Atlas environment for one config (pure ``reset`` and ``step``)."""

    def __init__(
        self,
        config: Config,
        mj_model: mujoco.MjModel | None = None,
        mjx_model: mjx.Model | None = None,
    ):
        if mj_model is None or mjx_model is None:
            mj_model, mjx_model = atlas_lib.load_mjx_model(contacts=config.sim.contacts)
        self.config = config
        self.mj_model = mj_model
        self.mjx_model = mjx_model
        self.atlas = atlas = atlas_lib.describe(mj_model)
        self.sensors = observe.make_sensors(mj_model, mjx_model, atlas)
        env = config.env
        self.dt = float(mj_model.opt.timestep)
        period = 1.0 / env.control_hz
        self.substeps = round(period / self.dt)
        if self.substeps < 1 or not math.isclose(self.substeps * self.dt, period, rel_tol=1e-6):
            from mjxwalk.config import ConfigError

            raise ConfigError(
                f"config.env.control_hz: the command period {period} s must be a whole number of"
                f" physics steps of {self.dt} s"
            )
        self.period = self.substeps * self.dt
        self.max_steps = math.ceil(env.episode_seconds / self.period - 1e-9)
        self.observation_size = observe.low_level_size(env.history)
        self.reward_metrics = (
            *(f"reward/{k}" for k in reward.term_names(config.reward)),
            "reward/fall",
        )
        ctrl = np.zeros(mj_model.nu, np.float32)
        ctrl[atlas.actuator_ids] = atlas.stand_ctrl
        self.tables = Tables(
            walking_qpos_adr=atlas.qpos_adr[atlas.walking],
            walking_actuators=atlas.actuator_ids[atlas.walking],
            held_actuators=atlas.actuator_ids[atlas.held],
            walking_range=atlas.joint_range[atlas.walking].astype(np.float32),
            walking_effort=atlas.effort_limit[atlas.walking].astype(np.float32),
            walking=atlas.walking,
            qpos_adr=atlas.qpos_adr,
            joint_range=atlas.joint_range.astype(np.float32),
            stand_qpos=atlas.stand_qpos.astype(np.float32),
            stand_ctrl=ctrl,
        )

    # --- pieces -------------------------------------------------------------------------------

    def measure(self, data: mjx.Data, goal: jax.Array) -> observe.Features:
        env = self.config.env
        return observe.measure(
            self.sensors,
            data,
            goal,
            contact_height=env.contact_height,
            contact_force=env.contact_force,
            fall_pelvis_z=env.fall_pelvis_z,
            fall_cos_tilt=math.cos(math.radians(env.fall_tilt_deg)),
        )

    def sample_goal(self, key: jax.Array, start_xy: jax.Array) -> jax.Array:
        """A goal uniform on the ``goal_square`` centred on ``start_xy``, at least
        ``goal_min_distance`` from it (Sec. 4.2), by rejection; or, with ``goal_distance`` > 0,
        exactly that far from it in a uniformly random direction."""
        env = self.config.env
        if env.goal_distance > 0:
            heading = jax.random.uniform(key, (), minval=-jnp.pi, maxval=jnp.pi)
            offset = env.goal_distance * jnp.stack([jnp.cos(heading), jnp.sin(heading)])
            return start_xy + offset
        half = env.goal_square / 2

        def draw(carry):
            key, _ = carry
            key, sub = jax.random.split(key)
            return key, start_xy + jax.random.uniform(sub, (2,), minval=-half, maxval=half)

        def too_close(carry):
            return jnp.linalg.norm(carry[1] - start_xy) < env.goal_min_distance

        _, goal = jax.lax.while_loop(too_close, draw, draw((key, start_xy)))
        return goal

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
            return mjx.step(self.mjx_model, d), None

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
        return mjx.forward(self.mjx_model, data), trace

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

    def observation_scale(self) -> np.ndarray:
        """The per-entry scale to O(1) of the state vector (``observe.low_level_scale``)."""
        return observe.low_level_scale(self.atlas.effort_limit, self.config.env.history)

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

    # --- the API ------------------------------------------------------------------------------

    def start(self, key: jax.Array):
        """An episode's start, shared with the high and mixed levels: ``stand`` with every joint
        jittered by up to ``sim.joint_noise``, the stand servo targets, and a fresh goal.

        Returns ``(key, data, goal, features)``, ``key`` the one the new state keeps."""
        t = self.tables
        key, pose_key, goal_key = jax.random.split(key, 3)
        data = sim.jittered_state(
            self.mjx_model,
            jnp.asarray(t.stand_qpos),
            jnp.asarray(t.stand_ctrl),
            t.qpos_adr,
            jnp.asarray(t.joint_range),
            pose_key,
            self.config.sim.joint_noise,
        )
        goal = self.sample_goal(goal_key, data.xpos[self.atlas.pelvis_body, :2])
        return key, data, goal, self.measure(data, goal)

    def reset(self, key: jax.Array) -> EnvState:
        """A new episode (``start``) with an empty action history."""
        h = self.config.env.history
        key, data, goal, features = self.start(key)
        history = jnp.zeros((h, actions.NUM_JOINTS), jnp.float32)
        obs = observe.low_level_observation(features, history)
        zero_f, zero_i, false = jnp.float32(0), jnp.int32(0), jnp.bool_(False)
        zero_dirs = jnp.zeros(actions.NUM_JOINTS, jnp.float32)
        terms = {f"reward/{k}": zero_f for k in reward.term_names(self.config.reward)}
        return EnvState(
            data=data,
            obs=obs,
            final_obs=obs,
            reward=zero_f,
            terminal=false,
            truncated=false,
            invalid=false,
            goal=goal,
            start_distance=features.goal_distance,
            time=zero_f,
            steps=zero_i,
            history=history,
            prev_directions=zero_dirs,
            episode_return=zero_f,
            dangerous=zero_i,
            weight_shifted=false,
            info=EpisodeInfo(
                steps=zero_i,
                total_return=zero_f,
                fell=false,
                reached_goal=false,
                distance=features.goal_distance,
                dangerous=zero_i,
                weight_shifted=false,
            ),
            metrics={
                **terms,
                "reward/fall": zero_f,
                "invalid_action_fields": zero_i,
                "dangerous_attempts": zero_i,
            },
            key=key,
        )

    def step(
        self, state: EnvState, action: jax.Array, attempted_dangerous: jax.Array | None = None
    ) -> EnvState:
        """One command period under ``action`` (a uint32 code, see ``mjxwalk.env.actions``).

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
        every = operator.index(every)  # a static int: it sets the trace's shape
        if not 1 <= every <= self.substeps or self.substeps % every:
            raise ValueError(f"every must divide the {self.substeps} sub-steps, got {every!r}")
        return self._step(state, action, every, attempted_dangerous)

    def _step(self, state: EnvState, action: jax.Array, every: int | None, attempted=None):
        """``step`` and ``step_traced`` in one body, so the two cannot drift apart."""
        env, cfg = self.config.env, self.config.reward
        attempted_dangerous = self.dangerous(state, action) if attempted is None else attempted
        dangerous = state.dangerous + jnp.asarray(attempted_dangerous, jnp.int32)
        directions = actions.decode(action)
        data = state.data.replace(ctrl=self.command(state.data, directions))
        data, trace = self._physics(data, every)

        steps = state.steps + 1
        time_s = steps.astype(jnp.float32) * self.period
        features = self.measure(data, state.goal)
        history = jnp.concatenate([directions[None], state.history[:-1]], axis=0)
        obs = observe.low_level_observation(features, history)
        end = episode.outcome(
            data, obs, features, env.goal_radius, steps, self.max_steps, env.goal_terminal
        )
        finite, fell, reached = end.finite, end.fell, end.reached
        # the distance before the step, from the state it began in (after an auto-reset that is
        # the new episode's start; info still describes the episode that ended)
        prev_distance = jnp.linalg.norm(state.goal - state.data.xpos[self.atlas.pelvis_body, :2])
        terms = self._rewards(
            features,
            directions,
            state.prev_directions,
            time_s,
            state.start_distance,
            prev_distance,
        )
        rew = jnp.where(finite, reward.scaled_total(terms, fell, cfg), 0.0)
        episode_return = state.episode_return + rew
        shifted = state.weight_shifted | (episode.weight_shifted(features) & finite)

        key, reset_key = jax.random.split(state.key)
        stepped = EnvState(
            data=data,
            obs=jnp.where(finite, obs, 0.0),
            final_obs=jnp.where(finite, obs, 0.0),
            reward=rew,
            terminal=end.terminal,
            truncated=end.truncated,
            invalid=end.invalid,
            goal=state.goal,
            start_distance=state.start_distance,
            time=time_s,
            steps=steps,
            history=history,
            prev_directions=directions,
            episode_return=episode_return,
            dangerous=dangerous,
            weight_shifted=shifted,
            info=EpisodeInfo(
                steps=steps,
                total_return=episode_return,
                fell=fell,
                reached_goal=reached,
                distance=jnp.where(finite, features.goal_distance, 0.0),
                dangerous=dangerous,
                weight_shifted=shifted,
            ),
            metrics={
                **{f"reward/{k}": jnp.where(finite, v, 0.0) for k, v in terms.items()},
                "reward/fall": fell.astype(jnp.float32),
                "invalid_action_fields": actions.invalid_fields(action),
                "dangerous_attempts": jnp.asarray(attempted_dangerous, jnp.int32),
            },
            key=key,
        )
        # Auto-reset: a finished env starts its next episode now, so a vmapped batch never waits.
        return episode.auto_reset(stepped, self.reset(reset_key), end.done), trace
