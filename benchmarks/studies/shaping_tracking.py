"""How well low-level actions can track the step generator, by step fraction and command rate.

    PYTHONPATH=. python benchmarks/studies/shaping_tracking.py --demos 4 --actions 4 \
        --settings 2:0.05:measured,2:0.05:target,10:0.03:target,200:0.005:target \
        --json tracking.json

Records ``--demos`` step-generator walks once, at the physics rate (``mjxwalk.shaping.record``),
half of them toward a goal straight ahead (forward steps) and half toward the config's own goals
(mostly turns). Then, for every ``hz:fraction:command_base`` setting, it samples the walks at
that command rate, converts them to that resolution's actions (``mjxwalk.shaping.convert``),
replays the actions open loop in the env (``mjxwalk.shaping.tracking``): the "open loop" columns
(command error, joint-angle error before any fall, share of the walk done before the fall, walks
that stayed up). Then the generator drives the env through that setting's actions, closed loop
(``mjxwalk.shaping.through_actions``, as ``mjxwalk.shaping.demo_set`` records demonstrations),
and those actions are replayed open loop from the same start: the "through the actions" columns
(walks the driven generator completed, the share of periods it stayed up, walks whose replay
stayed up, and the replay's joint error against the driven walk). Every setting compiles its own
programs (a few minutes on a CPU).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk import config as config_lib
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.jax_setup import enable_compilation_cache
from mjxwalk.shaping import demo_set, record, through_actions, tracking


def parse_settings(text: str) -> list[tuple[float, float, str]]:
    out = []
    for item in text.split(","):
        try:
            hz, fraction, base = item.split(":")
            out.append((float(hz), float(fraction), base))
        except ValueError:
            sys.exit(f"shaping_tracking: error: a setting is hz:fraction:base, got {item!r}")
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="configs/low_level_shaping.yaml")
    p.add_argument("--demos", type=int, default=4)
    p.add_argument("--actions", type=int, default=4)
    p.add_argument(
        "--settings",
        default="2:0.05:measured,2:0.05:target,5:0.05:target,10:0.03:target,10:0.01:target,"
        "20:0.02:target,200:0.005:target,200:0.001:target",
    )
    p.add_argument("--json", help="write the rows to this file")
    args = p.parse_args()
    enable_compilation_cache()
    base_cfg = config_lib.load(args.config, ["env.num_envs=1"])
    low = LowLevelEnv(base_cfg)
    keys = demo_set.demo_keys(base_cfg)[: args.demos]
    if len(keys) < args.demos:
        keys = jax.random.split(jax.random.PRNGKey(base_cfg.seed), args.demos)
    # half walk straight ahead (goal 10 m in front), half toward their own goals
    _, _, own_goals, _ = jax.vmap(low.start)(keys)
    ahead = jnp.broadcast_to(jnp.array([10.0, 0.0]), own_goals.shape)
    goals = jnp.where((jnp.arange(args.demos) % 2 == 0)[:, None], ahead, own_goals)
    tic = time.monotonic()
    rec = jax.device_get(record.make_recorder(low, args.actions)(keys, goals))
    seconds = rec.commands.shape[1] * low.dt
    print(
        f"recorded {args.demos} walks of {args.actions} actions ({seconds:.1f} s each) in"
        f" {time.monotonic() - tic:.0f} s; the generator fell in {int(rec.fell.sum())};"
        f" actions {rec.high_actions.tolist()}",
        flush=True,
    )
    print(
        "| command rate | step | base | open loop: command error | joint error | walk done |"
        " stayed up | through the actions: generator walked | periods up | replay stayed up |"
        " replay joint error |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for hz, fraction, base in parse_settings(args.settings):
        cfg = config_lib.load(
            args.config,
            [
                "env.num_envs=1",
                f"env.control_hz={hz}",
                f"env.step_fraction={fraction}",
                f"env.command_base={base}",
            ],
        )
        env = LowLevelEnv(cfg, low.mj_model, low.mjx_model)
        sampled, conversion = demo_set.convert_recording(env, rec)
        tic = time.monotonic()
        result = jax.device_get(tracking.make_replayer(env)(keys, conversion.codes))
        stats = tracking.summary(result, sampled.angles, conversion.commands, sampled.targets)
        driven = jax.device_get(through_actions.make_driver(env, args.actions)(keys, goals))
        again = jax.device_get(tracking.make_replayer(env)(keys, driven.codes))
        closed = tracking.summary(
            again, driven.angles, driven.commands, driven.targets, valid=driven.up
        )
        row = {
            "control_hz": hz,
            "step_fraction": fraction,
            "command_base": base,
            "open_loop": stats,
            "through_actions": {
                **closed,
                "generator_walked": float(np.mean(driven.up[:, -1])),
                "generator_periods_up": float(np.mean(driven.up)),
                "high_actions": np.asarray(driven.high_actions).tolist(),
            },
            "seconds": time.monotonic() - tic,
        }
        rows.append(row)
        n = args.demos
        c = row["through_actions"]
        print(
            f"| {hz:g} Hz | {100 * fraction:g}% | {base} | {stats['command_error_rad']:.4f} rad |"
            f" {stats['joint_error_rad']:.4f} rad | {100 * stats['intervals_up']:.0f}% |"
            f" {round(stats['stayed_up'] * n)}/{n} | {round(c['generator_walked'] * n)}/{n} |"
            f" {100 * c['generator_periods_up']:.0f}% | {round(c['stayed_up'] * n)}/{n} |"
            f" {c['joint_error_rad']:.4f} rad |",
            flush=True,
        )
    if args.json:
        meta = {
            "demos": args.demos,
            "actions": args.actions,
            "walk_seconds": seconds,
            "high_actions": np.asarray(rec.high_actions).tolist(),
            "generator_fell": int(np.sum(rec.fell)),
            "device": jax.devices()[0].device_kind,
        }
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
