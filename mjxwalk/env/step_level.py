"""The high- and mixed-level environments (Sec. 3.4, 3.5): six whole-step actions.

``StepLevelEnv(cfg).reset(key)`` and ``.step(state, action)`` are pure and unbatched, like the
low-level env's, so the same trainer ``vmap``s and scans them. An action is an int32 id of
``mjxwalk.macro`` (0/1 step forward with the left/right leg, 2/3 bring the back left/right foot
beside the other, 4/5 turn left/right by about 10 degrees). The step generator executes it to
completion inside ``step`` (``stepgen.rollout_action``, with its balance feedback at every physics
step): the env is synchronous, as in Sec. 3.4. Every action takes the same number of physics steps
(``stepgen.action_steps``), so a batch stays in lock-step.

The two phases differ only in the state (Sec. 3.5):

- ``high_level`` (Sec. 3.4.2): ``high_level_layout``: the distance and the angle to the goal, the
  fallen flag, one flag per foot (1 when that foot is in front of the other by more than a quarter
  step length along the heading, else 0; both 0 when level) and the last three actions, one-hot.
- ``mixed_level`` (Sec. 3.5.1): the low-level state vector (joints, centre of mass and pressure,
  support polygon, feet, contacts, goal, fallen; ``observe.low_level_layout``) with the last three
  actions, one-hot, in place of the low level's 10 x 15 action history.

The reward is tiered (``step_reward``); episodes end as at the low level (a fall or the goal is
terminal, ``steps.max_actions`` truncates, non-finite physics is invalid) and reset in place.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from mjxwalk import macro
from mjxwalk.config import Config
from mjxwalk.env import base, episode, observe, reward, step_reward, stepgen
from mjxwalk.env.atlas_env import AtlasEnv

#: The metrics every step reports (besides the counters), for the trainer's sums.
REWARD_METRICS = ("reward/tiered", "reward/angle_tier", "reward/fall")


def high_level_layout() -> tuple[tuple[str, int], ...]:
    """The high-level state vector, in order: (name, size) of each slice."""
    return (
        ("goal_distance", 1),  # m, pelvis to goal on the ground
        ("goal_angle", 1),  # rad in (-pi, pi], from the heading to the goal, left positive
        ("fallen", 1),
        ("foot_in_front", 2),  # left, right: 1 when that foot leads by over step_length / 4
        ("action_history", macro.HISTORY * macro.NUM_ACTIONS),  # newest first, one-hot
    )


def mixed_level_layout() -> tuple[tuple[str, int], ...]:
    """The mixed-level state vector: the low level's, with the macro-action history."""
    low = observe.low_level_layout(0)[:-1]  # drop the (empty) low-level history
    return (*low, ("action_history", macro.HISTORY * macro.NUM_ACTIONS))


def gait_params(cfg: Config) -> stepgen.GaitParams:
    """The step generator's gait from the config's ``gait`` section."""
    g = cfg.gait
    return stepgen.GaitParams(
        step_length=g.step_length,
        step_height=g.step_height,
        stance_width=g.stance_width,
        turn_angle=math.radians(g.turn_deg),
        turn_creep=math.radians(g.turn_creep_deg),
        shift=g.shift,
        lift=g.lift,
        swing=g.swing,
        place=g.place,
        shift_back=g.shift_back,
    )


def generator_bodies(atlas) -> tuple[int, int, int, int]:
    """The body ids the step generator measures: ``(left foot, right foot, pelvis, torso)``."""
    return (
        int(atlas.foot_bodies[0]),
        int(atlas.foot_bodies[1]),
        atlas.pelvis_body,
        atlas.torso_body,
    )


@struct.dataclass
class StepEnvState(base.TransitionCore):
    """One high- or mixed-level episode (no batch axis): the transition core and its own."""

    data: mjx.Data
    goal: jax.Array  # (2,) world x, y
    start_distance: jax.Array  # () m, d0 of Eq. 8
    goal_distance: jax.Array  # () m, now
    goal_angle: jax.Array  # () rad, now
    history: jax.Array  # (3,) int32 last action ids, newest first; macro.NO_ACTION before any


class StepLevelEnv(AtlasEnv):
    """The high- or mixed-level Atlas environment of one config (pure ``reset`` and ``step``)."""

    def __init__(
        self,
        config: Config,
        mj_model: mujoco.MjModel | None = None,
        mjx_model: mjx.Model | None = None,
    ):
        if config.phase not in ("high_level", "mixed_level"):
            raise ValueError(f"StepLevelEnv is for the high and mixed levels, not {config.phase}")
        # the models, sensors, start and goals of the low level; the step generator moves the
        # robot in place of its command generator
        super().__init__(config, mj_model, mjx_model)
        self.gait = gait_params(config)
        self.gains = stepgen.BalanceGains()
        self.bodies = generator_bodies(self.atlas)
        self.layout = high_level_layout() if config.phase == "high_level" else mixed_level_layout()
        self.slices = observe.slices_of(self.layout)
        self.reward_metrics = REWARD_METRICS

    @staticmethod
    def timing(config: Config, dt: float) -> tuple[int, int, float]:
        """One env step is one whole action (``stepgen.action_steps`` physics steps of the gait),
        an episode lasts ``steps.max_actions`` of them, and the tiered reward spans 1."""
        return stepgen.action_steps(gait_params(config), dt), config.steps.max_actions, 1.0

    # --- the state vector -----------------------------------------------------------------

    def observation_scale(self) -> np.ndarray:
        """Per-entry scale to O(1), as ``observe.low_level_scale`` does for the low level."""
        if self.config.phase == "mixed_level":
            low = observe.low_level_scale(self.atlas.effort_limit, 0)
            return np.concatenate([low, np.ones(macro.HISTORY * macro.NUM_ACTIONS, np.float32)])
        scale = np.ones(sum(size for _, size in self.layout), np.float32)
        scale[self.slices["goal_distance"]] = 0.1  # goals lie within about 14 m
        scale[self.slices["goal_angle"]] = 1.0 / np.pi
        return scale

    def _observe(self, data, features, history) -> jax.Array:
        onehots = macro.one_hot_history(history)
        if self.config.phase == "mixed_level":
            return observe.low_level_observation(features, onehots)
        x = self.atlas.pelvis_body
        heading = data.xmat[x, :2, 0] / jnp.maximum(jnp.linalg.norm(data.xmat[x, :2, 0]), 1e-9)
        lead = (features.foot_pos[0, :2] - features.foot_pos[1, :2]) @ heading
        tol = 0.25 * self.gait.step_length
        in_front = jnp.stack([lead > tol, lead < -tol]).astype(jnp.float32)
        parts = (
            features.goal_distance[None],
            features.goal_angle[None],
            features.fallen[None].astype(jnp.float32),
            in_front,
            onehots,
        )
        return jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])

    # --- the safeguard ----------------------------------------------------------------------

    def dangerous(self, state: StepEnvState, action: jax.Array) -> jax.Array:
        """Whether ``action`` is dangerous in ``state`` (``macro.dangerous``)."""
        return macro.dangerous(state.history[0], action)

    def allowed(self, state: StepEnvState) -> jax.Array:
        """bool (6,): the actions the safeguard lets through in ``state``."""
        return ~macro.dangerous_mask(state.history[0])

    # --- the API ----------------------------------------------------------------------------

    def reset(self, key: jax.Array) -> StepEnvState:
        """A new episode: the jittered ``stand`` pose and a fresh goal, as at the low level."""
        key, data, goal, features = self.scene.start(key)
        history = jnp.full(macro.HISTORY, macro.NO_ACTION, jnp.int32)
        return base.first(
            StepEnvState,
            obs=self._observe(data, features, history),
            distance=features.goal_distance,
            metrics={name: jnp.float32(0) for name in REWARD_METRICS}
            | {"dangerous_attempts": jnp.int32(0)},
            key=key,
            data=data,
            goal=goal,
            start_distance=features.goal_distance,
            goal_distance=features.goal_distance,
            goal_angle=features.goal_angle,
            history=history,
        )

    def step(
        self, state: StepEnvState, action: jax.Array, attempted_dangerous: jax.Array | None = None
    ) -> StepEnvState:
        """Executes action ``action`` (int32 id) to completion.

        Args:
            state: the episode.
            action: the action to execute.
            attempted_dangerous: whether the action the selector first wanted was dangerous; with
                the safeguard on, the one executed is then a safe replacement. None: judge
                ``action`` itself.
        """
        return self._step(state, action, attempted_dangerous, None)[0]

    def step_traced(
        self,
        state: StepEnvState,
        action: jax.Array,
        every: int,
        attempted_dangerous: jax.Array | None = None,
    ) -> tuple[StepEnvState, jax.Array]:
        """``step``, and ``qpos`` after every ``every``-th physics step of the action (a divisor
        of ``substeps``), for video playback: (substeps // every, nq), of the episode stepped."""
        every = base.trace_every(every, self.substeps)
        return self._step(state, action, attempted_dangerous, every)

    def _step(self, state, action, attempted_dangerous, every):
        env = self.config.env
        action = jnp.asarray(action, jnp.int32)
        if attempted_dangerous is None:
            attempted_dangerous = self.dangerous(state, action)
        data, trace = stepgen.rollout_action(
            self.mjx_model, self.gait, self.gains, self.bodies, state.data, action, self.substeps
        )
        poses = None if every is None else trace.qpos[every - 1 :: every]
        data = mjx.forward(self.mjx_model, data)
        features = self.scene.measure(data, state.goal)
        history = macro.push_history(state.history, action)
        obs = self._observe(data, features, history)
        steps = state.steps + 1
        end = episode.outcome(data, obs, features, env.goal_radius, steps, self.max_steps)
        finite, fell, reached = end.finite, end.fell, end.reached
        unscaled, turning = step_reward.tiered_reward(
            state.goal_angle,
            features.goal_angle,
            state.goal_distance,
            features.goal_distance,
            fell,
            reached,
            angle_threshold=math.radians(self.config.steps.angle_threshold_deg),
            max_turn=max(self.gait.turn_angle, 1e-3),
            max_advance=max(0.5 * self.gait.step_length, 1e-3),
        )
        scaled = reward.scaled(unscaled, self.plan.reward_scale, self.plan.reward_span)
        rew = jnp.where(finite, scaled, 0.0)
        clean = lambda x: jnp.where(finite, x, 0.0)  # noqa: E731
        stepped = base.finish(
            state,
            end,
            self.reset,
            reward=rew,
            attempted=attempted_dangerous,
            obs=obs,
            distance=features.goal_distance,
            metrics={
                "reward/tiered": clean(unscaled),
                "reward/angle_tier": (turning & finite).astype(jnp.float32),
                "reward/fall": fell.astype(jnp.float32),
                "dangerous_attempts": jnp.asarray(attempted_dangerous, jnp.int32),
            },
            data=data,
            goal_distance=clean(features.goal_distance),
            goal_angle=clean(features.goal_angle),
            history=history,
        )
        return stepped, poses
