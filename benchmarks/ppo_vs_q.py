"""Brax PPO beside the per-joint Q-learner on a 2-core CPU, for one training seed (RESULTS 17).

    python benchmarks/ppo_vs_q.py --seed 1 --out DIR [--minutes 60] [--marks 15,30,45,60]

Both methods train at once, each pinned to one core (``taskset``), for ``--minutes`` of
training each (their chunks' or epochs' own time; compiles apart): the Q-learner is the
README's CPU recipe of ``configs/low_level_walk.yaml`` (64 envs), PPO has its defaults
(``mjxwalk/baselines/settings.py``). Then each policy at every mark of ``--marks`` minutes is
evaluated on the same 100 trials at 5 m (evaluation seed 0, 20 s cap): the Q-learner's first
checkpoint at or past the mark (``checkpoint_at_minutes``), PPO's policy saved there. The Q
evaluations run on one core and PPO's on the other, side by side.

``DIR`` gets the two run folders (``q``, ``ppo``), their logs, and the evaluation JSONs named as
``benchmarks/results/`` has them: ``ppo_vs_q_cpu_s{SEED}_{q,ppo}_eval_{MARK}min.json``. An
existing ``DIR`` is refused: nothing is overwritten. Needs the baselines extra (``pip install -e
".[baselines]"``) and a Linux machine with ``taskset`` and two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from mjxwalk.export import training_seconds  # noqa: E402

#: The README's CPU recipe of the walk config (RESULTS sections 13 and 17), with checkpoints
#: every 5 chunks (about 30 s apart) kept, so that each minute mark has one close past it.
Q_RECIPE = (
    "env.num_envs=64",
    "train.minibatch=256",
    "train.updates_per_iteration=2",
    "train.min_replay=8192",
    "train.replay_capacity=262144",
    "train.total_updates=1000000",
    "train.keep_checkpoints=200",
    "train.checkpoint_every=5",
)
TRIALS = ("--episodes", "100", "--seed", "0", "--goal-distance", "5", "--max-seconds", "20")


def checkpoint_at_minutes(metrics: list[dict], steps: list[int], minutes: float) -> int:
    """The first of ``steps`` (checkpointed update counts) whose chunks up to it, in
    ``metrics.jsonl``'s ``chunk_seconds``, add up to ``minutes`` or more; the last step when none
    does.

    Raises:
        ValueError: ``steps`` is empty.
    """
    if not steps:
        raise ValueError("the run has no checkpoints")
    ordered = sorted(steps)
    budget = 60.0 * minutes
    return next(
        (s for s in ordered if (training_seconds(metrics, s) or 0.0) >= budget), ordered[-1]
    )


def ppo_policy_at_mark(policies: list[dict], minutes: float) -> str:
    """The path, within the PPO run folder, of the policy saved at the ``minutes`` mark (its
    ``policies.jsonl`` line says "M min mark"), or of the last one, saved at the end, for the
    last mark.

    Raises:
        ValueError: No policy was saved at that mark.
    """
    why = f"{minutes:g} min mark"
    for entry in policies:
        if entry.get("why") == why:
            return entry["path"]
    raise ValueError(f"the PPO run saved no policy at the {why}")


def _pinned(core: int, argv: list[str]) -> list[str]:
    return ["taskset", "-c", str(core), *argv]


def _python(*args: str) -> list[str]:
    return [sys.executable, *args]


def train_both(out: Path, seed: int, minutes: float, marks: list[float]) -> None:
    q_argv = _python(
        "-m", "mjxwalk.train", "--config", "low_level_walk.yaml", "--run-dir", str(out / "q"),
        *[a for kv in (*Q_RECIPE, f"seed={seed}") for a in ("--set", kv)],
        "--minutes", f"{minutes:g}",
    )  # fmt: skip
    saves = ",".join(f"{m:g}" for m in marks if m < minutes)
    ppo_argv = _python(
        "-m", "mjxwalk.baselines.ppo", "--config", "low_level_walk.yaml",
        "--run-dir", str(out / "ppo"), "--minutes", f"{minutes:g}", "--seed", str(seed),
        *(["--save-minutes", saves] if saves else []),
    )  # fmt: skip
    with open(out / "q_train.log", "w") as q_log, open(out / "ppo_train.log", "w") as ppo_log:
        q = subprocess.Popen(_pinned(0, q_argv), stdout=q_log, stderr=subprocess.STDOUT)
        ppo = subprocess.Popen(_pinned(1, ppo_argv), stdout=ppo_log, stderr=subprocess.STDOUT)
        codes = q.wait(), ppo.wait()
    if any(codes):
        raise SystemExit(f"training failed (exit codes Q {codes[0]}, PPO {codes[1]}): see {out}")


def evaluate_both(out: Path, seed: int, marks: list[float], minutes: float) -> None:
    q_run, ppo_run = out / "q", out / "ppo"
    metrics = [json.loads(line) for line in (q_run / "metrics.jsonl").read_text().splitlines()]
    steps = [int(p.name) for p in (q_run / "checkpoints").iterdir() if p.name.isdigit()]
    policies = [json.loads(line) for line in (ppo_run / "policies.jsonl").read_text().splitlines()]
    q_jobs, ppo_jobs = [], []
    for mark in marks:
        name = f"ppo_vs_q_cpu_s{seed}_{{}}_eval_{mark:g}min"
        step = checkpoint_at_minutes(metrics, steps, mark)
        q_jobs.append(
            _python("-m", "mjxwalk.evaluate", "--run-dir", str(q_run), "--step", str(step),
                    *TRIALS, "--json", str(out / (name.format("q") + ".json")))
        )  # fmt: skip
        path = policies[-1]["path"] if mark >= minutes else ppo_policy_at_mark(policies, mark)
        ppo_step = str(int(Path(path).name))
        ppo_jobs.append(
            _python("-m", "mjxwalk.baselines.evaluate_ppo", "--run-dir", str(ppo_run),
                    "--step", ppo_step, *TRIALS,
                    "--json", str(out / (name.format("ppo") + ".json")))
        )  # fmt: skip
    # one core each: the Q evaluations one after another on core 0, PPO's on core 1
    script = [" && ".join(shlex.join(argv) for argv in jobs) for jobs in (q_jobs, ppo_jobs)]
    with open(out / "eval.log", "w") as log:
        procs = [
            subprocess.Popen(
                _pinned(core, ["sh", "-c", line]), stdout=log, stderr=subprocess.STDOUT
            )
            for core, line in enumerate(script)
        ]
        codes = [p.wait() for p in procs]
    if any(codes):
        raise SystemExit(f"an evaluation failed (exit codes {codes}): see {out / 'eval.log'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, required=True, help="training seed of both methods")
    parser.add_argument("--out", type=Path, required=True, help="output folder (must not exist)")
    parser.add_argument("--minutes", type=float, default=60.0, help="training minutes each")
    parser.add_argument(
        "--marks", default="15,30,45,60", help="minutes at which both are evaluated (comma list)"
    )
    args = parser.parse_args()
    try:
        marks = sorted(float(m) for m in args.marks.split(","))
    except ValueError:
        parser.error(f"--marks must be numbers of minutes separated by commas, got {args.marks!r}")
    if not (marks[0] > 0 and marks[-1] <= args.minutes):
        parser.error(f"--marks must lie in (0, --minutes {args.minutes:g}], got {args.marks!r}")
    if args.out.exists():
        parser.error(f"--out {args.out} already exists; name a new folder")
    if shutil.which("taskset") is None or (os.cpu_count() or 1) < 2:
        parser.error("needs taskset and at least two cores (one for each method)")
    args.out.mkdir(parents=True)
    os.chdir(REPO)
    train_both(args.out, args.seed, args.minutes, marks)
    evaluate_both(args.out, args.seed, marks, args.minutes)
    print(f"done: the evaluation JSONs are in {args.out}")


if __name__ == "__main__":
    main()
