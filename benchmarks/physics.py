"""Bare batched MJX physics speed: the Atlas scene (and variants of it) against the MJX humanoid.

Every Atlas copy starts at ``stand`` with jittered joints and its servos holding the keyframe; every
humanoid copy starts at its ``qpos0`` with the same jitter and zero controls. Each configuration is
compiled once (timed apart), then stepped ``--steps`` steps per repetition; the median repetition
gives physics steps/s (batch * steps / seconds), timed after ``block_until_ready``.

    python benchmarks/physics.py                       # CPU-sized defaults
    python benchmarks/physics.py --batch-sizes 4096,16384,65536 --variants full,feet
    python benchmarks/physics.py --json results.json   # machine-readable copy of the table

Atlas variants (one piece removed at a time, to find where the time goes):
  full       the scene as shipped: feet + fall geometry touch the floor, visual geoms stripped
  feet       only the feet (12 contact spheres) touch the floor
  nocontact  no contacts at all
  visual     as full, but with the visual-only geoms left in (what stripping them saves)
  iter1      as full, with 1 solver iteration and 4 line-search iterations
  cg         as full, with the CG solver instead of Newton
  dt10       as full, with a 10 ms time step (same cost per step; shown for stability checks)

A variant may carry solver modifiers after '+': iN (N solver iterations), lsN (N line-search
iterations), cg or newton. For example ``feet+i2+ls4``.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import statistics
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

from mjxwalk import atlas as atlas_lib  # noqa: E402
from mjxwalk import sim  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

VARIANTS = ("full", "feet", "nocontact", "visual", "iter1", "cg", "dt10")


def _hinges(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """qpos addresses and ranges of the hinge joints (unlimited ones get an infinite range)."""
    hinges = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    limited = model.jnt_limited[hinges].astype(bool)[:, None]
    ranges = np.where(limited, model.jnt_range[hinges], [-np.inf, np.inf])
    return model.jnt_qposadr[hinges], ranges.astype(np.float32)


def atlas_variant(spec: str) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """The host model of one variant (``name[+modifier...]``), and its start qpos and ctrl."""
    name, *modifiers = spec.split("+")
    contacts = {"feet": "feet", "nocontact": "none"}.get(name, "full")
    model = atlas_lib.load_model(contacts=contacts, visual=(name == "visual"))
    if name == "iter1":
        model.opt.iterations, model.opt.ls_iterations = 1, 4
    elif name == "cg":
        model.opt.solver = mujoco.mjtSolver.mjSOL_CG
    elif name == "dt10":
        model.opt.timestep = 0.01
    for mod in modifiers:
        if mod == "cg":
            model.opt.solver = mujoco.mjtSolver.mjSOL_CG
        elif mod == "newton":
            model.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
        elif mod.startswith("ls"):
            model.opt.ls_iterations = int(mod[2:])
        elif mod.startswith("i"):
            model.opt.iterations = int(mod[1:])
    tables = atlas_lib.describe(model)
    ctrl = np.zeros(model.nu)
    ctrl[tables.actuator_ids] = tables.stand_ctrl
    return model, tables.stand_qpos, ctrl


def humanoid() -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    model = mujoco.MjModel.from_xml_path(str(atlas_lib.humanoid_xml()))
    return model, model.qpos0.copy(), np.zeros(model.nu)


def measure(label, mj_model, qpos0, ctrl0, batch, steps, repeats, impl) -> dict:
    row = {"model": label, "batch": batch, "nv": mj_model.nv, "ngeom": mj_model.ngeom}
    try:
        mjx_model = mjx.put_model(mj_model, impl=impl)
        qpos_adr, ranges = _hinges(mj_model)
        data = sim.jittered_batch(
            mjx_model,
            jnp.asarray(qpos0),
            jnp.asarray(ctrl0, jnp.float32),
            jnp.asarray(qpos_adr),
            jnp.asarray(ranges),
            jax.random.PRNGKey(0),
            jnp.float32(0.02),
            batch,
        )
        jax.block_until_ready(data)
        t0 = time.perf_counter()
        run = sim.rollout.lower(mjx_model, data, steps, steps, 1, 1).compile()
        row["compile_s"] = time.perf_counter() - t0
        data, trace = run(mjx_model, data)  # warm-up
        jax.block_until_ready(trace)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            data, trace = run(mjx_model, data)
            jax.block_until_ready(trace)
            times.append(time.perf_counter() - t0)
        median = statistics.median(times)
        row.update(
            steps_per_s=batch * steps / median,
            ms_per_step=1e3 * median / steps,
            spread=(max(times) - min(times)) / median,
            finite=bool(np.all(np.asarray(trace["finite"]))),
            standing=float(np.mean(np.asarray(trace["pelvis_z"][-1]) > 0.6)),
        )
    except Exception as err:  # an out-of-memory batch ends that row, not the run
        row["error"] = f"{type(err).__name__}: {str(err).splitlines()[0][:120]}"
    return row


def parse_args(argv=None):
    cpu = jax.default_backend() == "cpu"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--batch-sizes",
        default="64,256" if cpu else "4096,16384,65536,131072",
        help="comma-separated batch sizes",
    )
    parser.add_argument("--steps", type=int, default=100, help="physics steps per repetition")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--variants", default="full", help=f"comma-separated, of {VARIANTS}")
    parser.add_argument("--no-humanoid", action="store_true", help="skip the MJX humanoid rows")
    parser.add_argument("--impl", default="jax", choices=("jax", "warp"), help="MJX backend")
    parser.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    try:
        args.batch_sizes = [int(b) for b in args.batch_sizes.split(",")]
    except ValueError:
        parser.error(f"--batch-sizes must be comma-separated integers, got {args.batch_sizes!r}")
    if any(b < 1 for b in args.batch_sizes) or args.steps < 1 or args.repeats < 1:
        parser.error("batch sizes, --steps and --repeats must be positive")
    args.variants = args.variants.split(",")
    for variant in args.variants:
        name, *modifiers = variant.split("+")
        if name not in VARIANTS:
            parser.error(f"unknown variant {name!r}; choose from {', '.join(VARIANTS)}")
        for mod in modifiers:
            if mod not in ("cg", "newton") and not re.fullmatch(r"(i|ls)[1-9][0-9]*", mod):
                parser.error(f"unknown modifier {mod!r} in {variant!r} (iN, lsN, cg, newton)")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    enable_compilation_cache()
    device = jax.devices()[0]
    header = {
        "device": f"{device.platform}:{getattr(device, 'device_kind', '')}",
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "impl": args.impl,
        "steps": args.steps,
        "repeats": args.repeats,
        "host": platform.node(),
    }
    print(" ".join(f"{k}={v}" for k, v in header.items()), flush=True)
    rows = []
    print(
        f"{'model':<16}{'batch':>8}{'compile s':>11}{'steps/s':>14}{'ms/step':>10}"
        f"{'spread':>8}{'vs humanoid':>13}",
        flush=True,
    )
    for batch in args.batch_sizes:
        ref = None
        if not args.no_humanoid:
            ref = measure("humanoid", *humanoid(), batch, args.steps, args.repeats, args.impl)
            rows.append(ref)
            _print(ref, None)
        for name in args.variants:
            row = measure(
                f"atlas/{name}", *atlas_variant(name), batch, args.steps, args.repeats, args.impl
            )
            rows.append(row)
            _print(row, ref)
    if args.json:
        args.json.write_text(json.dumps({"header": header, "rows": rows}, indent=2))
    return 0


def _print(row, ref):
    if "error" in row:
        print(f"{row['model']:<20}{row['batch']:>8}  {row['error']}", flush=True)
        return
    ratio = ""
    if ref is not None and "steps_per_s" in ref:
        ratio = f"{row['steps_per_s'] / ref['steps_per_s']:.2f}"
        row["vs_humanoid"] = row["steps_per_s"] / ref["steps_per_s"]
    print(
        f"{row['model']:<20}{row['batch']:>8}{row['compile_s']:>11.1f}{row['steps_per_s']:>14,.0f}"
        f"{row['ms_per_step']:>10.2f}{row['spread']:>8.2f}{ratio:>13}",
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())
