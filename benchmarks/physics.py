"""Bare batched MJX physics speed: the Atlas scene (and variants of it) against the MJX humanoid.

Every Atlas copy starts at ``stand`` with jittered joints and its servos holding the keyframe; every
humanoid copy starts at its ``qpos0`` with the same jitter and zero controls. Each configuration is
compiled once (timed apart), then stepped ``--steps`` steps per repetition; the median repetition
gives physics steps/s (batch * steps / seconds), timed after ``block_until_ready``.

    python benchmarks/physics.py                       # CPU-sized defaults
    python benchmarks/physics.py --batch-sizes 4096,16384,65536 --variants full,feet
    python benchmarks/physics.py --json results.json   # machine-readable copy of the table
    python benchmarks/physics.py --variants full,full+fixed,full+feet4 --stand-seconds 10
    python benchmarks/physics.py --batch-sizes 64 --steps 10 --profile /tmp/prof  # then
    python benchmarks/trace_summary.py /tmp/prof       # kernels, syncs, longest kernels

Atlas variants (one piece removed at a time, to find where the time goes):
  full       the scene as shipped: feet + fall geometry touch the floor, visual geoms stripped
  feet       only the feet (12 contact spheres) touch the floor
  nocontact  no contacts at all
  visual     as full, but with the visual-only geoms left in (what stripping them saves)
  iter1      as full, with 1 solver iteration and 4 line-search iterations
  cg         as full, with the CG solver instead of Newton
  dt10       as full, with a 10 ms time step (same cost per step; shown for stability checks)

A variant may carry modifiers after '+', applied in order to the compiled host model (so masses
and inertias never change), for example ``feet+i2+ls4`` or ``full+feet4+fixed``:
  iN, lsN        N solver / line-search iterations
  cg, newton     the solver
  tol0           solver tolerance 0: every copy runs all iterations (no early exit)
  fixed          the solver's while loop as a loop of exactly opt.iterations passes (a scan: no
                 host check of the condition); same numbers. benchmarks/solver_loops.py says how
  unroll         the same passes unrolled: no solver loop in the program at all
  euler, implicitfast, rk4
                 the integrator. The scene disables eulerdamp, so ``euler`` integrates joint
                 damping and the servos' kv explicitly; add ``eulerdamp`` to make the damping
                 implicit again (one more factorisation per step). rk4 runs four forward passes.
  eulerdamp      clear the scene's eulerdamp disable flag
  dtX            time step X ms (dt2.5, dt10). Cost per step barely moves; simulated seconds per
                 second (sim_s_per_s) does. MuJoCo's refsafe holds the feet's contact time
                 constant (solref 0.01) at 2 * dt or more, so dt above 5 ms softens the feet
  pyramidal, elliptic
                 the friction cone (the scene's is pyramidal: 4 rows per condim-3 contact;
                 elliptic has 3 rows but a costlier cone in the Newton Hessian)
  condimN        contact dimension N (1, 3, 4 or 6) of the foot spheres (their priority makes
                 theirs the contact's). condim 1 is frictionless: a robot cannot walk on it, so
                 it only bounds what friction rows cost (and MJX has no condim 1 with elliptic
                 cones). 4 and 6 add torsional / rolling friction
  feet4          each foot touches the floor through 4 spheres, the sole box's corners; the
                 toe tips' 2 are switched off (contype = conaffinity = 0). The footprint loses
                 its front 36 mm: a stance that relies on the toe changes
  torsocap       the torso's collision box (4 plane contacts) becomes a capsule of the same
                 height (2); collision only, inertia unchanged
  nolimit        joint limits off (30 constraint rows fewer; the robot may bend past its range)
  jax, warp      the MJX implementation of this row (default: --impl), so that one run sets
                 MJX-Warp beside MJX-JAX: ``--variants full,full+warp``. MJX-Warp needs
                 warp-lang (pip install "mujoco-mjx[warp]"); without it a warp row reports the
                 error and the run goes on. MJX-Warp sizes its contact list for the whole batch
                 (every copy's candidate contacts, as MJX-JAX's slots); fixed and unroll patch
                 MJX-JAX's solver and are refused with it

The standing check (``--stand-seconds S``) reruns the compiled rollout from a fresh jittered start
for S simulated seconds at every batch up to ``--stand-max-batch`` and reports the fraction of
copies whose pelvis stayed above 0.6 m at every sample (one per repetition's ``--steps`` steps; a
fallen Atlas does not get up again) and stayed finite.

XLA flags (command buffers / CUDA graphs, while-loop handling) are read once, when jax starts, so a
flag is measured by running this script again with ``XLA_FLAGS`` set in the environment; the JSON
header records ``XLA_FLAGS``. An unknown flag aborts the process. Spellings in jax 0.9.2's and
0.11's XLA (benchmarks/device_session.sh stage ``physics`` uses them):
  --xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE
      which thunks go into CUDA graphs; an empty value turns command buffers off, a list of
      +NAME / -NAME edits XLA's default list (which has no WHILE or CONDITIONAL)
  --xla_gpu_graph_min_graph_size=1       capture regions of any size (default 5)
  --xla_enable_command_buffers_during_profiling=true
      a profile normally switches command buffers off; this keeps them
  --xla_gpu_command_buffer_unroll_loops=true   unroll known-trip-count loops inside a graph
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import dataclasses
import json
import math
import os
import platform
import re
import statistics
import sys
import time
import types
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mjxwalk  # noqa: E402, F401  (first: it imports mujoco.mjx without the Warp noise)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402

from benchmarks.solver_loops import solver_loop  # noqa: E402
from mjxwalk import atlas as atlas_lib  # noqa: E402
from mjxwalk import sim  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

VARIANTS = ("full", "feet", "nocontact", "visual", "iter1", "cg", "dt10")
STANDING_PELVIS_Z = 0.6  # m; the stand keyframe's pelvis is at 0.86 m

_DSBL = mujoco.mjtDisableBit
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
#: Modifiers that change how the program is built, not the model.
LOOP_MODIFIERS = ("fixed", "unroll")
IMPL_MODIFIERS = ("jax", "warp")
#: Every modifier's syntax, for the parser and its error message.
MODIFIER_RE = re.compile(
    r"(i|ls)[1-9][0-9]*|cg|newton|tol0|fixed|unroll|jax|warp|euler|implicitfast|rk4|eulerdamp"
    r"|dt[0-9]+(\.[0-9]+)?|pyramidal|elliptic|condim[1346]|feet4|torsocap|nolimit"
)
_TOE_TIPS = ("toe_right", "toe_left")


def _hinges(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """qpos addresses and ranges of the hinge joints (unlimited ones get an infinite range)."""
    hinges = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    limited = model.jnt_limited[hinges].astype(bool)[:, None]
    ranges = np.where(limited, model.jnt_range[hinges], [-np.inf, np.inf])
    return model.jnt_qposadr[hinges], ranges.astype(np.float32)


def _apply_modifier(model: mujoco.MjModel, tables: atlas_lib.Atlas, mod: str) -> None:
    """Edits the compiled host model in place for one modifier (see the module docstring)."""
    opt = model.opt
    if mod == "cg":
        opt.solver = mujoco.mjtSolver.mjSOL_CG
    elif mod == "newton":
        opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    elif mod == "tol0":
        opt.tolerance = 0.0
    elif mod in LOOP_MODIFIERS or mod in IMPL_MODIFIERS:
        pass  # a property of the program (loop_mode, impl_of), not of the model
    elif mod in _INTEGRATORS:
        opt.integrator = _INTEGRATORS[mod]
    elif mod == "eulerdamp":
        opt.disableflags &= ~int(_DSBL.mjDSBL_EULERDAMP)
    elif mod == "nolimit":
        opt.disableflags |= int(_DSBL.mjDSBL_LIMIT)
    elif mod in _CONES:
        opt.cone = _CONES[mod]
    elif mod.startswith("dt"):
        opt.timestep = float(mod[2:]) / 1e3
    elif mod.startswith("condim"):
        model.geom_condim[tables.foot_geoms] = int(mod[6:])
    elif mod == "feet4":
        # MJX picks its candidate geom pairs from contype / conaffinity when it builds the model,
        # so the switched-off spheres cost nothing (8 foot contacts instead of 12).
        off = [
            g
            for g, n in zip(tables.foot_geoms, atlas_lib.FOOT_GEOM_NAMES, strict=True)
            if n.endswith(_TOE_TIPS)
        ]
        model.geom_contype[off] = 0
        model.geom_conaffinity[off] = 0
    elif mod == "torsocap":
        torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "utorso_col")
        half_x, half_y, half_z = model.geom_size[torso]
        radius = max(half_x, half_y)
        model.geom_type[torso] = mujoco.mjtGeom.mjGEOM_CAPSULE
        model.geom_size[torso] = [radius, max(half_z - radius, 1e-3), 0.0]
    elif mod.startswith("ls"):
        opt.ls_iterations = int(mod[2:])
    elif mod.startswith("i"):
        opt.iterations = int(mod[1:])
    else:
        raise ValueError(f"unknown modifier {mod!r}")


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
    tables = atlas_lib.describe(model)
    for mod in modifiers:
        _apply_modifier(model, tables, mod)
    ctrl = np.zeros(model.nu)
    ctrl[tables.actuator_ids] = tables.stand_ctrl
    return model, tables.stand_qpos, ctrl


def loop_mode(spec: str) -> str:
    """How the solver's outer loop is built for this variant: while (MJX's own), fixed or unroll."""
    modes = [m for m in spec.split("+")[1:] if m in LOOP_MODIFIERS]
    return modes[-1] if modes else "while"


def impl_of(spec: str, default: str) -> str:
    """The MJX implementation of this variant: its last jax / warp modifier, else ``default``."""
    impls = [m for m in spec.split("+")[1:] if m in IMPL_MODIFIERS]
    return impls[-1] if impls else default


def humanoid() -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    model = mujoco.MjModel.from_xml_path(str(atlas_lib.humanoid_xml()))
    return model, model.qpos0.copy(), np.zeros(model.nu)


@dataclasses.dataclass
class Job:
    """One (model, batch) row: its host model, its programs once lowered, then compiled."""

    label: str
    mj_model: mujoco.MjModel
    qpos0: np.ndarray
    ctrl0: np.ndarray
    batch: int
    loop: str = "while"
    impl: str = "jax"
    pelvis_body: int = 1
    stand: bool = False
    row: dict = dataclasses.field(default_factory=dict)
    mjx_model: object = None
    init_args: tuple = ()
    blank: object = None  # sim.blank_data: MJX-Warp's empty batch state (None for MJX-JAX)
    lowered: dict = dataclasses.field(default_factory=dict)
    compiled: dict = dataclasses.field(default_factory=dict)


_ROLLOUTS: dict = {}


def _rollout_fn(loop: str):
    """``sim.rollout``, or for a patched solver loop a jit of a copy of its function: JAX caches
    traces by function object, so the same function would get back the program traced earlier
    under MJX's own loop for the same shapes, whichever jit wraps it."""
    if loop == "while":
        return sim.rollout
    if loop not in _ROLLOUTS:
        fn = sim.rollout.__wrapped__
        copy = types.FunctionType(
            fn.__code__, fn.__globals__, f"{fn.__name__}_{loop}", fn.__defaults__, fn.__closure__
        )
        copy.__kwdefaults__ = fn.__kwdefaults__
        copy.__annotations__ = fn.__annotations__
        _ROLLOUTS[loop] = jax.jit(
            copy, static_argnames=("n_steps", "trace_every", "pelvis_body", "torso_body")
        )
    return _ROLLOUTS[loop]


def _while_loops(hlo_text: str) -> dict:
    """XLA while loops in an optimised HLO module, and how many have a trip count XLA knows."""
    return {
        "xla_while_loops": len(re.findall(r"\bwhile\(", hlo_text)),
        "xla_known_trip_count": hlo_text.count("known_trip_count"),
    }


def lower(job: Job, steps: int) -> None:
    """Traces the job's start-state and rollout programs (in this thread: tracing holds the GIL,
    and the solver-loop swap is process-wide)."""
    m = job.mj_model
    job.row.update(
        model=job.label,
        batch=job.batch,
        impl=job.impl,
        nv=m.nv,
        ngeom=m.ngeom,
        dt=float(m.opt.timestep),
    )
    job.mjx_model = mjx.put_model(m, impl=job.impl)
    if job.impl == "warp" and hasattr(job.mjx_model.opt._impl, "warn_overflow"):
        # MuJoCo Warp prints a line from the kernel at every step whose solver stops at
        # opt.iterations (the scene's 3 mostly do; MJX-JAX stops as silently), which would time
        # the printing too
        job.mjx_model = job.mjx_model.tree_replace({"opt._impl.warn_overflow": 0})
    job.blank = sim.blank_data(m, job.mjx_model, job.batch)
    qpos_adr, ranges = _hinges(m)
    job.init_args = (
        job.mjx_model,
        jnp.asarray(job.qpos0),
        jnp.asarray(job.ctrl0, jnp.float32),
        jnp.asarray(qpos_adr),
        jnp.asarray(ranges),
        jax.random.PRNGKey(0),
        jnp.float32(0.02),
    )
    if job.impl == "jax":
        probe = mjx.make_data(job.mjx_model)._impl
        job.row.update(ncon=int(probe.contact.dist.shape[0]), nefc=int(probe.efc_J.shape[0]))
    else:
        job.row.update(naconmax=int(job.blank._impl.naconmax), njmax=int(job.blank._impl.njmax))
    t0 = time.perf_counter()
    job.lowered["init"] = sim.jittered_batch.lower(*job.init_args, job.batch, job.blank)
    data_shape = job.lowered["init"].out_info  # the batched Data's shapes, without a second trace
    with solver_loop(job.loop, m.opt.iterations) as replaced:
        job.lowered["run"] = _rollout_fn(job.loop).lower(
            job.mjx_model, data_shape, steps, steps, job.pelvis_body, job.pelvis_body
        )
    if job.loop != "while":
        job.row["solver_loop"] = job.loop
        if not replaced:
            raise RuntimeError(f"{job.label}: MJX's solver loop was not found to replace")
    job.row["lower_s"] = time.perf_counter() - t0


def compile_job(job: Job) -> None:
    t0 = time.perf_counter()
    job.compiled = {name: low.compile() for name, low in job.lowered.items()}
    job.row["compile_s"] = time.perf_counter() - t0
    # Some backends give no HLO text; the loop count is a diagnostic only.
    with contextlib.suppress(Exception):
        job.row.update(_while_loops(job.compiled["run"].as_text()))


def measure(job: Job, steps: int, repeats: int, stand_seconds: float, profile: Path | None):
    """Times the compiled rollout; then the standing check and the profile, if asked for."""
    row, init, run = job.row, job.compiled["init"], job.compiled["run"]
    data = init(*job.init_args, job.blank)
    jax.block_until_ready(data)
    data, trace = run(job.mjx_model, data)  # warm-up
    jax.block_until_ready(trace)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        data, trace = run(job.mjx_model, data)
        jax.block_until_ready(trace)
        times.append(time.perf_counter() - t0)
    median = statistics.median(times)
    row.update(
        steps_per_s=job.batch * steps / median,
        ms_per_step=1e3 * median / steps,
        sim_s_per_s=job.batch * steps * row["dt"] / median,
        spread=(max(times) - min(times)) / median,
        finite=bool(np.all(np.asarray(trace["finite"]))),
        standing=float(np.mean(np.asarray(trace["pelvis_z"][-1]) > STANDING_PELVIS_Z)),
    )
    if job.stand and stand_seconds > 0:
        row.update(_stand_check(job, steps, stand_seconds))
    if profile is not None:
        try:
            row["profile_dir"] = str(_profile(job, data, steps, profile))
        except Exception as err:  # the timing stands; the trace's own failure is reported
            row["profile_error"] = _error(err)
            with contextlib.suppress(Exception):
                jax.profiler.stop_trace()


def _stand_check(job: Job, steps: int, seconds: float) -> dict:
    """Steps a fresh start ``seconds`` of simulated time with the compiled rollout; which copies
    kept the pelvis up at every sample, and stayed finite."""
    chunks = math.ceil(seconds / (steps * job.row["dt"]))
    data = job.compiled["init"](*job.init_args, job.blank)
    lowest = np.full(job.batch, np.inf)
    finite = np.ones(job.batch, bool)
    t0 = time.perf_counter()
    for _ in range(chunks):
        data, trace = job.compiled["run"](job.mjx_model, data)
        lowest = np.minimum(lowest, np.nan_to_num(np.asarray(trace["pelvis_z"]), nan=-1).min(0))
        finite &= np.asarray(trace["finite"]).all(0)
    return {
        "stand_s": chunks * steps * job.row["dt"],
        "stood_all_the_time": float(np.mean((lowest > STANDING_PELVIS_Z) & finite)),
        "stand_finite": float(np.mean(finite)),
        "stand_lowest_pelvis_z": float(np.min(lowest)),
        "stand_wall_s": time.perf_counter() - t0,
    }


def _profile(job: Job, data, steps: int, root: Path, repeats: int = 2) -> Path:
    """``repeats`` more repetitions inside ``jax.profiler.trace``; trace_summary.py reads them.

    ``create_perfetto_trace`` exists in jax 0.9.2 (and in the 0.4.x line before it); it rewrites
    the run's ``*.trace.json.gz`` as ``perfetto_trace.json.gz``. Should a later jax write no
    trace JSON, trace_summary.py reads the ``*.xplane.pb`` instead.
    """
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{job.label}_b{job.batch}")
    out = root / name
    out.mkdir(parents=True, exist_ok=True)
    options = jax.profiler.ProfileOptions()
    options.python_tracer_level = 0  # Python frames would swamp the trace and its size
    with jax.profiler.trace(str(out), create_perfetto_trace=True, profiler_options=options):
        for i in range(repeats):
            with jax.profiler.TraceAnnotation(f"physics_rep_{i}"):
                data, trace = job.compiled["run"](job.mjx_model, data)
                jax.block_until_ready(trace)
    meta = {
        "model": job.label,
        "batch": job.batch,
        "steps_per_repetition": steps,
        "repetitions": repeats,
        "annotation_prefix": "physics_rep_",
        "xla_flags": os.environ.get("XLA_FLAGS"),
        "device": str(jax.devices()[0]),
    }
    (out / "profile_meta.json").write_text(json.dumps(meta, indent=2))
    return out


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
    parser.add_argument(
        "--variants", default="full", help=f"comma-separated, of {VARIANTS} (+modifiers)"
    )
    parser.add_argument("--no-humanoid", action="store_true", help="skip the MJX humanoid rows")
    parser.add_argument(
        "--impl",
        default="jax",
        choices=IMPL_MODIFIERS,
        help="MJX implementation of every row without a jax / warp modifier (the humanoid's too)",
    )
    parser.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    parser.add_argument(
        "--compile-workers",
        type=int,
        default=1,
        help="compile every program first, this many at a time, then time them one by one "
        "(1: compile each just before timing it, as before)",
    )
    parser.add_argument(
        "--stand-seconds",
        type=float,
        default=0.0,
        help="after timing, check that every Atlas copy stands this many simulated seconds",
    )
    parser.add_argument(
        "--stand-max-batch",
        type=int,
        default=4096,
        help="the standing check runs only at batch sizes up to this (it costs seconds / dt steps)",
    )
    parser.add_argument(
        "--profile",
        type=Path,
        help="after timing, trace 2 more repetitions of every row into DIR/<row> (jax.profiler)",
    )
    args = parser.parse_args(argv)
    try:
        args.batch_sizes = [int(b) for b in args.batch_sizes.split(",")]
    except ValueError:
        parser.error(f"--batch-sizes must be comma-separated integers, got {args.batch_sizes!r}")
    if any(b < 1 for b in args.batch_sizes) or args.steps < 1 or args.repeats < 1:
        parser.error("batch sizes, --steps and --repeats must be positive")
    if args.compile_workers < 1 or args.stand_seconds < 0:
        parser.error("--compile-workers must be positive and --stand-seconds not negative")
    args.variants = args.variants.split(",")
    for variant in args.variants:
        name, *modifiers = variant.split("+")
        if name not in VARIANTS:
            parser.error(f"unknown variant {name!r}; choose from {', '.join(VARIANTS)}")
        for mod in modifiers:
            if not MODIFIER_RE.fullmatch(mod):
                parser.error(f"unknown modifier {mod!r} in {variant!r} (see --help)")
        if impl_of(variant, args.impl) == "warp" and loop_mode(variant) != "while":
            parser.error(f"{variant!r}: fixed and unroll patch MJX-JAX's solver, not MJX-Warp's")
    return args


def jobs_for(args) -> list[Job]:
    jobs = []
    for batch in args.batch_sizes:
        if not args.no_humanoid:
            jobs.append(Job("humanoid", *humanoid(), batch, impl=args.impl))
        for name in args.variants:
            model, qpos0, ctrl0 = atlas_variant(name)
            jobs.append(
                Job(
                    f"atlas/{name}",
                    model,
                    qpos0,
                    ctrl0,
                    batch,
                    loop=loop_mode(name),
                    impl=impl_of(name, args.impl),
                    pelvis_body=atlas_lib.describe(model).pelvis_body,
                    stand=batch <= args.stand_max_batch,
                )
            )
    return jobs


def _error(err: Exception) -> str:
    return f"{type(err).__name__}: {str(err).splitlines()[0][:160] if str(err) else ''}"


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
        "xla_flags": os.environ.get("XLA_FLAGS"),
        "compile_workers": args.compile_workers,
        "stand_seconds": args.stand_seconds,
    }
    print(" ".join(f"{k}={v}" for k, v in header.items()), flush=True)
    jobs = jobs_for(args)
    live = set()  # ids: a Job holds arrays, so it cannot be compared with ==
    for job in jobs:  # tracing is serial (GIL); an unbuildable row ends that row, not the run
        try:
            lower(job, args.steps)
            live.add(id(job))
        except Exception as err:
            job.row.setdefault("model", job.label)
            job.row.update(batch=job.batch, error=_error(err))
    failed: dict[int, str] = {}
    if args.compile_workers > 1:
        # XLA compiles outside the GIL, so programs compile side by side; timing waits for all
        # of them, so that no compile competes with a timed run for the host.
        with concurrent.futures.ThreadPoolExecutor(args.compile_workers) as pool:
            futures = {id(j): pool.submit(compile_job, j) for j in jobs if id(j) in live}
            for job in jobs:
                if id(job) not in futures:
                    continue
                err = futures[id(job)].exception()
                if err is not None:
                    failed[id(job)] = _error(err)
    print(
        f"{'model':<28}{'batch':>8}{'compile s':>11}{'steps/s':>14}{'ms/step':>10}"
        f"{'spread':>8}{'vs humanoid':>13}{'stood':>7}",
        flush=True,
    )
    rows, ref = [], None
    for job in jobs:
        if job.label == "humanoid":
            ref = None
        if id(job) in live and id(job) not in failed:
            try:
                if not job.compiled:
                    compile_job(job)
                measure(job, args.steps, args.repeats, args.stand_seconds, args.profile)
            except Exception as err:  # an out-of-memory batch ends that row, not the run
                job.row["error"] = _error(err)
        elif id(job) in failed:
            job.row["error"] = failed[id(job)]
        job.compiled = {}  # frees the row's device buffers and executables before the next
        rows.append(job.row)
        _print(job.row, ref)
        if job.label == "humanoid" and "steps_per_s" in job.row:
            ref = job.row
        if args.json:  # after every row, so a run cut short by a timeout still leaves its rows
            args.json.write_text(json.dumps({"header": header, "rows": rows}, indent=2))
    return 0


def _print(row, ref):
    if "error" in row:
        print(f"{row['model']:<28}{row['batch']:>8}  {row['error']}", flush=True)
        return
    ratio = ""
    if ref is not None and "steps_per_s" in ref:
        ratio = f"{row['steps_per_s'] / ref['steps_per_s']:.2f}"
        row["vs_humanoid"] = row["steps_per_s"] / ref["steps_per_s"]
    stood = row.get("stood_all_the_time")
    print(
        f"{row['model']:<28}{row['batch']:>8}{row['compile_s']:>11.1f}{row['steps_per_s']:>14,.0f}"
        f"{row['ms_per_step']:>10.2f}{row['spread']:>8.2f}{ratio:>13}"
        f"{'' if stood is None else f'{stood:.0%}':>7}",
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())
