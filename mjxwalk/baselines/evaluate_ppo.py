"""``python -m mjxwalk.baselines.evaluate_ppo --run-dir DIR``: a PPO run's trials, as
``mjxwalk.evaluate`` runs a Q-learner's.

    python -m mjxwalk.baselines.evaluate_ppo --run-dir DIR [--step N] [--episodes N] [--seed S]
        [--max-seconds S] [--goal-distance D] [--json FILE] [--video FILE] [--video-trial K]
        [--push N]

The flags, the trials and the report are ``mjxwalk.evaluate``'s (``add_trial_flags``,
``mjxwalk.evaluation.evaluate_policy``): the same start poses and goals from the same
``--seed``, the same time cap, the same table, summary and JSON keys. The policy acts with its
mean action (the mode of its tanh-normal), never sampling. ``--step N`` picks the policy saved
after N env steps (default: the latest); the JSON's ``checkpoint`` is that env-step count and
``updates`` PPO's gradient steps. A trial's ``first_action`` is its 15 joint directions.
``--plots`` (the Q-learner's training curves) and ``--safe-mode`` (which needs Q-values) are not
offered. Needs the optional extra: ``pip install -e ".[baselines]"``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from mjxwalk.cli import ArgumentParser, run_main
from mjxwalk.errors import UserError
from mjxwalk.evaluate import add_trial_flags, check_args

PROG = "mjxwalk.baselines.evaluate_ppo"


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    add_trial_flags(parser)
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    args = build_parser().parse_args(argv)
    args.plots, args.safe_mode = None, False  # the Q-learner's only
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    check_args(args)
    try:
        import brax  # noqa: F401
    except ImportError:
        raise UserError(
            'Brax is not installed; the PPO baseline needs pip install -e ".[baselines]"'
        ) from None
    from pathlib import Path

    import jax

    from mjxwalk import rundir
    from mjxwalk.baselines import continuous
    from mjxwalk.baselines import policy as policy_lib
    from mjxwalk.env.low_level import LowLevelEnv
    from mjxwalk.evaluation import report as report_lib
    from mjxwalk.evaluation import run as eval_run
    from mjxwalk.jax_setup import enable_compilation_cache

    backend = jax.default_backend()
    cfg = eval_run.load_config(args.run_dir, backend)
    cfg = eval_run.with_goal_flags(cfg, args)
    continuous.check_config(cfg)
    run = rundir.RunDir(Path(args.run_dir))
    enable_compilation_cache()
    env = continuous.ContinuousLowLevel(LowLevelEnv(cfg))
    restored = policy_lib.load(run.root, env, args.step)
    policy = eval_run.Policy(
        actor=restored.actor,
        params=restored.params,
        step=restored.record["env_steps"],
        updates=int(restored.record.get("updates", 0)),
    )
    video = report_lib.open_video(cfg, backend) if args.video else None
    try:
        return eval_run.evaluate_policy(
            args, cfg, run, policy, video, prog=PROG, acting="PPO's mean action"
        )
    finally:
        if video is not None:
            video.renderer.close()


if __name__ == "__main__":
    run_main(main, PROG)
