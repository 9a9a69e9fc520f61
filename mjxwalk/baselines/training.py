"""PPO's training run: Brax's ``ppo.train`` with the run folder, the budget, the logs and saves.

``train`` lays out the run folder (``mjxwalk.rundir.prepare``: nothing is overwritten without
``--overwrite``, which moves the old folder aside), builds ``BraxLowLevelEnv`` and hands it to
``brax.training.agents.ppo.train``. Brax calls back after every epoch: ``Monitor`` turns Brax's
own epoch timing (``training/walltime``, the jitted epochs alone) into training seconds with the
compile apart (``CompileClock``: JAX's own record of its tracing and compiling), logs the epoch
to ``metrics.jsonl`` and the terminal, saves policies at the minute marks, and stops the trainer
(by raising ``Stop`` out of its callback) once the budget is spent or a stop signal came.
Brax's own evaluator is not run: ``mjxwalk.baselines.evaluate_ppo`` evaluates the saved
policies on the Q-learner's trials.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax
import yaml
from brax.training.agents.ppo import train as ppo_train

from mjxwalk import config as config_lib
from mjxwalk import metrics_log, rundir
from mjxwalk.baselines import policy as policy_lib
from mjxwalk.baselines import settings as settings_lib
from mjxwalk.baselines.brax_env import BraxLowLevelEnv, IdleEvalEnv, wrap_for_training
from mjxwalk.baselines.continuous import ContinuousLowLevel
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.errors import UserError
from mjxwalk.jax_setup import enable_compilation_cache

SETTINGS_FILE = "ppo.yaml"


class Stop(Exception):  # noqa: N818  (a signal to the loop, not an error)
    """Raised out of Brax's callback to end its training loop between epochs."""


#: JAX's compile events (tracing, lowering, XLA compiling), whose time spans ``CompileClock``
#: collects; the names of ``jax._src.dispatch``'s ``*_EVENT`` constants.
COMPILE_EVENT_PREFIX = "/jax/core/compile/"


class CompileClock:
    """The time JAX spent tracing and compiling, from its own monitoring events.

    Brax compiles its training epoch in the first epoch's call and, with JAX's new ``pmap``,
    once more in the second's; both times lie inside Brax's epoch timing. The events nest (a
    trace holds the traces of the functions it calls), so what counts is the union of their
    time spans. One listener serves the process (JAX cannot remove one)."""

    spans: list[tuple[float, float]] = []
    _listening = False

    @classmethod
    def start(cls) -> None:
        if not cls._listening:
            jax.monitoring.register_event_time_span_listener(cls._record)
            cls._listening = True

    @classmethod
    def _record(cls, event, start, end, **kwargs) -> None:
        if event.startswith(COMPILE_EVENT_PREFIX):
            cls.spans.append((start, end))

    @classmethod
    def seconds(cls, since: float, until: float) -> float:
        """Seconds of [since, until] (``time.time()``) during which JAX traced or compiled."""
        clipped = sorted(
            (max(a, since), min(b, until)) for a, b in cls.spans if b > since and a < until
        )
        total, reach = 0.0, since
        for a, b in clipped:
            if b > reach:
                total += b - max(a, reach)
                reach = b
        return total


@dataclasses.dataclass
class Monitor:
    """Brax's ``progress_fn`` and ``policy_params_fn``: timing, logs, saves and the budget."""

    root: Path
    ppo: settings_lib.PPOSettings
    observation_size: int
    budget_s: float | None
    marks_s: tuple[float, ...]
    metrics: metrics_log.JsonlWriter
    stop: metrics_log.StopSignal | None = None
    log: object = print
    clock: object = time.time  # the clock JAX's compile spans are on
    epochs: int = 0
    walltime: float = 0.0  # Brax's training/walltime at the last epoch
    window: float = 0.0  # time.time() when the current epoch's window opened
    train_s: float = 0.0  # Brax's epoch time less the compiles in it, summed
    compile_s: float = 0.0
    env_steps: int = 0
    params: tuple | None = None
    saved_steps: int | None = None
    marks_done: int = 0
    episodes: dict = dataclasses.field(default_factory=dict)
    stopped_by: str | None = None

    def policy_params(self, step, make_policy, params) -> None:
        """Brax's ``policy_params_fn``: keeps the latest parameters, for the saves. Its first
        call comes before the first epoch: the first epoch's window opens then."""
        del make_policy
        if self.params is None:
            self.window = self.clock()
        self.env_steps, self.params = int(step), params

    def progress(self, step, metrics) -> None:
        """Brax's ``progress_fn``: the training-metrics logger's episode means (``episode/``
        keys, from inside the jitted epoch: only kept), or an epoch's end."""
        if "training/walltime" not in metrics:
            self.episodes = {
                k.removeprefix("episode/"): float(v)
                for k, v in metrics.items()
                if k.removeprefix("episode/") in ("sum_reward", "length", "goal", "fell")
            }
            return
        self._epoch_end(int(step), metrics)
        self.window = self.clock()

    def _epoch_end(self, step: int, metrics) -> None:
        walltime = float(metrics["training/walltime"])
        epoch_s, self.walltime = walltime - self.walltime, walltime
        compile_s = min(CompileClock.seconds(self.window, self.clock()), epoch_s)
        self.epochs += 1
        self.compile_s += compile_s
        self.train_s += epoch_s - compile_s
        losses = {
            k.removeprefix("training/"): float(v)
            for k, v in metrics.items()
            if k.startswith("training/") and k not in ("training/walltime", "training/sps")
        }
        record = {
            "epoch": self.epochs,
            "env_steps": step,
            "updates": self.ppo.updates_at(step),
            "train_seconds": self.train_s,
            "epoch_seconds": epoch_s,
            "compile_seconds": compile_s,
            "env_steps_per_s": self.ppo.env_steps_per_epoch / max(epoch_s - compile_s, 1e-9),
            "episodes_last100": self.episodes,
            "losses": losses,
        }
        self.metrics.write(record)
        ep = self.episodes
        last = (
            f"; last 100 episodes: return {ep['sum_reward']:.3f}, {ep['length']:.0f} steps,"
            f" goal rate {ep['goal']:.2f}, fall rate {ep['fell']:.2f}"
            if ep
            else ""
        )
        self.log(
            f"epoch {self.epochs}: {step:,} env steps, {record['updates']:,} updates,"
            f" {self.train_s / 60:.1f} min, {record['env_steps_per_s']:.0f} env steps/s"
            + (f" ({compile_s:.0f} s compiling apart)" if compile_s >= 1 else "")
            + last,
            flush=True,
        )
        while self.marks_done < len(self.marks_s) and self.train_s >= self.marks_s[self.marks_done]:
            self.save(f"{self.marks_s[self.marks_done] / 60:g} min mark")
            self.marks_done += 1
        if self.budget_s is not None and self.train_s >= self.budget_s:
            self.stopped_by = "budget reached"
        elif self.stop is not None and self.stop.requested:
            self.stopped_by = "stop requested"
        if self.stopped_by:
            self.save(self.stopped_by)
            raise Stop

    def save(self, why: str) -> None:
        """Saves the latest policy (once per env-step count) with its record."""
        if self.params is None or self.saved_steps == self.env_steps:
            return
        record = {
            "env_steps": self.env_steps,
            "updates": self.ppo.updates_at(self.env_steps),
            "epochs": self.epochs,
            "train_seconds": self.train_s,
            "compile_seconds": self.compile_s,
            "why": why,
        }
        policy_lib.save(self.root, self.params, self.ppo, self.observation_size, record)
        self.saved_steps = self.env_steps
        self.log(f"saved {policy_lib.policy_dir(self.root, self.env_steps)} ({why})", flush=True)


def train(cfg, ppo, run_dir, overwrite: bool, minutes, save_minutes=(), log=print) -> int:
    """Trains PPO on ``cfg``'s low-level env into a new run folder. Returns the exit code.

    Raises:
        UserError: The run folder cannot be made (it holds something, without ``overwrite``).
    """
    enable_compilation_cache()
    root = Path(run_dir or rundir.default_run_dir("ppo", cfg.seed))
    if not overwrite and root.is_dir() and any(root.iterdir()):
        # rundir.prepare would offer --resume, which PPO runs do not have
        raise UserError(
            f"run folder {root} already exists; pass --overwrite to start afresh there (the old"
            " one is moved aside, never deleted)"
        )
    run = rundir.prepare(
        root, resume=False, overwrite=overwrite, config_dict=config_lib.to_dict(cfg)
    )
    (run.root / SETTINGS_FILE).write_text(
        yaml.safe_dump(settings_lib.to_dict(ppo), sort_keys=False)
    )
    env = ContinuousLowLevel(LowLevelEnv(cfg))
    device = jax.devices()[0]
    log(
        f"mjxwalk.baselines.ppo: {ppo.num_envs} envs on {device.platform}"
        f" ({device.device_kind}),"
        f" {ppo.env_steps_per_training_step:,} env steps and {ppo.updates_per_training_step}"
        f" updates a training step, {ppo.epoch_training_steps} training steps an epoch;"
        + (f" budget {minutes:g} min;" if minutes else "")
        + f" run folder {run.root}",
        flush=True,
    )
    metrics = metrics_log.JsonlWriter(run.metrics_path)
    monitor = Monitor(
        root=run.root,
        ppo=ppo,
        observation_size=env.observation_size,
        budget_s=None if minutes is None else 60.0 * minutes,
        marks_s=tuple(60.0 * m for m in save_minutes),
        metrics=metrics,
        log=log,
    )
    CompileClock.start()
    began = time.monotonic()
    try:
        with metrics_log.StopSignal() as stop:
            monitor.stop = stop
            try:
                _, params, _ = ppo_train.train(
                    environment=BraxLowLevelEnv(env),
                    eval_env=IdleEvalEnv(env.observation_size),  # Brax resets it, never steps it
                    wrap_env_fn=wrap_for_training,
                    episode_length=env.max_steps,  # unused by wrap_for_training; Brax asks
                    num_timesteps=ppo.epochs * ppo.env_steps_per_epoch,
                    num_evals=ppo.epochs + 1,  # epochs: Brax calls back after each
                    run_evals=False,
                    num_eval_envs=1,
                    log_training_metrics=ppo.episode_metrics,
                    training_metrics_steps=ppo.env_steps_per_epoch,
                    num_envs=ppo.num_envs,
                    unroll_length=ppo.unroll_length,
                    batch_size=ppo.batch_size,
                    num_minibatches=ppo.num_minibatches,
                    num_updates_per_batch=ppo.num_updates_per_batch,
                    learning_rate=ppo.learning_rate,
                    entropy_cost=ppo.entropy_cost,
                    discounting=ppo.discounting,
                    gae_lambda=ppo.gae_lambda,
                    clipping_epsilon=ppo.clipping_epsilon,
                    max_grad_norm=ppo.max_grad_norm,
                    reward_scaling=ppo.reward_scaling,
                    normalize_observations=ppo.normalize_observations,
                    network_factory=policy_lib.network_factory(ppo),
                    seed=cfg.seed,
                    progress_fn=monitor.progress,
                    policy_params_fn=monitor.policy_params,
                )
                monitor.params = params
                monitor.stopped_by = "num_timesteps reached"
                monitor.save(monitor.stopped_by)
            except Stop:
                pass
    finally:
        metrics.close()
    log(
        f"{monitor.stopped_by}: {monitor.env_steps:,} env steps, "
        f"{ppo.updates_at(monitor.env_steps):,} updates in {monitor.train_s / 60:.1f} training"
        f" minutes ({monitor.env_steps / max(monitor.train_s, 1e-9):.0f} env steps/s;"
        f" {(time.monotonic() - began) / 60:.1f} min in all); policies in"
        f" {run.root / policy_lib.POLICIES}",
        flush=True,
    )
    return 0
