"""The cost of the sharded code path on one device: training chunks with and without a mesh.

In one process on the default device, for the low-level config at ``--batch`` envs, this times
``Trainer.chunk`` (``--iterations`` iterations per call) three ways:

- **single ring**: no mesh and ``train.replay_groups: 1``, the code path of before sharding
  (bit-identical results to it);
- **groups**: no mesh, the default ``replay_groups: auto`` (gcd of num_envs, minibatch and
  capacity);
- **sharded**: a one-device ``data`` mesh (``jit`` with ``NamedSharding`` in and out,
  ``shard_map`` for the env step, replay add and minibatch gather), replay groups ``auto``.

Each is compiled apart and warmed up; then the three are timed ``--repeats`` times each,
round-robin, and the median call gives env steps/s. The ratios are sharded / single ring and
sharded / groups.

    python benchmarks/studies/sharding_overhead.py --batch 4096 --iterations 5 --repeats 5
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import mjxwalk  # noqa: E402, F401

# isort: split
import jax  # noqa: E402

from mjxwalk import config as config_lib  # noqa: E402
from mjxwalk import parallel  # noqa: E402
from mjxwalk import trainer as trainer_lib  # noqa: E402
from mjxwalk.env.low_level import LowLevelEnv  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(REPO / "configs" / "low_level.yaml"))
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json")
    args = parser.parse_args(argv)

    base = config_lib.load(args.config, [f"env.num_envs={args.batch}"])
    base = config_lib.resolve(base, jax.default_backend())
    base = dataclasses.replace(
        base,
        train=dataclasses.replace(
            base.train, iterations_per_chunk=args.iterations, min_replay=args.batch, devices=1
        ),
    )
    env = LowLevelEnv(base)
    variants = {
        "single ring": (dataclasses.replace(base.train, replay_groups=1), False),
        "groups": (base.train, False),
        "sharded": (base.train, True),
    }
    calls, states, info = {}, {}, {}
    for name, (train_cfg, sharded) in variants.items():
        cfg = dataclasses.replace(base, train=train_cfg)
        mesh = parallel.make_mesh(cfg) if sharded else None
        trainer = trainer_lib.make_train(cfg, env, mesh=mesh)
        state = trainer.jit_init()(jax.random.PRNGKey(0))
        tic = time.monotonic()
        chunk = trainer.jit_chunk().lower(state).compile()
        compile_s = time.monotonic() - tic
        state, _ = chunk(state)  # warm-up (fills the replay memory past min_replay)
        jax.block_until_ready(state)
        calls[name], states[name] = chunk, state
        info[name] = {"compile_s": compile_s, "replay_groups": trainer.groups, "times": []}
        print(f"{name}: compiled in {compile_s:.1f} s, {trainer.groups} replay groups", flush=True)
    for _ in range(args.repeats):
        for name, chunk in calls.items():
            tic = time.monotonic()
            states[name], out = chunk(states[name])
            jax.block_until_ready(states[name])
            info[name]["times"].append(time.monotonic() - tic)
    device = jax.devices()[0]
    print(f"\ndevice: {device.device_kind}, batch {args.batch}, {args.iterations} iterations/call")
    print("| path | median s per call | env steps/s | updates/s | vs single ring |")
    print("| --- | ---: | ---: | ---: | ---: |")
    ref = statistics.median(info["single ring"]["times"])
    updates = args.iterations * base.train.updates_per_iteration
    for name, row in info.items():
        med = statistics.median(row["times"])
        row.update(median_s=med, env_steps_per_s=args.batch * args.iterations / med)
        row["ratio_to_single_ring"] = ref / med
        print(
            f"| {name} | {med:.4f} | {row['env_steps_per_s']:,.0f} | {updates / med:,.1f}"
            f" | {ref / med:.3f} |"
        )
    groups = statistics.median(info["groups"]["times"])
    sharded = statistics.median(info["sharded"]["times"])
    print(f"sharded speed / unsharded (same replay groups): {groups / sharded:.3f}")
    if args.json:
        meta = {"device": device.device_kind, "batch": args.batch, "jax": jax.__version__}
        Path(args.json).write_text(json.dumps({**meta, "variants": info}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
