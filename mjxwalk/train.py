"""``python -m mjxwalk.train --config configs/low_level.yaml``.

The Q-learning trainer is not written yet (it is the trainer issue). Until it is, this command does
what the package can do so far, and says so: it steps ``env.num_envs`` Atlas copies in MJX, each
started from the ``stand`` keyframe with jittered joints, holding the keyframe under its servos for
``demo.seconds`` of simulated time, and reports progress, how many stayed up and the physics speed.
"""

from __future__ import annotations

import argparse
import math
import time

from mjxwalk import config as config_lib
from mjxwalk.cli import run_main

#: A pelvis below this height (m) counts as fallen.
FALLEN_PELVIS_Z = 0.6


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="mjxwalk.train", description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, help="YAML config file (see configs/)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one config value, e.g. --set env.num_envs=64 (repeatable)",
    )
    return parser.parse_args(argv)


def standing_demo(cfg: config_lib.Config) -> int:
    import jax
    import numpy as np

    from mjxwalk import atlas as atlas_lib
    from mjxwalk import sim
    from mjxwalk.jax_setup import enable_compilation_cache

    enable_compilation_cache()
    mj_model, mjx_model = atlas_lib.load_mjx_model(contacts=cfg.sim.contacts)
    atlas = atlas_lib.describe(mj_model)
    dt = mj_model.opt.timestep
    chunk_steps = max(1, round(cfg.demo.report_every_s / dt))
    n_chunks = math.ceil(cfg.demo.seconds / (chunk_steps * dt))
    batch = cfg.env.num_envs

    print(
        "mjxwalk.train: the Q-learning trainer is not implemented yet; running the standing demo"
        " (Atlas holds `stand` under its servos)."
    )
    print(
        f"device {jax.devices()[0].platform}, {batch} envs, contacts {cfg.sim.contacts},"
        f" {n_chunks * chunk_steps * dt:.1f} s simulated in {n_chunks} chunks"
        f" of {chunk_steps} steps"
    )
    data = sim.perturbed_stand(
        mj_model, mjx_model, atlas, jax.random.PRNGKey(cfg.seed), batch, cfg.sim.joint_noise
    )
    trace_every = sim.trace_interval(chunk_steps)
    run = sim.rollout.lower(
        mjx_model, data, chunk_steps, trace_every, atlas.pelvis_body, atlas.torso_body
    )
    t0 = time.perf_counter()
    compiled = run.compile()
    print(f"compiled in {time.perf_counter() - t0:.1f} s")

    start_z = float(np.mean(np.asarray(data.xpos[:, atlas.pelvis_body, 2])))
    run_time, finite = 0.0, True
    for i in range(n_chunks):
        t0 = time.perf_counter()
        data, trace = compiled(mjx_model, data)
        jax.block_until_ready(trace)
        run_time += time.perf_counter() - t0
        z = np.asarray(trace["pelvis_z"][-1])
        finite = finite and bool(np.all(np.asarray(trace["finite"])))
        up = int(np.sum(z > FALLEN_PELVIS_Z))
        rate = (i + 1) * chunk_steps * batch / run_time
        print(
            f"  t={(i + 1) * chunk_steps * dt:6.1f} s  standing {up}/{batch}"
            f"  pelvis z mean {z.mean():.3f} m  {rate:,.0f} physics steps/s"
        )
    print(
        f"done: {up}/{batch} standing, pelvis z {start_z:.3f} -> {z.mean():.3f} m,"
        f" all states finite: {finite}"
    )
    return 0 if finite else 1


def main(argv=None) -> int:
    args = parse_args(argv)
    cfg = config_lib.load(args.config, args.overrides)
    return standing_demo(cfg)


if __name__ == "__main__":
    run_main(main, "mjxwalk.train")
