"""The evaluation's report (host side): the table, the summary line, the JSON and the video.

``trial_rows`` turns the trials' arrays into one JSON-ready row per trial, the columns of the
paper's Figure 13 extended (``COLUMNS``); ``summarise`` totals them; ``by_goal_bearing`` splits
them by the goal's direction; ``format_table``, ``format_summary`` and ``format_bearings`` print
them; ``write_json`` writes the report. ``open_video`` makes the renderer before the trials run
and ``render_trial`` writes one trial's MP4 (``mjxwalk.render``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mjxwalk import atlas, render
from mjxwalk.evaluation import push as push_lib

COLUMNS = (
    # (header, row key, format)
    ("trial", "trial", "{}"),
    ("reached goal", "reached_goal", "yes/no"),
    ("dangerous", "dangerous_attempts", "{}"),
    ("fell", "fell", "yes/no"),
    ("fell at (s)", "fall_time_s", "{:.2f}"),
    ("actions", "actions", "{}"),
    ("final distance (m)", "final_distance", "{:.3f}"),
    ("reward", "return", "{:.4f}"),
    ("end", "end", "{}"),
)


def _number(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def trial_rows(out: dict, period: float) -> list[dict]:
    """One JSON-ready dict per trial from the rollout's host arrays.

    ``end`` says how the first episode ended: ``fell``, ``goal``, ``time limit`` (the env's),
    ``invalid`` (non-finite physics) or ``cut`` (stopped by ``--max-seconds``). A fall is
    detected at the end of a command period, so ``fall_time_s`` is ``actions * period``.
    """
    rows = []
    for i in range(len(out["steps"])):
        fell, reached = bool(out["fell"][i]), bool(out["reached_goal"][i])
        invalid, truncated = bool(out["invalid"][i]), bool(out["truncated"][i])
        actions = int(out["steps"][i])
        if fell:
            end = "fell"
        elif reached:
            end = "goal"
        elif truncated:
            end = "time limit"
        elif invalid:
            end = "invalid"
        else:
            end = "cut"
        rows.append(
            {
                "trial": i,
                "reached_goal": reached,
                "dangerous_attempts": int(out["dangerous"][i]),
                "fell": fell,
                "fall_time_s": actions * period if fell else None,
                "actions": actions,
                "time_s": actions * period,
                # an invalid step's distance is zeroed by the env: not a measurement
                "final_distance": None if invalid else _number(out["distance"][i]),
                "return": _number(out["total_return"][i]),
                "end": end,
                "goal": [_number(v) for v in out["goal"][i]],
                "start_distance": _number(out["start_distance"][i]),
                # the action taken in the trial's first state (a uint32 code at the low level,
                # an id at the others, 15 directions for a continuous policy): the tests
                # re-derive it from the checkpoint
                "first_action": _action(out["first_action"][i]),
            }
        )
    return rows


def with_pushes(rows: Sequence[dict], push_start_step, period: float) -> list[dict]:
    """``rows`` with each trial's ``pushes`` (given while it ran) and ``fell_after_push``
    (a fall at most ``push.FALL_WINDOW_SECONDS`` after a push began), from the schedule."""
    return [
        {**r, **push_lib.count(push_start_step[i], r["actions"], r["fell"], period)}
        for i, r in enumerate(rows)
    ]


def _action(value):
    """An action as JSON: an int for a code or an id, a list of floats for a vector."""
    value = np.asarray(value)
    return int(value) if value.ndim == 0 else [float(v) for v in value]


def _mean(values: Sequence[float]) -> float | None:
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def summarise(rows: Sequence[dict]) -> dict:
    """Totals over the trials: goal rate, falls, mean actions before a fall (over the trials
    that fell; None when none did) and the means of actions, reward and final distance."""
    n = len(rows)
    goals = sum(r["reached_goal"] for r in rows)
    falls = [r for r in rows if r["fell"]]
    return {
        "trials": n,
        "goals": goals,
        "goal_rate": goals / n if n else None,
        "falls": len(falls),
        "fall_rate": len(falls) / n if n else None,
        "actions_before_fall_mean": _mean([r["actions"] for r in falls]),
        "actions_mean": _mean([r["actions"] for r in rows]),
        # rows from reports written before time_s existed have none: no mean then
        "seconds_to_goal_mean": _mean([r.get("time_s") for r in rows if r["reached_goal"]]),
        "return_mean": _mean([r["return"] for r in rows]),
        "final_distance_mean": _mean([r["final_distance"] for r in rows]),
        "dangerous_attempts": sum(r["dangerous_attempts"] for r in rows),
        # with --push only: the pushes the trials were given, and the falls that followed one
        **(
            {
                "pushes_given": sum(r["pushes"] for r in rows),
                "falls_after_push": sum(r["fell_after_push"] for r in rows),
            }
            if rows and "pushes" in rows[0]
            else {}
        ),
    }


def by_goal_bearing(rows: Sequence[dict], sectors: int = 4) -> list[dict]:
    """Trials, goals and falls by how far the goal lies off the start heading, in ``sectors``
    equal bands of 0-180 degrees (left and right together): which directions the policy fails.

    Every start stands its pelvis at the origin facing +x (``Scene.start``: the stand pose,
    joints jittered, not the root), so a goal's bearing is the angle of its (x, y)."""
    width = 180.0 / sectors
    bands = [
        {"from_deg": k * width, "to_deg": (k + 1) * width, "trials": 0, "goals": 0, "falls": 0}
        for k in range(sectors)
    ]
    for r in rows:
        bearing = abs(math.degrees(math.atan2(r["goal"][1], r["goal"][0])))
        band = bands[min(int(bearing // width), sectors - 1)]
        band["trials"] += 1
        band["goals"] += bool(r["reached_goal"])
        band["falls"] += bool(r["fell"])
    return bands


def format_bearings(bands: Sequence[dict]) -> str:
    """The bearing bands as one line."""
    parts = [
        f"{b['from_deg']:g}-{b['to_deg']:g}: {b['goals']}/{b['trials']} goals, {b['falls']} falls"
        for b in bands
    ]
    return "by goal bearing off the start heading (degrees): " + "; ".join(parts)


def format_pushes(newtons: float, summary: dict) -> str:
    """The push line: the pushes given and the falls within the window after one."""
    return (
        f"pushes: {newtons:g} N for {push_lib.PUSH_SECONDS:g} s every"
        f" {push_lib.GAP_SECONDS[0]:g}-{push_lib.GAP_SECONDS[1]:g} s, {summary['pushes_given']}"
        f" given, {summary['falls_after_push']} falls within"
        f" {push_lib.FALL_WINDOW_SECONDS:g} s of one"
    )


def _cell(value, fmt: str) -> str:
    if value is None:
        return "-"
    if fmt == "yes/no":
        return "yes" if value else "no"
    return fmt.format(value)


def format_table(rows: Sequence[dict]) -> str:
    """The rows as a fixed-width text table; columns are at least two spaces apart, so a
    reader can split on runs of spaces."""
    cells = [[_cell(r[key], fmt) for _, key, fmt in COLUMNS] for r in rows]
    headers = [h for h, _, _ in COLUMNS]
    widths = [max([len(h)] + [len(c[j]) for c in cells]) for j, h in enumerate(headers)]
    left = {"end"}  # text reads better left-aligned; numbers and yes/no line up on the right

    def line(values):
        parts = [
            v.ljust(w) if h in left else v.rjust(w)
            for v, w, h in zip(values, widths, headers, strict=True)
        ]
        return "  ".join(parts).rstrip()

    return "\n".join([line(headers)] + [line(c) for c in cells])


def format_summary(summary: dict) -> str:
    """The one summary line."""

    def num(value, fmt):
        return "-" if value is None else fmt.format(value)

    return (
        f"summary: {summary['trials']} trials, goal rate"
        f" {num(summary['goal_rate'], '{:.2f}')} ({summary['goals']}/{summary['trials']}),"
        f" fell {summary['falls']}/{summary['trials']}, mean actions before fall"
        f" {num(summary['actions_before_fall_mean'], '{:.2f}')}, mean reward"
        f" {num(summary['return_mean'], '{:.4f}')}, mean final distance"
        f" {num(summary['final_distance_mean'], '{:.3f}')} m,"
        f" dangerous actions {summary['dangerous_attempts']}"
    )


def write_json(path: str | Path, report: dict) -> None:
    """Writes ``report`` as indented JSON (no NaN), making the folder if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")


@dataclasses.dataclass(frozen=True)
class Video:
    """The ``--video`` renderer and what it draws with, opened before the trials run."""

    renderer: object  # mujoco.Renderer
    model: object  # the visual mujoco.MjModel
    gl: str
    goal_radius: float
    gpu: bool  # JAX runs on a GPU, so the GL backend is most likely hardware too


def open_video(cfg, backend: str) -> Video:
    """The renderer, made before the trials run, so a machine that cannot render says so at
    once rather than after the rollout."""
    render.check_video_packages()
    gl = render.gl_backend(backend)
    # the visual model, so the robot looks like itself; its qpos layout is the MJX model's
    model = atlas.load_model(contacts=cfg.sim.contacts, visual=True)
    renderer = render.make_renderer(model, gl)
    return Video(renderer, model, gl, cfg.env.goal_radius, gpu=backend == "gpu")


def render_trial(args, video: Video, out: dict, rows, env, every: int, step: int) -> dict:
    """Writes the ``--video-trial`` MP4 and returns its JSON record."""
    k = args.video_trial
    poses = render.trial_frames(out["qpos0"], out["trace"], rows[k]["actions"])
    fps = 1.0 / (every * env.dt)
    frames = render.write_video(
        args.video,
        video.renderer,
        video.model,
        poses,
        fps,
        rows[k]["goal"],
        video.goal_radius,
        env.atlas.pelvis_body,
        title=f"trial {k}, checkpoint {step}",
        # a GPU renders shadows for free; software GL spends most of each frame on them
        shadows=video.gpu,
    )
    print(
        f"video: {args.video} (trial {k}, {frames} frames at {fps:g} fps, MUJOCO_GL={video.gl};"
        " the time is burned into each frame)"
    )
    return {
        "path": str(args.video),
        "trial": k,
        "frames": frames,
        "fps": fps,
        "seconds": (frames - 1) / fps,
        "mujoco_gl": video.gl,
    }
