"""``python -m mjxwalk.baselines.ppo``: Brax's PPO on the low-level env, the Q-learner's rival.

    python -m mjxwalk.baselines.ppo --config configs/low_level_walk.yaml --run-dir DIR
        [--minutes M] [--save-minutes 15,30] [--seed S] [--set KEY=VALUE ...] [--overwrite]

It trains ``brax.training.agents.ppo.train`` on ``BraxLowLevelEnv``: the config's low-level env
(its observation, reward, falls, goals, episode limit and control rate) with continuous actions,
the stand pose plus up to ``env.step_fraction`` of each walking joint's range
(``mjxwalk.baselines.continuous``). ``--set ppo.KEY=VALUE`` sets PPO's hyper-parameters
(``mjxwalk.baselines.settings``: 128 envs, unrolls of 20, 4 minibatches of 32 unrolls by
default, sized for a 2-core CPU); every other ``--set`` is the env config's, as for
``mjxwalk.train``. ``--seed`` is the config's ``seed`` (PPO's too).

Training runs in epochs of ``ppo.epoch_training_steps`` training steps (one jitted call each).
``--minutes M`` stops after the first epoch that ends with M minutes of training done, the
compile apart: an epoch counts Brax's own timing of it less the time JAX reports tracing and
compiling in it (Brax compiles its epoch in the first two). Without ``--minutes`` it trains to
``ppo.num_timesteps`` env steps. A policy is saved at the end, after the first epoch past each
of ``--save-minutes``, and on SIGTERM or a first Ctrl-C (which stop after the current epoch).
The run folder is laid out as ``mjxwalk.baselines.policy`` says; ``metrics.jsonl`` has one line
per epoch (env steps, updates, training seconds, env steps/s, PPO's losses, and the return,
length, goal rate and fall rate of the last 100 episodes that ended). ``python -m
mjxwalk.baselines.evaluate_ppo --run-dir DIR`` evaluates it as ``mjxwalk.evaluate`` does a
Q-learner's run.

Needs the optional extra: ``pip install -e ".[baselines]"``.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence

from mjxwalk.cli import ArgumentParser, add_override_flag, minutes, run_main, seed
from mjxwalk.errors import UserError
from mjxwalk.seeds import SEED_RANGE

PROG = "mjxwalk.baselines.ppo"


def _minute_marks(text: str) -> tuple[float, ...]:
    try:
        marks = tuple(minutes(part) for part in text.split(",") if part.strip())
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(
            f"must be positive minutes separated by commas, got {text!r}"
        ) from None
    return tuple(sorted(set(marks)))


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, metavar="FILE", help="a low-level config")
    parser.add_argument(
        "--run-dir", metavar="DIR", help="run folder (default: runs/ppo-s<seed>-<time>)"
    )
    parser.add_argument(
        "--minutes",
        type=minutes,
        help="training budget in wall-clock minutes, compile apart (default: ppo.num_timesteps)",
    )
    parser.add_argument(
        "--save-minutes",
        type=_minute_marks,
        default=(),
        metavar="M1,M2",
        help="also save the policy after the first epoch past each of these training minutes",
    )
    parser.add_argument(
        "--seed",
        type=seed,
        help=f"the run's seed, an integer in {SEED_RANGE} (default: the config's seed)",
    )
    add_override_flag(
        parser, "override a value: ppo.KEY=VALUE for PPO, any other key the env config's"
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in an existing --run-dir (the old one is renamed, never deleted)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def load(args: argparse.Namespace, backend: str):
    """The resolved env config and PPO settings, every check done before anything is written.

    Raises:
        UserError, ConfigError: A bad file, key or value, or a config PPO cannot act in.
    """
    from mjxwalk import config as config_lib
    from mjxwalk.baselines import continuous, settings
    from mjxwalk.train import config_path

    ppo_overrides, env_overrides = settings.split_overrides(args.overrides)
    if args.seed is not None:
        env_overrides = [*env_overrides, f"seed={args.seed}"]
    cfg = config_lib.load(config_path(args.config), env_overrides)
    ppo = settings.from_dict({}, ppo_overrides)
    # the envs are PPO's: the saved config says how many ran
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=ppo.num_envs))
    cfg = config_lib.resolve(cfg, backend)
    continuous.check_config(cfg)
    return cfg, ppo


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        import brax  # noqa: F401
    except ImportError:
        raise UserError(
            'Brax is not installed; the PPO baseline needs pip install -e ".[baselines]"'
        ) from None
    import jax

    from mjxwalk.baselines import training

    cfg, ppo = load(args, jax.default_backend())
    if args.minutes is not None and any(m >= args.minutes for m in args.save_minutes):
        raise UserError(f"--save-minutes must be below --minutes {args.minutes:g}")
    return training.train(cfg, ppo, args.run_dir, args.overwrite, args.minutes, args.save_minutes)


if __name__ == "__main__":
    run_main(main, PROG)
