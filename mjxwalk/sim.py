"""Batched MJX stepping of the Atlas scene: start states and scanned physics rollouts.

These are the physics primitives that the standing tests, the physics benchmark and the
``mjxwalk.train`` demo share. The environment (a later layer) builds on the same calls.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjxwalk.atlas import Atlas

#: ``mjx.step`` and ``mjx.forward`` as jitted functions of (model, data). Inside a traced
#: program a call to one is traced once per process for each model and data shape, and every
#: later program reuses that trace (JAX caches it by function and argument types), where MJX's
#: Python would otherwise be traced again each time: for the chunk's step and its auto-reset,
#: the trainer's init, each evaluation rollout and each row of an ablation. Tracing holds the
#: GIL; on the 2-core CPU the low-level programs of a walk-config row traced in about 40 s
#: before and 7-9 s after (the first row of a process about 53 and 30 s; benchmarks/RESULTS.md,
#: "Tracing a row's programs"). The training step computes
#: bitwise what it did, and the evaluation's traced step (``LowLevelEnv.step_traced``) now
#: equals it bitwise, where with ``mjx.step`` inline XLA rounded the two scans differently
#: (``tests/test_physics_calls.py``). The step generator keeps ``mjx.step`` inline: there the
#: call changed XLA's float results (qvel by up to 0.4 after one action, on the CPU), which its
#: tests and measured falls pin.
physics_step = jax.jit(mjx.step)
physics_forward = jax.jit(mjx.forward)


def perturbed_stand(
    mj_model: mujoco.MjModel,
    mjx_model: mjx.Model,
    atlas: Atlas,
    key: jax.Array,
    batch: int,
    joint_noise: float = 0.02,
) -> mjx.Data:
    """A batch of MJX states at the ``stand`` keyframe, joint angles jittered uniformly.

    Args:
      mj_model: the host model ``mjx_model`` was built from (for the keyframe).
      mjx_model: the MJX model.
      atlas: the model's index tables.
      key: PRNG key.
      batch: number of copies.
      joint_noise: half-width (rad) of the uniform noise added to every hinge angle, clipped to the
        joint's range. The servo targets stay at the keyframe, so the servos must pull the robot
        back.

    Returns:
      ``mjx.Data`` with a leading batch axis, after ``mjx.forward``.
    """
    ctrl0 = np.zeros(mj_model.nu, np.float32)
    ctrl0[atlas.actuator_ids] = atlas.stand_ctrl
    return jittered_batch(
        mjx_model,
        jnp.asarray(atlas.stand_qpos),
        jnp.asarray(ctrl0),
        jnp.asarray(atlas.qpos_adr),
        jnp.asarray(atlas.joint_range),
        key,
        jnp.float32(joint_noise),
        batch,
        blank_data(mj_model, mjx_model, batch),
    )


def blank_data(mj_model: mujoco.MjModel, mjx_model: mjx.Model, batch: int) -> mjx.Data | None:
    """The empty state ``jittered_state`` starts from, for MJX-Warp; None for MJX-JAX.

    MJX-JAX makes its data from the MJX model inside the traced program (``blank`` None keeps
    that program as it always was). MJX-Warp makes it only from the host model, and its contact
    and constraint buffers are sized here: MJX-Warp keeps one contact list for all ``batch``
    copies together, so it gets room for every copy's contact slots, and each copy room for its
    constraint rows, as many as MJX-JAX's fixed-size data has for the same model.
    """
    if mjx_model.impl != mjx.Impl.WARP:
        return None
    sizes = mjx.make_data(mj_model, impl="jax")._impl  # fixed-size: one slot per candidate pair
    ncon, nefc = int(sizes.contact.dist.shape[0]), int(sizes.efc_J.shape[0])
    return mjx.make_data(mj_model, impl="warp", naconmax=max(1, batch * ncon), njmax=max(1, nefc))


def jittered_state(
    mjx_model, qpos0, ctrl0, qpos_adr, joint_range, key, joint_noise, blank=None
) -> mjx.Data:
    """One state: ``qpos0`` with the angles at ``qpos_adr`` jittered uniformly by up to
    ``joint_noise`` and clipped to ``joint_range`` (J, 2), controls ``ctrl0``, after
    ``mjx.forward``, made from ``blank`` (``blank_data``) or, when None, from ``mjx_model``.
    Unbatched and pure: the env's reset and ``jittered_batch`` share it."""
    noise = jax.random.uniform(key, (qpos_adr.shape[0],), minval=-1.0, maxval=1.0)
    angles = jnp.clip(qpos0[qpos_adr] + joint_noise * noise, joint_range[:, 0], joint_range[:, 1])
    data = mjx.make_data(mjx_model) if blank is None else blank
    data = data.replace(qpos=qpos0.at[qpos_adr].set(angles), ctrl=ctrl0)
    return physics_forward(mjx_model, data)


@functools.partial(jax.jit, static_argnames=("batch",))
def jittered_batch(
    mjx_model, qpos0, ctrl0, qpos_adr, joint_range, key, joint_noise, batch, blank=None
):
    """``batch`` independent ``jittered_state`` draws, with a leading batch axis.

    Model-agnostic: ``perturbed_stand`` calls it for Atlas, the benchmark for the MJX humanoid.
    ``blank`` is ``blank_data(mj_model, mjx_model, batch)`` (None for MJX-JAX).
    """
    keys = jax.random.split(key, batch)
    return jax.vmap(jittered_state, in_axes=(None, None, None, None, None, 0, None, None))(
        mjx_model, qpos0, ctrl0, qpos_adr, joint_range, keys, joint_noise, blank
    )


@functools.partial(jax.jit, static_argnames=("n_steps", "trace_every", "pelvis_body", "torso_body"))
def rollout(
    mjx_model: mjx.Model,
    data: mjx.Data,
    n_steps: int,
    trace_every: int,
    pelvis_body: int,
    torso_body: int,
) -> tuple[mjx.Data, dict[str, jax.Array]]:
    """Steps a batch of states ``n_steps`` times under fixed controls, inside one ``lax.scan``.

    The model is an argument, not a constant, so that one compiled rollout serves every model of
    the same shapes (the falling test switches the servos off by changing gains, not the code).

    Returns:
      The final batched data, and a trace sampled every ``trace_every`` steps:
      ``pelvis_z`` (T, B), ``torso_up_z`` (T, B) (the z component of the torso's up axis, cos of
      its tilt) and ``finite`` (T, B).
    """
    if n_steps % trace_every:
        raise ValueError(f"n_steps ({n_steps}) must be a multiple of trace_every ({trace_every})")
    step = jax.vmap(mjx.step, in_axes=(None, 0))

    def inner(d, _):
        return step(mjx_model, d), None

    def outer(d, _):
        d, _ = jax.lax.scan(inner, d, None, length=trace_every)
        finite = jnp.all(jnp.isfinite(d.qpos), axis=-1) & jnp.all(jnp.isfinite(d.qvel), axis=-1)
        trace = {
            "pelvis_z": d.xpos[:, pelvis_body, 2],
            "torso_up_z": d.xmat[:, torso_body, 2, 2],
            "finite": finite,
        }
        return d, trace

    return jax.lax.scan(outer, data, None, length=n_steps // trace_every)


def servos_off(mjx_model: mjx.Model) -> mjx.Model:
    """The same model with every position servo's gains set to zero: the robot goes limp."""
    return mjx_model.replace(
        actuator_gainprm=jnp.zeros_like(mjx_model.actuator_gainprm),
        actuator_biasprm=jnp.zeros_like(mjx_model.actuator_biasprm),
    )


def trace_interval(chunk_steps: int, preferred: int = 10) -> int:
    """Steps between trace samples: ``preferred`` (50 ms at dt = 5 ms) when it divides the chunk.

    The CLI, the benchmark and the tests all pick their interval here, so that equal chunk sizes
    give the same compiled rollout and the persistent cache serves all of them.
    """
    return preferred if chunk_steps % preferred == 0 else 1
