"""A demonstration set: step-generator walks as one config's low-level actions.

``build(cfg)`` records ``shaping.demos`` walks of ``shaping.demo_actions`` step-generator actions,
with the generator driving the env through the config's actions (``through_actions``: its targets
sampled at the command rate, each period converted to the nearest keep / +step / -step with the
config's step fraction and command base, ``convert``), and replays the actions open loop in the
env (``tracking``) to measure how well they track. ``convert_recording`` is the other way, used
by ``benchmarks/shaping_tracking.py``: a physics-rate recording (``record``) converted
afterwards. ``save`` writes all of it to one ``.npz``; ``load`` reads it back
and refuses a file made for another config (the actions only mean something at the command
rate, step and command base they were converted for).

The demonstrations start from keys derived from the config's seed, so the same config always
records the same set: a deleted file is regenerated identically.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk.config import Config
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.errors import UserError
from mjxwalk.shaping import convert, record, through_actions, tracking

FILE_NAME = "demos.npz"
#: Bump when the file's contents change meaning; older files are then refused, not misread.
FORMAT = 2
#: A salt so that the demonstrations' keys differ from the training envs' own.
_KEY_SALT = 0xDE305


@dataclasses.dataclass(frozen=True)
class DemoSet:
    codes: np.ndarray  # uint32 (D, K) low-level action codes
    # int32 (D,) how many of each row's actions came before the generator fell (K if it did
    # not): past that the env had started a new episode, so the rest is no demonstration
    lengths: np.ndarray
    goals: np.ndarray  # float32 (D, 2)
    keys: np.ndarray  # uint32 (D, 2) PRNG key data of each demonstration's start
    high_actions: np.ndarray  # int32 (D, A) the step generator's actions
    generator_fell: np.ndarray  # bool (D,)
    tracking: dict  # tracking.summary of the open-loop replay, plus the generator's fall rate
    made_for: dict  # the config values the actions depend on (``made_for``)


def made_for(cfg: Config) -> dict:
    """What a demonstration set depends on: if any of it differs, the set must be rebuilt."""
    e, s = cfg.env, cfg.shaping
    return {
        "format": FORMAT,
        "seed": cfg.seed,
        "control_hz": e.control_hz,
        "step_fraction": e.step_fraction,
        "command_base": e.command_base,
        "keep_target": e.keep_target,
        "demos": s.demos,
        "demo_actions": s.demo_actions,
        "gait": dataclasses.asdict(cfg.gait),
        "contacts": cfg.sim.contacts,
        "joint_noise": cfg.sim.joint_noise,
        "goal_square": e.goal_square,
        "goal_min_distance": e.goal_min_distance,
        "angle_threshold_deg": cfg.steps.angle_threshold_deg,
    }


def demo_keys(cfg: Config) -> jax.Array:
    """The demonstrations' start keys (as ``LowLevelEnv.reset`` takes them)."""
    base = jax.random.fold_in(jax.random.PRNGKey(cfg.seed), _KEY_SALT)
    return jax.random.split(base, cfg.shaping.demos)


def convert_recording(low: LowLevelEnv, recording: record.Recording):
    """The recording at ``low``'s command rate, and its conversion to ``low``'s actions."""
    e = low.config.env
    sampled = record.at_command_rate(recording, low.substeps)
    joint_range = jnp.asarray(low.tables.walking_range)
    measured = e.command_base == "measured"

    def one(targets, start, bases):
        return convert.convert(
            targets,
            start,
            joint_range,
            e.step_fraction,
            bases if measured else None,
            keep_measured=e.keep_target == "measured",
        )

    conversion = jax.vmap(one)(sampled.targets, recording.start_command, sampled.bases)
    return sampled, conversion


def build(cfg: Config, say=print, low: LowLevelEnv | None = None) -> DemoSet:
    """Records and measures the demonstration set of ``cfg`` (minutes on a CPU).

    The step generator walks each demonstration toward its goal through the env's own actions
    (``through_actions``: at every command period its targets are converted to the nearest
    keep / +step / -step), so the actions are ones the env really executed. They are then
    replayed open loop from the same start (``tracking``): the tracking numbers compare the
    replay with the recorded walk.
    """
    low = low if low is not None else LowLevelEnv(cfg)
    s = cfg.shaping
    keys = demo_keys(cfg)
    periods = 2 * through_actions.footstep_periods(low)
    e = cfg.env
    say(
        f"recording {s.demos} step-generator demonstrations of {s.demo_actions} actions"
        f" ({s.demo_actions * periods * low.period:.0f} s of walking each, {e.control_hz:g} Hz"
        f" commands of {100 * e.step_fraction:g}% steps)..."
    )
    tic = time.monotonic()
    driven = jax.device_get(through_actions.make_driver(low, s.demo_actions)(keys))
    say(f"  recorded in {time.monotonic() - tic:.0f} s; replaying the actions open loop...")
    tic = time.monotonic()
    result = jax.device_get(tracking.make_replayer(low)(keys, driven.codes))
    stats = tracking.summary(
        result, driven.angles, driven.commands, driven.targets, valid=driven.up
    )
    stats["generator_stayed_up"] = float(np.mean(driven.up[:, -1]))
    stats["generator_periods_up"] = float(np.mean(driven.up))
    say(f"  replayed in {time.monotonic() - tic:.0f} s: {describe(stats)}")
    return DemoSet(
        codes=np.asarray(driven.codes, np.uint32),
        lengths=np.sum(driven.up, axis=1, dtype=np.int32),
        goals=np.asarray(driven.goals, np.float32),
        keys=np.asarray(keys, np.uint32),
        high_actions=np.asarray(driven.high_actions, np.int32),
        generator_fell=~np.asarray(driven.up[:, -1]),
        tracking=stats,
        made_for=made_for(cfg),
    )


def describe(stats: dict) -> str:
    """One line of a set's tracking numbers."""
    return (
        f"joint error {stats['joint_error_rad']:.3f} rad (max {stats['joint_error_max_rad']:.2f}),"
        f" command error {stats['command_error_rad']:.3f} rad,"
        f" {100 * stats['stayed_up']:.0f}% stayed up"
        f" ({100 * stats['intervals_up']:.0f}% of the periods); the generator driving the"
        f" actions stayed up in {100 * stats['generator_stayed_up']:.0f}%"
        f" ({100 * stats['generator_periods_up']:.0f}% of the periods)"
    )


def save(path: str | Path, demos: DemoSet) -> None:
    """Writes ``demos`` to ``path`` (an ``.npz``) atomically: a half-written file never exists
    under the final name."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    meta = json.dumps({"tracking": demos.tracking, "made_for": demos.made_for})
    arrays = {
        field.name: np.asarray(getattr(demos, field.name))
        for field in dataclasses.fields(demos)
        if field.name not in ("tracking", "made_for")
    }
    with open(tmp, "wb") as f:
        np.savez(f, **arrays, meta=np.asarray(meta))
    os.replace(tmp, path)


def load(path: str | Path, cfg: Config) -> DemoSet:
    """Reads a set ``save`` wrote and checks that it was made for ``cfg``.

    Raises:
        UserError: the file is missing, unreadable, or made for other config values (named).
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"demonstration file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
        meta = json.loads(str(arrays.pop("meta")))
        demos = DemoSet(**arrays, tracking=meta["tracking"], made_for=meta["made_for"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise UserError(f"demonstration file {path} cannot be read: {err}") from err
    want = made_for(cfg)
    differ = [k for k in want if demos.made_for.get(k) != want[k]]
    if differ:
        k = differ[0]
        raise UserError(
            f"demonstration file {path} was made for {k} {demos.made_for.get(k)!r}, but the"
            f" config has {want[k]!r}; delete it to record a new one, or set shaping.demo_file"
        )
    if demos.codes.ndim != 2 or demos.codes.shape[0] != cfg.shaping.demos:
        raise UserError(f"demonstration file {path} holds codes of shape {demos.codes.shape}")
    return demos
