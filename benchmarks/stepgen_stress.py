"""Does the step generator ever fall? N random legal action sequences from jittered starts.

Each of ``--sequences`` sequences starts where a high-level episode starts (``Scene.start``: the
``stand`` pose with every joint jittered by ``sim.joint_noise``, the config's) and runs
``--length`` actions drawn uniformly from the ones the safeguard allows after the last
(``macro.dangerous_mask``: never the same leg twice in a row), through the high-level env's own
``stepgen.rollout_action``. A sequence that falls stops there; the actions after it are not
counted. Two fall criteria, with the config's thresholds (``env.fall_pelvis_z``,
``env.fall_tilt_deg``):

- **fall**: fallen at the end of the action, the env's criterion (what training sees);
- **fall mid-action**: fallen at any physics step of the action (a superset).

It reports falls per 10,000 actions over all sequences, by action id and by position in the
sequence, and lists every fall with its sequence index, so that ``--replay I`` (or a test) can run
that one sequence again from its start state.

    python benchmarks/stepgen_stress.py --json stress.json                 # a GPU: 4096 x 50
    python benchmarks/stepgen_stress.py --sequences 16 --length 6          # a CPU

Every sequence's randomness comes from ``fold_in(PRNGKey(seed), index)``, so a sequence is the
same whatever ``--sequences`` is.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402

from benchmarks.common import git_commit  # noqa: E402
from mjxwalk import config as config_lib  # noqa: E402
from mjxwalk import macro  # noqa: E402
from mjxwalk.env import stepgen  # noqa: E402
from mjxwalk.env.step_level import StepLevelEnv  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

DEFAULT_CONFIG = REPO / "configs" / "high_level.yaml"


def make_stress(env: StepLevelEnv):
    """``(start, act)``: pure, unbatched functions of one sequence.

    ``start(key) -> (data, last_action, key)``; ``act(data, last_action, key, gains) -> (data,
    action, fell, fell_mid, key)`` runs one random allowed action to its end under the feedback
    gains ``gains`` (a ``stepgen.BalanceGains``, traced, so variants share one program)."""
    cfg = env.config.env
    cos_tilt = jnp.cos(jnp.radians(cfg.fall_tilt_deg))

    def start(key):
        key, data, _, _ = env.scene.start(key)
        return data, jnp.int32(macro.NO_ACTION), key

    def act(data, last_action, key, gains):
        key, pick = jax.random.split(key)
        allowed = ~macro.dangerous_mask(last_action)
        action = jax.random.choice(pick, macro.NUM_ACTIONS, p=allowed / jnp.sum(allowed)).astype(
            jnp.int32
        )
        data, trace = stepgen.rollout_action(
            env.mjx_model, env.gait, gains, env.bodies, data, action, env.substeps
        )
        data = mjx.forward(env.mjx_model, data)
        features = env.scene.measure(data, jnp.zeros(2))
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        fell = features.fallen | ~finite
        down = (trace.pelvis_pos[:, 2] < cfg.fall_pelvis_z) | (trace.torso_up_z < cos_tilt)
        return data, action, fell, fell | jnp.any(down), key

    return start, act


def sequence_keys(seed: int, indices) -> jax.Array:
    base = jax.random.PRNGKey(seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.asarray(indices, jnp.uint32))


def parse_variant(text: str, base: stepgen.BalanceGains) -> stepgen.BalanceGains:
    """``base`` with the ``name=value`` pairs of ``text`` (comma-separated; ``base``: none)."""
    if text.strip() in ("", "base"):
        return base
    changes = {}
    for pair in text.split(","):
        name, sep, value = pair.partition("=")
        name = name.strip()
        if not sep or name not in {f.name for f in dataclasses.fields(base)}:
            raise SystemExit(f"stepgen_stress: --variant {text!r}: {pair!r} is not GAIN=VALUE")
        changes[name] = float(value)
    return dataclasses.replace(base, **changes)


def run(
    cfg: config_lib.Config,
    indices,
    length: int,
    seed: int,
    gains: list[stepgen.BalanceGains] | None = None,
    log=print,
    env=None,
    on_position=None,
) -> list[dict[str, np.ndarray]]:
    """Runs the sequences ``indices`` under each of ``gains`` (default: the env's), all in one
    batch; the same starts and action draws for every variant. Per variant, per position
    (length, N) arrays ``action``, ``fell``, ``fell_mid`` and ``alive`` (the sequence had not
    fallen before this action). ``on_position(done, outs)``, if given, sees the variants' arrays
    of the first ``done`` positions after each position (to save a run cut short)."""
    env = env or StepLevelEnv(cfg)
    gains = gains or [env.gains]
    start, act = make_stress(env)
    n, v = len(indices), len(gains)
    keys = jnp.tile(sequence_keys(seed, indices), (v, 1))
    batch_gains = jax.tree.map(lambda *g: jnp.repeat(jnp.asarray(g, jnp.float32), n), *gains)
    data, last, keys = jax.jit(jax.vmap(start))(keys)
    step = jax.jit(jax.vmap(act))
    alive = np.ones(n * v, bool)
    out = {name: np.zeros((length, n * v), bool) for name in ("fell", "fell_mid", "alive")}
    out["action"] = np.zeros((length, n * v), np.int32)

    def split(arrays, done):  # per variant, the first ``done`` positions
        return [{k: a[:done, i * n : (i + 1) * n] for k, a in arrays.items()} for i in range(v)]

    began = time.monotonic()
    for position in range(length):
        data, last, fell, fell_mid, keys = step(data, last, keys, batch_gains)
        out["action"][position] = np.asarray(last)
        out["alive"][position] = alive
        out["fell"][position] = np.asarray(fell) & alive
        out["fell_mid"][position] = np.asarray(fell_mid) & alive
        alive = alive & ~out["fell"][position]
        up = ", ".join(f"{int(alive[i * n : (i + 1) * n].sum())}" for i in range(v))
        log(
            f"action {position + 1}/{length}: {up} of {n} up, {time.monotonic() - began:.0f} s",
            flush=True,
        )
        if on_position is not None:
            on_position(position + 1, split(out, position + 1))
    return split(out, length)


def per_10k(falls: int, actions: int) -> float | None:
    return 1e4 * falls / actions if actions else None


def summarise(out: dict[str, np.ndarray], indices) -> dict:
    """Falls per 10,000 actions overall, by action id and by position, and every fall."""
    alive, fell, mid, action = out["alive"], out["fell"], out["fell_mid"], out["action"]
    executed = int(alive.sum())
    by_action = {}
    for a in range(macro.NUM_ACTIONS):
        ran = alive & (action == a)
        by_action[str(a)] = {
            "actions": int(ran.sum()),
            "falls": int((fell & (action == a)).sum()),
            "falls_mid_action": int((mid & (action == a)).sum()),
            "falls_per_10k": per_10k(int((fell & (action == a)).sum()), int(ran.sum())),
        }
    by_position = [
        {
            "position": p,
            "actions": int(alive[p].sum()),
            "falls": int(fell[p].sum()),
            "falls_per_10k": per_10k(int(fell[p].sum()), int(alive[p].sum())),
        }
        for p in range(alive.shape[0])
    ]
    falls = []
    for p, s in zip(*np.nonzero(fell), strict=True):
        falls.append(
            {
                "sequence": int(indices[s]),
                "position": int(p),
                "action": int(action[p, s]),
                "actions_before": [int(a) for a in action[:p, s]],
            }
        )
    falls.sort(key=lambda f: (f["sequence"], f["position"]))
    return {
        "sequences": int(alive.shape[1]),
        "length": int(alive.shape[0]),
        "actions": executed,
        "falls": int(fell.sum()),
        "falls_mid_action": int(mid.sum()),
        "falls_per_10k": per_10k(int(fell.sum()), executed),
        "falls_mid_action_per_10k": per_10k(int(mid.sum()), executed),
        "sequences_up": int(alive.shape[1] - fell.any(axis=0).sum()),
        "by_action": by_action,
        "by_position": by_position,
        "fall_list": falls,
    }


def format_summary(s: dict) -> str:
    def num(v):
        return "-" if v is None else f"{v:.1f}"

    lines = [
        f"{s['sequences']} sequences of {s['length']} actions: {s['actions']:,} actions run,"
        f" {s['falls']} falls ({num(s['falls_per_10k'])} per 10,000),"
        f" {s['falls_mid_action']} falls mid-action ({num(s['falls_mid_action_per_10k'])}"
        f" per 10,000), {s['sequences_up']} sequences up at the end",
        "| action | actions | falls | per 10,000 | falls mid-action |",
        "| ---: | ---: | ---: | ---: | ---: |",
    ]
    for a, r in s["by_action"].items():
        lines.append(
            f"| {a} | {r['actions']:,} | {r['falls']} | {num(r['falls_per_10k'])} |"
            f" {r['falls_mid_action']} |"
        )
    fell_at = [r for r in s["by_position"] if r["falls"]]
    lines.append(
        "falls by position: "
        + (", ".join(f"{r['position']}: {r['falls']}/{r['actions']}" for r in fell_at) or "none")
    )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="a high-level config")
    parser.add_argument("--set", action="append", default=[], help="config overrides")
    parser.add_argument("--sequences", type=int, default=4096, help="N: sequences, in one batch")
    parser.add_argument("--length", type=int, default=50, help="L: actions per sequence")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--replay", type=int, action="append", help="only these sequence indices")
    parser.add_argument(
        "--variant",
        action="append",
        help="feedback gains to run beside the others, e.g. 'com_kd=0.6' or 'base' (default:"
        " the env's alone); every variant gets the same sequences",
    )
    parser.add_argument("--json", help="write the summary here")
    args = parser.parse_args(argv)
    if args.sequences < 1 or args.length < 1:
        parser.error("--sequences and --length must be at least 1")
    enable_compilation_cache()
    cfg = config_lib.load(Path(args.config), args.set)
    if cfg.phase != "high_level":
        parser.error(f"--config must be a high-level config, not phase {cfg.phase}")
    env = StepLevelEnv(cfg)
    names = args.variant or ["base"]
    gains = [parse_variant(name, env.gains) for name in names]
    indices = args.replay or list(range(args.sequences))
    began = time.monotonic()

    def report(outs, done):
        variants = []
        for name, g, out in zip(names, gains, outs, strict=True):
            summary = summarise(out, indices)
            variants.append({"variant": name, "gains": dataclasses.asdict(g), **summary})
        return {
            "device": jax.devices()[0].device_kind,
            "backend": jax.default_backend(),
            "jax": jax.__version__,
            "python": platform.python_version(),
            "commit": git_commit(),
            "config": str(args.config),
            "overrides": args.set,
            "joint_noise": cfg.sim.joint_noise,
            "seed": args.seed,
            "positions_done": done,
            "seconds_with_compile": time.monotonic() - began,
            "variants": variants,
        }

    def save(done, outs):  # every 5 positions, so a run cut short keeps what it measured
        if args.json and (done % 5 == 0 or done == args.length):
            Path(args.json).write_text(json.dumps(report(outs, done), indent=2) + "\n")

    outs = run(cfg, indices, args.length, args.seed, gains, env=env, on_position=save)
    for variant in report(outs, args.length)["variants"]:
        print(f"variant {variant['variant']}:\n{format_summary(variant)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
