"""Does the step generator walk in MJX? Chains of high-level actions, measured.

Every chain starts at the ``stand`` keyframe (joints jittered by ``--noise``) and runs its actions
one after another through one compiled ``jax.vmap(stepgen.rollout_action)`` (the chains are the
batch). After each action it prints, per chain: whether the robot is still up (pelvis z > 0.6 m
and torso tilt < 30 degrees throughout, this action and all before it), the lowest pelvis height,
the largest torso tilt, each foot's forward and sideways displacement and yaw change over the
action (world frame), the ankle-to-ankle width at its end and the largest servo-target jump
between physics steps.

    python benchmarks/studies/stepgen_actions.py --noise 0.002
    python benchmarks/studies/stepgen_actions.py --chains 03,12,45 --noise 0.005
    python benchmarks/studies/stepgen_actions.py --random 8 --length 6 --noise 0.002  # legal chains

It also prints the pelvis's displacement over the action in the heading frame of the action's
start (forward, leftward) and its heading change, and at the end a summary: how many chains were
still up after each action, and per action id the survival count (over the chains still up before
it), the mean pelvis advance and the mean heading change.

A legal chain never moves the same leg twice in a row: a stepping action (0, 2: left leg; 1, 3:
right leg) right after a stepping action of the same leg is illegal; the turns (4, 5) may follow
and precede anything.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402

from mjxwalk import atlas, sim  # noqa: E402
from mjxwalk.env import stepgen  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402


def _yaw_deg(mat: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(mat[..., 1, 0], mat[..., 0, 0]))


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def legal_chains(rng: np.random.Generator, n: int, length: int) -> list[list[int]]:
    """``n`` random legal chains of ``length`` actions (see the module docstring)."""
    chains = []
    for _ in range(n):
        chain = []
        while len(chain) < length:
            a = int(rng.integers(6))
            if chain and a < 4 and chain[-1] < 4 and a % 2 == chain[-1] % 2:
                continue
            chain.append(a)
        chains.append(chain)
    return chains


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--chains", default="03,12,45,54,44,55,00,30", help="comma-separated")
    parser.add_argument("--random", type=int, default=0, help="this many random legal chains")
    parser.add_argument("--length", type=int, default=6, help="length of the random chains")
    parser.add_argument("--seed", type=int, default=0, help="start jitter and random chains")
    parser.add_argument("--noise", type=float, default=0.0, help="joint jitter (rad) at the start")
    parser.add_argument("--contacts", default="full", choices=atlas.CONTACT_SETS)
    parser.add_argument("--quiet", action="store_true", help="only the summary")
    args = parser.parse_args(argv)
    enable_compilation_cache()

    if args.random:
        chains = legal_chains(np.random.default_rng(args.seed), args.random, args.length)
    else:
        chains = [[int(c) for c in chain] for chain in args.chains.split(",")]
    if len({len(c) for c in chains}) != 1:
        parser.error("every chain must have the same number of actions")
    mj_model = atlas.load_model(contacts=args.contacts, visual=False)
    mjx_model = mjx.put_model(mj_model)
    tables = atlas.describe(mj_model)
    dt = float(mj_model.opt.timestep)
    params, gains = stepgen.GaitParams(), stepgen.BalanceGains()
    n_steps = stepgen.action_steps(params, dt)
    feet = np.asarray(tables.foot_bodies)
    pelvis = tables.pelvis_body
    bodies = (int(feet[0]), int(feet[1]), pelvis, tables.torso_body)
    batch = len(chains)

    data = sim.perturbed_stand(
        mj_model, mjx_model, tables, jax.random.PRNGKey(args.seed), batch, joint_noise=args.noise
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
    pel0, head0 = np.asarray(data.xpos[:, pelvis]), _yaw_deg(np.asarray(data.xmat[:, pelvis]))
    per_action = {a: [] for a in range(6)}  # (stayed up, advance, heading change)
    still_up = []
    for k in range(len(chains[0])):
        actions = jnp.asarray([c[k] for c in chains], jnp.int32)
        t0 = time.perf_counter()
        data, trace = run(data, actions)
        jax.block_until_ready(data)
        seconds = time.perf_counter() - t0
        z = np.asarray(trace.pelvis_pos[..., 2])
        tilt = np.degrees(np.arccos(np.clip(np.asarray(trace.torso_up_z), -1.0, 1.0)))
        was_up = up.copy()
        up &= (z.min(1) > 0.6) & (tilt.max(1) < 30.0)
        still_up.append(int(up.sum()))
        pos, yaw = np.asarray(data.xpos[:, feet]), _yaw_deg(np.asarray(data.xmat[:, feet]))
        pel, head = np.asarray(data.xpos[:, pelvis]), _yaw_deg(np.asarray(data.xmat[:, pelvis]))
        jump = np.abs(np.diff(np.asarray(trace.ctrl), axis=1)).max((1, 2))
        if not args.quiet:
            print(f"action {k + 1} of each chain ({seconds:.1f} s)")
        for b, chain in enumerate(chains):
            d_pos, d_yaw = pos[b] - pos0[b], _wrap_deg(yaw[b] - yaw0[b])
            h = np.radians(head0[b])
            d_pel = pel[b, :2] - pel0[b, :2]
            fwd = np.cos(h) * d_pel[0] + np.sin(h) * d_pel[1]
            left = -np.sin(h) * d_pel[0] + np.cos(h) * d_pel[1]
            turn = _wrap_deg(head[b] - head0[b])
            if was_up[b]:
                per_action[chain[k]].append((bool(up[b]), fwd, turn))
            if args.quiet:
                continue
            print(
                f"  chain {''.join(map(str, chain))} action {chain[k]}: "
                f"{'up  ' if up[b] else 'FELL'} min z {z[b].min():.3f} m, max tilt "
                f"{tilt[b].max():5.1f} deg | pelvis fwd {fwd:+.3f} left {left:+.3f} m, "
                f"turn {turn:+5.1f} deg | feet dx L {d_pos[0, 0]:+.3f} R {d_pos[1, 0]:+.3f}, "
                f"dy L {d_pos[0, 1]:+.3f} R {d_pos[1, 1]:+.3f} m, dyaw L {d_yaw[0]:+5.1f} "
                f"R {d_yaw[1]:+5.1f} deg, width {pos[b, 0, 1] - pos[b, 1, 1]:.3f} m, "
                f"jump {jump[b]:.3f} rad"
            )
        pos0, yaw0, pel0, head0 = pos, yaw, pel, head
    print(f"summary: {batch} chains; still up after each action: {still_up}")
    for a, rows in per_action.items():
        if not rows:
            continue
        ok = np.array([r[0] for r in rows])
        fwd = np.array([r[1] for r in rows])[ok]
        turn = np.array([r[2] for r in rows])[ok]
        stats = (
            f"pelvis advance {fwd.mean():+.3f} m ({fwd.min():+.3f}..{fwd.max():+.3f}), "
            f"turn {turn.mean():+5.1f} deg ({turn.min():+5.1f}..{turn.max():+5.1f})"
            if ok.any()
            else ""
        )
        print(f"  action {a}: up {ok.sum()}/{len(ok)}  {stats}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
