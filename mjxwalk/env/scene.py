"""The Atlas on its floor, as every Atlas env sees it: models, sensors, start poses, goals.

``Scene`` is the part the low level (``LowLevelEnv``) and the high and mixed levels
(``StepLevelEnv``) share: the host and MJX models, the index tables, the sensors, an episode's
start (the jittered ``stand`` pose and a fresh goal, Sec. 4.2) and the measurement of a state into
``observe.Features``. The envs differ only in how an action moves the robot and what they observe
and reward.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjxwalk import atlas as atlas_lib
from mjxwalk import sim
from mjxwalk.config import Config
from mjxwalk.env import observe
from mjxwalk.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Tables:
    """Static per-joint arrays of the start pose, the command generator and the reward (numpy,
    DRC order unless named ``walking``)."""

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


def make_tables(atlas: atlas_lib.Atlas, nu: int) -> Tables:
    """The ``Tables`` of a model with ``nu`` actuators, from its index tables."""
    ctrl = np.zeros(nu, np.float32)
    ctrl[atlas.actuator_ids] = atlas.stand_ctrl
    return Tables(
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


class Scene:
    """The models, tables and sensors of one config, with the episode start and the measurement.

    Args:
        config: The run's config (``sim`` for the model and the start jitter, ``env`` for goals,
            contacts and the fall rule).
        mj_model, mjx_model: The compiled models; both None: loaded for ``sim.contacts``.
    """

    def __init__(
        self,
        config: Config,
        mj_model: mujoco.MjModel | None = None,
        mjx_model: mjx.Model | None = None,
    ):
        if config.sim.impl != "jax":
            # MJX-JAX gives every candidate contact a fixed slot, which make_sensors maps to the
            # feet once; MJX-Warp keeps one list of the contacts found, shared by all copies.
            raise ConfigError(
                f"config.sim.impl is {config.sim.impl!r}, but the Atlas envs run only on 'jax':"
                " their foot sensing reads MJX-JAX's fixed contact slots"
                " (benchmarks/physics.py --impl warp measures MJX-Warp's physics)"
            )
        if mj_model is None or mjx_model is None:
            mj_model, mjx_model = atlas_lib.load_mjx_model(
                contacts=config.sim.contacts, impl=config.sim.impl
            )
        self.config = config
        self.mj_model = mj_model
        self.mjx_model = mjx_model
        self.atlas = atlas = atlas_lib.describe(mj_model)
        self.sensors = observe.make_sensors(mj_model, mjx_model, atlas)
        self.dt = float(mj_model.opt.timestep)
        self.tables = make_tables(atlas, mj_model.nu)

    def measure(self, data: mjx.Data, goal: jax.Array) -> observe.Features:
        """Everything the states, rewards and end rules read of ``data``, with ``goal``'s
        distance and angle (``observe.measure``)."""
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

    def start(self, key: jax.Array):
        """An episode's start: ``stand`` with every joint jittered by up to ``sim.joint_noise``,
        the stand servo targets, and a fresh goal.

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
