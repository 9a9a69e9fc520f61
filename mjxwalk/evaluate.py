"""``python -m mjxwalk.evaluate --run-dir DIR``: the greedy policy of a trained run, in trials.

    python -m mjxwalk.evaluate --run-dir DIR [--step N] [--episodes N] [--seed S]
        [--max-seconds S] [--json FILE] [--plots DIR] [--video FILE] [--video-trial K]
        [--safe-mode] [--push N]

It restores a checkpoint of the run (the latest, or ``--step N``) with the run's saved
``config.yaml`` and nothing else, so a shipped policy folder (``policies/NAME``, which holds
those two and no training state: ``mjxwalk.policy_folder``) evaluates as a run does. It runs
``--episodes`` trials in parallel on the device, each from a fresh start pose towards a fresh
random goal on the ``env.goal_square``. The agent acts greedily (no exploration) with the
learned parameters. A trial is the first episode of its env: it ends when the robot falls,
reaches the goal, hits the time limit, when its physics goes non-finite, or when
``--max-seconds`` of simulated time have passed (``cut``). All trials run together in jitted
``lax.while_loop`` segments, with a progress line after each, that stop once every trial has
ended; what an env does after its first episode is masked out.

It prints one row per trial, the columns of the paper's Figure 13 extended (reached goal,
dangerous actions attempted, fell and when, actions performed, final distance to the goal,
episode reward, how the trial ended) and a summary line; ``--json`` writes the same numbers.
``--plots`` draws the run's training curves (``mjxwalk.plots``), ``--video`` renders one trial
(``mjxwalk.render``). A missing run folder, no checkpoint, a damaged checkpoint or one that does
not fit the config is a one-line error with exit code 2.

This module is the command line: its flags, their checks, and ``main``. The work is in
``mjxwalk.evaluation``: ``run`` restores the policy and runs one evaluation, ``rollout`` the
trials on the device, ``report`` the table, summary, JSON and video.

Every phase evaluates: high, mixed and low. The reward column is the learner's (the scaled sum,
as in ``episodes.jsonl``). "Dangerous" counts the actions the safeguard judged dangerous
(Sec. 3.3.2.7: the same leg twice in a row at the high and mixed levels; a walking joint moved
further past its Eq. 15 threshold at the low level). Without ``--safe-mode`` they are executed;
with it each is replaced by the best safe action by Q, as the paper's physical trials did
(Sec. 4.2).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

from mjxwalk import paths
from mjxwalk.cli import ArgumentParser, positive, run_main, seed
from mjxwalk.config.schema import GOAL_DISTANCE_MAX, SEED_RANGE
from mjxwalk.errors import UserError

DEFAULT_EPISODES = 10
DEFAULT_SEED = 0


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None


def _positive_int(text: str) -> int:
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of newtons, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of newtons >= 0, got {text}")
    return value


def build_parser() -> ArgumentParser:
    """The command's flags."""
    parser = ArgumentParser(prog="mjxwalk.evaluate", description=__doc__.splitlines()[0])
    add_trial_flags(parser)
    parser.add_argument("--plots", metavar="DIR", help="write training-curve PNGs into DIR")
    parser.add_argument(
        "--safe-mode",
        action="store_true",
        help="replace dangerous actions by the best safe one (the safeguard; counted either way)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def add_trial_flags(parser: argparse.ArgumentParser) -> None:
    """The flags of the trials and their outputs, which ``mjxwalk.baselines.evaluate_ppo``
    shares: the same trials, defaults and report for every method."""
    parser.add_argument(
        "--run-dir", required=True, help="the run folder, or shipped policy folder, to evaluate"
    )
    parser.add_argument(
        "--step", type=_non_negative_int, help="checkpoint to load (default: the latest)"
    )
    parser.add_argument(
        "--episodes",
        type=_positive_int,
        default=DEFAULT_EPISODES,
        help=f"trials run in parallel (default {DEFAULT_EPISODES})",
    )
    parser.add_argument(
        "--seed",
        type=seed,
        default=DEFAULT_SEED,
        help="seed of the start poses, goals and greedy joint orders, an integer in"
        f" {SEED_RANGE} (default {DEFAULT_SEED})",
    )
    parser.add_argument(
        "--max-seconds",
        type=positive("seconds"),
        help="cap on each trial's simulated time (default: the config's env.episode_seconds)",
    )
    parser.add_argument(
        "--goal-distance",
        type=positive("metres"),
        metavar="D",
        help="put every trial's goal exactly D m from its start, in a uniformly random direction;"
        f" beyond the run's goal radius, at most {GOAL_DISTANCE_MAX:g} m (default: the config's"
        " goals, on its env.goal_square)",
    )
    parser.add_argument(
        "--goal-sight",
        type=positive("metres"),
        metavar="M",
        help="low level: the state sees each goal at most M m away, along its bearing"
        " (env.goal_sight; default: the config's)",
    )
    parser.add_argument("--json", metavar="FILE", help="write the table and summary as JSON")
    parser.add_argument(
        "--video",
        metavar="FILE",
        help="render one trial to an MP4 (25-50 fps, real time; about 0.07 s a frame on a CPU)",
    )
    parser.add_argument(
        "--video-trial",
        type=_non_negative_int,
        default=0,
        help="the trial --video renders (default 0)",
    )
    parser.add_argument(
        "--push",
        type=_non_negative_float,
        default=0.0,
        metavar="N",
        help="push every trial's pelvis with N newtons, horizontally, for 0.1 s in a random"
        " direction, once in every 4-6 s (default 0: no pushes; env steps of at most 0.1 s only)",
    )


def check_args(args: argparse.Namespace) -> None:
    """The checks between flags, and of the output paths, before anything is loaded.

    Raises:
        UserError: A flag combination that cannot work, or an output that cannot be written.
    """
    if args.goal_distance is not None and args.goal_distance > GOAL_DISTANCE_MAX:
        raise UserError(
            f"--goal-distance {args.goal_distance:g} m is beyond the {GOAL_DISTANCE_MAX:g} m that"
            " env.goal_distance allows"
        )
    if args.video_trial >= args.episodes:
        raise UserError(
            f"--video-trial {args.video_trial} is out of range: there are {args.episodes} trials"
            f" (0 to {args.episodes - 1})"
        )
    for flag, path in (("--json", args.json), ("--video", args.video)):
        if path is not None:
            paths.check_output_file(flag, Path(path))
    if args.plots is not None:
        paths.check_output_folder("--plots", Path(args.plots))


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    check_args(args)
    # JAX, the trainer and the renderer load only once the flags are checked, for a fast --help
    from mjxwalk.evaluation import run

    return run.evaluate(args)


if __name__ == "__main__":
    run_main(main, "mjxwalk.evaluate")
