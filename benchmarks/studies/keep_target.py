"""What a kept joint's servo target does over a minute of all-keep commands, per variant.

A joint told to keep either holds its previous target (``env.keep_target: hold``, the default) or
takes its measured angle as the new target (``measured``). Under gravity every servo sags a little
below its target, so with ``measured`` the sag can compound once per command period (0.5 s): the
new target is the sagged angle, the joint sags below that, and so on. This script measures both.

For each variant it builds ``LowLevelEnv``, resets ``--num-envs`` episodes (seed ``--seed``), steps
them ``--steps`` times with every joint told to keep (action code 0; 120 steps = 60 s at 2 Hz)
inside one ``jit``, and reports:

- fell: envs that fell (``info.fell``) at least once, falls in all (a fallen env is reset and
  stands again), and envs whose episode ended for any reason (``done``: fell, goal, time limit,
  non-finite physics); the min / median / max time of each env's first fall;
- pelvis drift: the largest ``|z - z0|`` over time and episodes (z0: the pelvis height at reset),
  split into the largest drop and rise, and the final mean of ``z - z0``;
- servo sag at the end: mean and max over episodes and the 15 walking joints of
  ``|angle - stand target|``;
- target wander at the end: mean ``|ctrl - stand ctrl|`` of the walking joints (how far the servo
  targets themselves moved; exactly 0 under ``hold``);
- a timeline of the mean sag, and its mean at the last state of each env's first episode.

Episodes that ended are reset in place by the env, so the end-of-run figures cover only the envs
whose first episode never ended (the table says how many), and the drift and the timeline only
each env's first episode.

A variant is ``KEEP_TARGET[+COMMAND_BASE]``, e.g. ``measured+target`` for ``--set
env.keep_target=measured --set env.command_base=target``. (Under all-keep actions
``command_base`` changes nothing: it is the base of an increase or decrease only.)

    python benchmarks/studies/keep_target.py              # hold, measured; 16 envs, 60 s
    python benchmarks/studies/keep_target.py --variants hold,measured,measured+target --json kt.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import run_header  # noqa: E402
from mjxwalk import atlas as atlas_lib  # noqa: E402
from mjxwalk import config as config_lib  # noqa: E402
from mjxwalk.cli import add_override_flag, run_main  # noqa: E402
from mjxwalk.env.low_level import LowLevelEnv  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

PROG = "keep_target"
DEFAULT_CONFIG = REPO / "configs" / "low_level.yaml"
#: Episode times (s) at which the timeline reports the mean sag, to show whether it compounds.
TIMELINE_S = (0.5, 1.0, 2.0, 5.0, 15.0, 30.0, 60.0)


def overrides_for(variant: str) -> list[str]:
    """The ``--set`` assignments of one variant spec (``KEEP_TARGET[+COMMAND_BASE]``)."""
    keep, *base = variant.split("+")
    sets = [f"env.keep_target={keep}"]
    if base:
        sets.append(f"env.command_base={base[0]}")
    return sets


def run_variant(env: LowLevelEnv, num_envs: int, steps: int, seed: int) -> dict:
    """Steps one variant's env all-keep and returns its figures (see the module docstring)."""
    cfg, t = env.config, env.tables
    pelvis = env.atlas.pelvis_body
    stand = jnp.asarray(t.stand_ctrl[t.walking_actuators])
    keep = jnp.zeros(num_envs, jnp.uint32)
    step = jax.vmap(env.step)

    def rollout(state):
        def body(s, _):
            s = step(s, keep)
            angles = s.data.qpos[:, t.walking_qpos_adr]
            targets = s.data.ctrl[:, t.walking_actuators]
            trace = {
                "z": s.data.xpos[:, pelvis, 2],
                "fell": s.info.fell,
                "done": s.done,
                "invalid": s.invalid,
                "sag": jnp.abs(angles - stand),
                "wander": jnp.abs(targets - stand),
            }
            return s, trace

        # One jit for the whole minute: one compile per variant, no per-step host round trips.
        return jax.lax.scan(body, state, None, length=steps)

    keys = jax.random.split(jax.random.PRNGKey(seed), num_envs)
    start = jax.jit(jax.vmap(env.reset))(keys)
    t0 = time.perf_counter()
    compiled = jax.jit(rollout).lower(start).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, trace = compiled(start)
    trace = jax.tree.map(np.asarray, jax.block_until_ready(trace))
    run_s = time.perf_counter() - t0

    z0 = np.asarray(start.data.xpos[:, pelvis, 2])
    done, fell = trace["done"], trace["fell"]  # (T, B)
    # On the step an episode ends the env resets it in place, so that step's data already belong
    # to the next episode: only the steps before an env's first end show the first episode.
    mine = np.cumsum(done, axis=0) == 0
    survivors = ~done.any(axis=0)
    dz = trace["z"] - z0[None]
    # The last state of each env's first episode (its final state if it never ended).
    last = np.where(survivors, steps, np.argmax(done, axis=0)) - 1
    fell_any = fell.any(axis=0)
    # Each env's first fall, in s of run time (an env that fell is reset and may fall again).
    first_fall = (np.argmax(fell, axis=0)[fell_any] + 1) * env.period
    sag_end = trace["sag"][-1][survivors]
    wander_end = trace["wander"][-1][survivors]

    # None, not NaN, where no env is left to average: NaN is not JSON.
    def mean_or_none(x):
        return float(np.mean(x)) if x.size else None

    def max_or_none(x):
        return float(np.max(x)) if x.size else None

    timeline = {}
    for seconds in TIMELINE_S:
        index = round(seconds / env.period) - 1
        if 0 <= index < steps:
            alive = mine[index]
            timeline[f"{seconds:g}"] = mean_or_none(trace["sag"][index][alive])
    return {
        "keep_target": cfg.env.keep_target,
        "command_base": cfg.env.command_base,
        "compile_s": compile_s,
        "run_s": run_s,
        "num_envs": num_envs,
        "seconds": steps * env.period,
        "fell": int(fell_any.sum()),
        "falls": int(fell.sum()),
        "ended": int(done.any(axis=0).sum()),
        "invalid": int(trace["invalid"].any(axis=0).sum()),
        "first_fall_s": (
            [float(np.min(first_fall)), float(np.median(first_fall)), float(np.max(first_fall))]
            if first_fall.size
            else None
        ),
        "survivors": int(survivors.sum()),
        "drift_max_m": max_or_none(np.abs(dz[mine])),
        "drop_max_m": max_or_none(-dz[mine]),
        "rise_max_m": max_or_none(dz[mine]),
        "final_dz_mean_m": mean_or_none((trace["z"][-1] - z0)[survivors]),
        "sag_mean_rad": mean_or_none(sag_end),
        "sag_max_rad": max_or_none(sag_end),
        "wander_mean_rad": mean_or_none(wander_end),
        # Where the sag had got to when each env's first episode ended (at the end if it did not).
        "sag_last_mean_rad": mean_or_none(trace["sag"][last[last >= 0], np.flatnonzero(last >= 0)]),
        "start_sag_mean_rad": float(
            np.mean(np.abs(np.asarray(start.data.qpos[:, t.walking_qpos_adr]) - np.asarray(stand)))
        ),
        "sag_timeline_rad": timeline,
    }


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument(
        "--variants",
        default="hold,measured",
        help="comma-separated KEEP_TARGET[+COMMAND_BASE] specs (default: hold,measured)",
    )
    parser.add_argument("--num-envs", type=int, default=16, help="episodes per variant")
    parser.add_argument("--steps", type=int, default=120, help="env steps (120 = 60 s at 2 Hz)")
    parser.add_argument("--seed", type=int, default=0, help="PRNG seed of the resets")
    parser.add_argument(
        "--config", type=Path, default=DEFAULT_CONFIG, help="YAML config (configs/low_level.yaml)"
    )
    add_override_flag(parser, "override one config value for every variant (repeatable)")
    parser.add_argument("--json", type=Path, help="also write the header and rows to this file")
    args = parser.parse_args(argv)
    args.variants = args.variants.split(",")
    for variant in args.variants:
        keep, *base = variant.split("+")
        if keep not in config_lib.KEEP_TARGETS or len(base) > 1:
            parser.error(
                f"bad variant {variant!r}: KEEP_TARGET[+COMMAND_BASE] with KEEP_TARGET one of"
                f" {', '.join(config_lib.KEEP_TARGETS)}"
            )
        if base and base[0] not in config_lib.COMMAND_BASES:
            parser.error(
                f"bad variant {variant!r}: COMMAND_BASE must be one of"
                f" {', '.join(config_lib.COMMAND_BASES)}"
            )
    if args.num_envs < 1 or args.steps < 1:
        parser.error("--num-envs and --steps must be positive")
    return args


def _fmt(value, spec: str) -> str:
    if value is None:
        return "—"
    return format(value, spec)


def _fall_times(times: list[float] | None) -> str:
    return "—" if times is None else " / ".join(f"{t:.1f}" for t in times)


def print_tables(rows: list[dict]) -> None:
    print(
        "| variant | fell | falls | ended | first fall s (min / median / max) | survivors"
        " | max abs(z - z0) m | max drop m | max rise m"
        " | final mean z - z0 m | sag mean rad | sag max rad | target wander mean rad |"
    )
    print("| --- |" + " ---: |" * 12)
    for r in rows:
        print(
            f"| {r['variant']} | {r['fell']}/{r['num_envs']} | {r['falls']}"
            f" | {r['ended']}/{r['num_envs']} | {_fall_times(r['first_fall_s'])} | {r['survivors']}"
            f" | {_fmt(r['drift_max_m'], '.4f')} | {_fmt(r['drop_max_m'], '.4f')}"
            f" | {_fmt(r['rise_max_m'], '.4f')} | {_fmt(r['final_dz_mean_m'], '+.4f')}"
            f" | {_fmt(r['sag_mean_rad'], '.4f')} | {_fmt(r['sag_max_rad'], '.4f')}"
            f" | {_fmt(r['wander_mean_rad'], '.4f')} |"
        )
    print()
    times = list(rows[0]["sag_timeline_rad"]) if rows else []
    print(
        "| variant | sag mean at reset | "
        + " | ".join(f"t = {s} s" for s in times)
        + " | before first end |"
    )
    print("| --- | ---: |" + " ---: |" * (len(times) + 1))
    for r in rows:
        cells = " | ".join(_fmt(r["sag_timeline_rad"][s], ".4f") for s in times)
        print(
            f"| {r['variant']} | {r['start_sag_mean_rad']:.4f} | {cells}"
            f" | {_fmt(r['sag_last_mean_rad'], '.4f')} |"
        )


def main(argv=None) -> int:
    args = parse_args(argv)
    # Every variant's config is checked before the first (minute-long) compile starts.
    configs = {
        v: config_lib.load(args.config, [*args.overrides, *overrides_for(v)]) for v in args.variants
    }
    enable_compilation_cache()
    contact_sets = {c.sim.contacts for c in configs.values()}
    models = {c: atlas_lib.load_mjx_model(contacts=c) for c in contact_sets}
    # Built up front too: the env checks that the command period is whole physics steps.
    envs = {v: LowLevelEnv(c, *models[c.sim.contacts]) for v, c in configs.items()}
    header = {
        **run_header(),
        "config": str(args.config),
        "overrides": args.overrides,
        "num_envs": args.num_envs,
        "steps": args.steps,
        "seed": args.seed,
    }
    print(" ".join(f"{k}={v}" for k, v in header.items()), flush=True)
    rows = []
    for variant, env in envs.items():
        print(f"{variant}: compiling and stepping ...", flush=True)
        row = {"variant": variant, **run_variant(env, args.num_envs, args.steps, args.seed)}
        print(
            f"{variant}: compiled in {row['compile_s']:.1f} s, stepped in {row['run_s']:.1f} s",
            flush=True,
        )
        rows.append(row)
    print_tables(rows)
    if args.json:
        args.json.write_text(json.dumps({"header": header, "rows": rows}, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    run_main(main, PROG)
