"""How a low-level policy moves and falls: its direction of travel against the goal's bearing.

Runs the trials ``mjxwalk.evaluate --seed S --goal-distance D`` runs, with the evaluation's own
rollout (``evaluation.make_rollout``) one env step a call, and records before every step the
whole robot's centre of mass and the pelvis's and torso's poses. For each trial's first episode
it reports:

- ``bearing_deg``: where the goal lay from the start heading (the pelvis's x axis, Atlas's
  forward), positive to the left;
- ``travel_bearing_deg`` and ``travelled_m``: where the CoM went, net, from the same heading;
- ``v_forward`` and ``v_left``: the CoM's mean velocity in the pelvis's heading frame, so a
  negative ``v_forward`` is moving backwards, whatever the direction of the goal;
- ``yaw_change_deg``: how far the pelvis turned;
- ``fall_direction``: for a fall, where the torso leaned at the end (forward, backward, left or
  right of the heading);
- ``speed_by_second``: the CoM's mean speed on the floor in each whole second of the trial.

The summary groups the trials by bearing: ahead (within 60 degrees), side (60 to 120) and behind
(over 120), with goals, falls and the mean body-frame velocity of each. ``by_second`` is the
trials' life table: for each second k, how many were still in their first episode at k s, how
many fell or reached the goal before k + 1 s, and the mean speed of those that lived through it.

    python benchmarks/low_level_gait.py --run-dir runs/walk --trials 32 --json gait.json

It needs a run folder with a checkpoint of a low-level config. On a CPU 32 trials of 10 s take
about 3 minutes, the compile included.
"""

from __future__ import annotations

import argparse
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

from benchmarks.common import git_commit  # noqa: E402
from mjxwalk import render, sim  # noqa: E402
from mjxwalk.errors import UserError  # noqa: E402
from mjxwalk.evaluation import rollout as rollout_lib  # noqa: E402
from mjxwalk.evaluation import run as run_lib  # noqa: E402
from mjxwalk.jax_setup import enable_compilation_cache  # noqa: E402

#: Bearing sectors of the summary, by the goal's absolute bearing from the start heading.
SECTORS = (("ahead", 0.0, 60.0), ("side", 60.0, 120.0), ("behind", 120.0, 180.0 + 1e-9))
#: The start and the last moments of a trial are left out of its mean velocity: the first
#: actions from a standstill, and the fall itself.
SKIP_START_S, SKIP_END_S = 0.5, 0.6


def heading_frame(pelvis_xmat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(yaw, forward, left)`` of pelvis rotation matrices (..., 3, 3): the heading angle (rad)
    of the pelvis's x axis in the floor plane, and the unit forward and left vectors (..., 2)."""
    forward = pelvis_xmat[..., :2, 0]
    forward = forward / np.linalg.norm(forward, axis=-1, keepdims=True)
    left = np.stack([-forward[..., 1], forward[..., 0]], axis=-1)
    return np.arctan2(forward[..., 1], forward[..., 0]), forward, left


def wrap_degrees(angle_rad) -> np.ndarray:
    """An angle in radians as degrees in [-180, 180)."""
    return (np.degrees(angle_rad) + 180.0) % 360.0 - 180.0


def bearing_degrees(origin: np.ndarray, target: np.ndarray, yaw: float) -> float:
    """Where ``target`` (x, y) lies from ``origin`` seen from the heading ``yaw``, positive to
    the left, in degrees."""
    d = np.asarray(target, float) - np.asarray(origin, float)
    return float(wrap_degrees(np.arctan2(d[1], d[0]) - yaw))


def fall_direction(torso_xmat: np.ndarray, forward: np.ndarray, left: np.ndarray) -> str:
    """Which way the torso leans from the heading: the largest of its up axis's components."""
    up = torso_xmat[:2, 2]
    lean = {
        "forward": up @ forward,
        "backward": -(up @ forward),
        "left": up @ left,
        "right": -(up @ left),
    }
    return max(lean, key=lean.get)


def trial_summary(trace: dict, i: int, period: float) -> dict:
    """One trial's row from the host arrays of ``record``: poses time-major (row t is the state
    before step t), outcomes per trial (its first episode's)."""
    rows = trace["com"].shape[0]
    ended = bool(trace["ended"][i])
    # The step that ends an episode auto-resets the env, so the last pose kept is the one before
    # it (one command period before the end).
    last = min(int(trace["steps"][i]), rows) - 1
    com = trace["com"][: last + 1, i, :2]
    yaw, forward, left = heading_frame(trace["pelvis_xmat"][: last + 1, i])
    yaw0 = float(yaw[0])
    fell, goal = ended and bool(trace["fell"][i]), ended and bool(trace["goal"][i])
    a = int(round(SKIP_START_S / period))
    b = max(a + 1, last - int(round(SKIP_END_S / period)))
    velocity = np.diff(com, axis=0) / period  # (last, 2): over step t
    v_forward = np.sum(velocity[a:b] * forward[a:b], axis=-1)
    v_left = np.sum(velocity[a:b] * left[a:b], axis=-1)
    net = com[-1] - com[0]
    per_second = int(round(1.0 / period))
    speed = np.linalg.norm(velocity, axis=-1)
    whole = len(speed) // per_second
    return {
        "trial": i,
        "end": "fell" if fell else "goal" if goal else "open",
        "time_s": (last + 1) * period if ended else None,
        "bearing_deg": bearing_degrees(com[0], trace["goal_xy"][i], yaw0),
        "travel_bearing_deg": float(wrap_degrees(np.arctan2(net[1], net[0]) - yaw0)),
        "travelled_m": float(np.linalg.norm(net)),
        "v_forward": float(np.mean(v_forward)) if len(v_forward) else None,
        "v_left": float(np.mean(v_left)) if len(v_left) else None,
        "backward_share": float(np.mean(v_forward < 0)) if len(v_forward) else None,
        "yaw_change_deg": float(np.degrees(np.unwrap(yaw)[-1] - yaw0)),
        "fall_direction": (
            fall_direction(trace["torso_xmat"][last, i], forward[-1], left[-1]) if fell else None
        ),
        "speed_by_second": [
            float(x) for x in speed[: whole * per_second].reshape(whole, per_second).mean(1)
        ],
    }


def summarise(rows: list[dict]) -> dict:
    """Goals, falls and the mean body-frame velocity of each bearing sector, and every fall's
    direction."""
    out = {}
    for name, lo, hi in SECTORS:
        group = [r for r in rows if lo <= abs(r["bearing_deg"]) < hi]
        v = [r["v_forward"] for r in group if r["v_forward"] is not None]
        out[name] = {
            "trials": len(group),
            "goals": sum(r["end"] == "goal" for r in group),
            "falls": sum(r["end"] == "fell" for r in group),
            "v_forward_mean": float(np.mean(v)) if v else None,
            "moving_backward": sum(x < 0 for x in v),
        }
    directions = [r["fall_direction"] for r in rows if r["fall_direction"]]
    out["fall_directions"] = {d: directions.count(d) for d in sorted(set(directions))}
    errors = [
        abs(wrap_degrees(np.radians(r["travel_bearing_deg"] - r["bearing_deg"]))) for r in rows
    ]
    out["travel_vs_goal_bearing_deg_median"] = float(np.median(errors)) if errors else None
    out["by_second"] = life_table(rows)
    return out


def life_table(rows: list[dict]) -> list[dict]:
    """Per whole second k of the trials: ``alive`` (still in their first episode at k s),
    ``fell`` and ``goals`` (ended so before k + 1 s), and ``speed`` (the mean of
    ``speed_by_second[k]`` over the trials that lived through second k)."""
    ends = [r["time_s"] if r["time_s"] is not None else np.inf for r in rows]
    horizon = max((len(r["speed_by_second"]) for r in rows), default=0)
    finite = [t for t in ends if np.isfinite(t)]
    seconds = max(horizon, int(np.ceil(max(finite))) if finite else 0)
    table = []
    for k in range(seconds):
        alive = [r for r, t in zip(rows, ends, strict=True) if t > k]
        ending = [r for r in alive if r["time_s"] is not None and r["time_s"] <= k + 1]
        speeds = [r["speed_by_second"][k] for r in alive if len(r["speed_by_second"]) > k]
        table.append(
            {
                "second": k,
                "alive": len(alive),
                "fell": sum(r["end"] == "fell" for r in ending),
                "goals": sum(r["end"] == "goal" for r in ending),
                "speed": float(np.mean(speeds)) if speeds else None,
            }
        )
    return table


def yaw_quaternion(yaw_rad: float) -> np.ndarray:
    """(w, x, y, z) of a turn by ``yaw_rad`` about the world's z axis."""
    return np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])


def quaternion_product(a, b):
    """``a * b`` of (w, x, y, z) quaternions (..., 4)."""
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def moved_start(env, carry: dict, offset=(0.0, 0.0), yaw_deg: float = 0.0) -> dict:
    """The rollout's start turned by ``yaw_deg`` about the world's vertical through the origin,
    then moved by ``offset`` (x, y m), goals with it: the same trials as far as the physics
    goes (the floor is level and endless), but seen from elsewhere. A policy whose state were
    all relative to the robot would not tell them apart; the low-level state holds the CoM,
    the centre of pressure, the support polygon and the feet in world coordinates.

    The robot starts at rest (``Scene.start``), so its velocities need no turning. The state is
    forward-computed again and its observation measured again."""
    state = carry["state"]
    c, s_ = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    turn = jnp.asarray([[c, -s_], [s_, c]], jnp.float32)
    shift = jnp.asarray(offset, jnp.float32)
    qpos = state.data.qpos
    xy = qpos[:, :2] @ turn.T + shift
    quat = quaternion_product(
        jnp.asarray(yaw_quaternion(np.radians(yaw_deg)), jnp.float32), qpos[:, 3:7]
    )
    qpos = qpos.at[:, :2].set(xy).at[:, 3:7].set(quat)
    data = jax.vmap(lambda d: sim.physics_forward(env.mjx_model, d))(state.data.replace(qpos=qpos))
    goal = state.goal @ turn.T + shift
    features = jax.vmap(env.measure)(data, goal)
    obs = jax.vmap(env.observe)(features, state.history)
    state = state.replace(data=data, goal=goal, obs=obs, final_obs=obs)
    # (the forward pass normalises the turned quaternions, so qpos0 is read back from it)
    return {**carry, "state": state, "goal": goal, "qpos0": data.qpos[carry["video_trial"]]}


def record(
    policy, trials: int, max_steps: int, seed: int, log=print, offset=(0.0, 0.0), yaw_deg=0.0
) -> tuple[dict, float]:
    """Runs the evaluation's own rollout (``evaluation.make_rollout``, the program
    ``mjxwalk.evaluate`` compiles, so a persistent compilation cache serves both) one env step a
    call until every first episode has ended or ``max_steps``, keeping the CoM and the pelvis's
    and torso's poses before every step."""
    trainer, env = policy.actor, policy.actor.env
    atlas = env.atlas
    every = render.frame_interval(env.substeps, env.dt)  # the evaluation's own rollout
    rollout = rollout_lib.make_rollout(trainer, trials, max_steps, every)
    carry = jax.jit(rollout.start)(jax.random.PRNGKey(seed), jnp.int32(0))
    if tuple(offset) != (0.0, 0.0) or yaw_deg:
        carry = jax.jit(lambda c: moved_start(env, c, offset, yaw_deg))(carry)
    advance = jax.jit(rollout.advance)

    @jax.jit
    def pose(data):
        return {
            "com": data.subtree_com[:, 0],
            "pelvis_xmat": data.xmat[:, atlas.pelvis_body],
            "torso_xmat": data.xmat[:, atlas.torso_body],
        }

    began, poses = time.monotonic(), []
    for t in range(max_steps):
        poses.append(jax.tree.map(np.asarray, pose(carry["state"].data)))
        carry = advance(policy.params, carry, jnp.int32(t + 1))
        if t == 0:
            log(f"compiled and stepped once in {time.monotonic() - began:.0f} s", flush=True)
        if bool(jnp.all(carry["outcome"]["ended"])):
            break
    trace = {k: np.stack([p[k] for p in poses]) for k in poses[0]}
    outcome = jax.tree.map(np.asarray, carry["outcome"])
    trace.update(
        steps=outcome["steps"],
        ended=outcome["ended"],
        fell=outcome["fell"],
        goal=outcome["reached_goal"],
        goal_xy=np.asarray(carry["goal"]),
    )
    return trace, time.monotonic() - began


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", required=True, help="a low-level run folder")
    parser.add_argument("--step", type=int, help="checkpoint step (default: the latest)")
    parser.add_argument("--trials", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0, help="as mjxwalk.evaluate's --seed")
    parser.add_argument(
        "--goal-distance", type=float, default=5.0, help="m, as mjxwalk.evaluate's; 0: the run's"
    )
    parser.add_argument("--max-seconds", type=float, default=10.0, help="cap on each trial")
    parser.add_argument(
        "--start-offset",
        default="0,0",
        help="X,Y m: start every trial (and its goal) this far from where the evaluation does",
    )
    parser.add_argument(
        "--start-yaw", type=float, default=0.0, help="deg: turn every start (and goal) about z"
    )
    parser.add_argument("--json", help="write the rows and the summary here")
    args = parser.parse_args(argv)
    try:
        offset = tuple(float(v) for v in args.start_offset.split(","))
    except ValueError:
        offset = ()
    if len(offset) != 2:
        parser.error(f"--start-offset must be X,Y in metres, got {args.start_offset!r}")
    if args.trials < 1 or args.max_seconds <= 0 or args.goal_distance < 0:
        parser.error("--trials must be at least 1, --max-seconds positive, --goal-distance >= 0")
    try:
        cfg = run_lib.load_config(args.run_dir, jax.default_backend())
        if cfg.phase != "low_level":
            raise UserError(f"{args.run_dir} is a {cfg.phase} run; this reads low-level runs")
        if args.goal_distance:
            cfg = run_lib.with_goal_distance(cfg, args.goal_distance)
        enable_compilation_cache()
        policy = run_lib.load_policy(args.run_dir, cfg, args.step)
    except UserError as err:
        print(f"low_level_gait.py: {err}", file=sys.stderr)
        return 2
    env = policy.actor.env
    max_steps = rollout_lib.eval_steps(args.max_seconds, env.max_steps * env.period, env.period)
    goals = f"{args.goal_distance:g} m away" if args.goal_distance else "as the run sets them"
    print(
        f"{args.trials} trials of checkpoint {policy.step} ({policy.updates} updates), seed"
        f" {args.seed}, goals {goals}, up to {max_steps} actions",
        flush=True,
    )
    trace, seconds = record(
        policy, args.trials, max_steps, args.seed, offset=offset, yaw_deg=args.start_yaw
    )
    rows = [trial_summary(trace, i, env.period) for i in range(args.trials)]
    summary = summarise(rows)
    for r in rows:
        print(json.dumps(r))
    print(json.dumps(summary, indent=1))
    if args.json:
        report = {
            "run_dir": args.run_dir,
            "checkpoint": policy.step,
            "updates": policy.updates,
            "device": jax.devices()[0].device_kind,
            "jax": jax.__version__,
            "python": platform.python_version(),
            "commit": git_commit(),
            "seed": args.seed,
            "goal_distance": args.goal_distance or None,
            "max_seconds": max_steps * env.period,
            "start_offset": list(offset),
            "start_yaw_deg": args.start_yaw,
            "seconds": seconds,
            "trials": rows,
            "summary": summary,
        }
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
