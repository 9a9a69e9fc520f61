"""Does the step generator walk in MJX? Chains of high-level actions, measured.

Every chain starts at the ``stand`` keyframe (joints jittered by ``--noise``) and runs its actions
one after another through one compiled ``jax.vmap(stepgen.rollout_action)`` (the chains are the
batch). After each action it prints, per chain: whether the robot is still up (pelvis z > 0.6 m
and torso tilt < 30 degrees throughout, this action and all before it), the lowest pelvis height,
the largest torso tilt, each foot's forward and sideways displacement and yaw change over the
action (world frame), the ankle-to-ankle width at its end and the largest servo-target jump
between physics steps.

    python benchmarks/stepgen_actions.py                        # the project's model
    python benchmarks/stepgen_actions.py --sphere-feet          # foot boxes touch through spheres
    python benchmarks/stepgen_actions.py --chains 03,12,45 --noise 0.005

``--sphere-feet`` is an experiment, not the project's model: it turns the foot boxes' collisions
off and puts six small spheres (radius 5 mm) at the corners of each sole and toe box, because
MJX's plane-box contact keeps only the box corners within 1 mm of the deepest one
(``mujoco/mjx/_src/collision_convex.py``, ``plane_convex``), so a foot tilted by more than about
0.3 degrees stands on one corner (see docs/step-generator.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402

from mjxwalk import atlas, sim  # noqa: E402
from mjxwalk.env import stepgen  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

SPHERE_RADIUS = 0.005


def sphere_feet_model(contacts: str = "full") -> mujoco.MjModel:
    """The scene with each foot touching the floor through corner spheres instead of its boxes."""
    spec = atlas.load_spec(contacts=contacts, visual=False)
    r = SPHERE_RADIUS
    for side in "lr":
        body = spec.body(f"{side}_foot")
        sole, toe = spec.geom(f"{side}_foot_sole"), spec.geom(f"{side}_foot_toe")
        corners = [(sole, (1, 1)), (sole, (1, -1)), (sole, (-1, 1)), (sole, (-1, -1))]
        corners += [(toe, (1, 1)), (toe, (1, -1))]  # the toe's back corners lie on the sole
        for i, (g, (sx, sy)) in enumerate(corners):
            hx, hy, hz = g.size
            px, py, pz = g.pos
            body.add_geom(
                name=f"{side}_foot_corner{i}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[r, 0, 0],
                pos=[px + sx * (hx - r), py + sy * (hy - r), pz - hz + r],
                contype=sole.contype,
                conaffinity=sole.conaffinity,
                condim=sole.condim,
                friction=sole.friction,
                solref=sole.solref,
                solimp=sole.solimp,
                group=3,
                mass=0,
            )
        for g in (sole, toe):
            g.contype = 0
            g.conaffinity = 0
    return spec.compile()


def _yaw_deg(mat: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(mat[..., 1, 0], mat[..., 0, 0]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--chains", default="03,12,45,54,44,55,00,30", help="comma-separated")
    parser.add_argument("--noise", type=float, default=0.0, help="joint jitter (rad) at the start")
    parser.add_argument("--sphere-feet", action="store_true", help="the corner-sphere experiment")
    parser.add_argument("--contacts", default="full", choices=atlas.CONTACT_SETS)
    args = parser.parse_args(argv)
    enable_compilation_cache()

    chains = [[int(c) for c in chain] for chain in args.chains.split(",")]
    if len({len(c) for c in chains}) != 1:
        parser.error("every chain must have the same number of actions")
    if args.sphere_feet:
        mj_model = sphere_feet_model(args.contacts)
    else:
        mj_model = atlas.load_model(contacts=args.contacts, visual=False)
    mjx_model = mjx.put_model(mj_model)
    tables = atlas.describe(mj_model)
    dt = float(mj_model.opt.timestep)
    params, gains = stepgen.GaitParams(), stepgen.BalanceGains()
    n_steps = stepgen.action_steps(params, dt)
    feet = np.asarray(tables.foot_bodies)
    bodies = (int(feet[0]), int(feet[1]), tables.pelvis_body, tables.torso_body)
    batch = len(chains)

    data = sim.perturbed_stand(
        mj_model, mjx_model, tables, jax.random.PRNGKey(0), batch, joint_noise=args.noise
    )
    run = jax.jit(
        jax.vmap(
            lambda d, a: stepgen.rollout_action(mjx_model, params, gains, bodies, d, a, n_steps)
        )
    )
    t0 = time.perf_counter()
    run = run.lower(data, jnp.zeros(batch, jnp.int32)).compile()
    print(f"compiled in {time.perf_counter() - t0:.1f} s; {n_steps} physics steps per action")
    up = np.ones(batch, bool)
    pos0, yaw0 = np.asarray(data.xpos[:, feet]), _yaw_deg(np.asarray(data.xmat[:, feet]))
    for k in range(len(chains[0])):
        actions = jnp.asarray([c[k] for c in chains], jnp.int32)
        t0 = time.perf_counter()
        data, trace = run(data, actions)
        jax.block_until_ready(data)
        seconds = time.perf_counter() - t0
        z = np.asarray(trace.pelvis_pos[..., 2])
        tilt = np.degrees(np.arccos(np.clip(np.asarray(trace.torso_up_z), -1.0, 1.0)))
        up &= (z.min(1) > 0.6) & (tilt.max(1) < 30.0)
        pos, yaw = np.asarray(data.xpos[:, feet]), _yaw_deg(np.asarray(data.xmat[:, feet]))
        jump = np.abs(np.diff(np.asarray(trace.ctrl), axis=1)).max((1, 2))
        print(f"action {k + 1} of each chain ({seconds:.1f} s)")
        for b, chain in enumerate(chains):
            d_pos, d_yaw = pos[b] - pos0[b], yaw[b] - yaw0[b]
            print(
                f"  chain {''.join(map(str, chain))} action {chain[k]}: "
                f"{'up  ' if up[b] else 'FELL'} min z {z[b].min():.3f} m, max tilt "
                f"{tilt[b].max():5.1f} deg | dx L {d_pos[0, 0]:+.3f} R {d_pos[1, 0]:+.3f}, "
                f"dy L {d_pos[0, 1]:+.3f} R {d_pos[1, 1]:+.3f} m, dyaw L {d_yaw[0]:+6.1f} "
                f"R {d_yaw[1]:+6.1f} deg, width {pos[b, 0, 1] - pos[b, 1, 1]:.3f} m, "
                f"max target jump {jump[b]:.3f} rad"
            )
        pos0, yaw0 = pos, yaw
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
