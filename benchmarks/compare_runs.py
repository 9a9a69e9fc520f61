"""Side-by-side summary of training runs from their logs: the numbers of RESULTS.md's Figure 14.

For each run folder it reads ``metrics.jsonl`` (one line per chunk) and ``episodes.jsonl`` (the
logged episodes) and prints one Markdown row: updates, env steps, episodes, the wall time of the
chunks (compile apart), the mean actions performed before the episode ended and its return, over
all logged episodes and over their first and second halves, the weight-shift milestone's rate, and
the shaping metrics (the share of shaped steps, and how often the greedy action equals the
demonstration's, whole and per joint), averaged over chunks. ``--upto N`` keeps only what was
logged at or before update N, so runs that stopped at different updates compare on one budget.

    python benchmarks/compare_runs.py runs/low-epsilon runs/low-shaping
    python benchmarks/compare_runs.py --upto 3000 --json table.json RUN_A RUN_B
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from mjxwalk.cli import UserError, run_main  # noqa: E402
from mjxwalk.metrics_log import read_jsonl  # noqa: E402

PROG = "compare_runs"


def _read_jsonl(path: Path) -> list[dict]:
    """``metrics_log.read_jsonl``, with the error saying which run folder lacks the file."""
    if not path.is_file():
        raise UserError(f"{path} is missing: is {path.parent} a run folder?")
    return read_jsonl(path)


def _mean(values) -> float:
    values = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return sum(values) / len(values) if values else math.nan


def summarise(run_dir: Path, upto: int | None = None) -> dict:
    """The figures of one run (see the module docstring)."""
    metrics = _read_jsonl(run_dir / "metrics.jsonl")
    episodes = _read_jsonl(run_dir / "episodes.jsonl")
    if upto is not None:
        metrics = [m for m in metrics if m["update"] <= upto]
        episodes = [e for e in episodes if e["update"] <= upto]
    if not metrics:
        raise UserError(f"{run_dir}: no chunk logged" + (f" by update {upto}" if upto else ""))
    half = len(episodes) // 2
    first, second = episodes[:half], episodes[half:]
    last = metrics[-1]
    return {
        "run": str(run_dir),
        "updates": last["update"],
        "env_steps": last["env_steps"],
        "episodes": last["episodes"],
        "logged_episodes": len(episodes),
        "chunk_seconds": sum(m.get("chunk_seconds", 0.0) for m in metrics),
        "actions": _mean(e["actions"] for e in episodes),
        "actions_first_half": _mean(e["actions"] for e in first),
        "actions_second_half": _mean(e["actions"] for e in second),
        "return": _mean(e["return"] for e in episodes),
        "fell": _mean(float(e["fell"]) for e in episodes),
        "reached_goal": _mean(float(e["reached_goal"]) for e in episodes),
        "weight_shift": _mean(float(e.get("weight_shifted", math.nan)) for e in episodes),
        "shaped_fraction": _mean(m.get("shaped_fraction") for m in metrics),
        "demo_agreement": _mean(m.get("demo_agreement") for m in metrics),
        "demo_joint_agreement": _mean(m.get("demo_joint_agreement") for m in metrics),
    }


COLUMNS = (
    ("run", "run", "{}"),
    ("updates", "updates", "{:,}"),
    ("env steps", "env_steps", "{:,}"),
    ("episodes", "episodes", "{:,}"),
    ("chunk wall s", "chunk_seconds", "{:,.0f}"),
    ("actions per episode", "actions", "{:.2f}"),
    ("first / second half", None, None),
    ("return per episode", "return", "{:.3f}"),
    ("fell", "fell", "{:.0%}"),
    ("goal", "reached_goal", "{:.1%}"),
    ("weight shift", "weight_shift", "{:.1%}"),
    ("shaped steps", "shaped_fraction", "{:.0%}"),
    ("greedy = demonstration (per joint)", None, None),
)


def _fmt(fmt: str, value) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "-"
    return fmt.format(value)


def row(summary: dict) -> str:
    cells = []
    for title, key, fmt in COLUMNS:
        if title.startswith("first"):
            cells.append(
                _fmt("{:.2f}", summary["actions_first_half"])
                + " / "
                + _fmt("{:.2f}", summary["actions_second_half"])
            )
        elif title.startswith("greedy"):
            cells.append(
                _fmt("{:.2%}", summary["demo_agreement"])
                + " ("
                + _fmt("{:.0%}", summary["demo_joint_agreement"])
                + ")"
            )
        else:
            cells.append(_fmt(fmt, summary[key]))
    return "| " + " | ".join(cells) + " |"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path, help="run folders")
    parser.add_argument("--upto", type=int, help="only what was logged by this update")
    parser.add_argument("--json", type=Path, help="also write the summaries to this file")
    args = parser.parse_args(argv)
    if args.upto is not None and args.upto < 0:
        parser.error("--upto must be >= 0")
    summaries = [summarise(d, args.upto) for d in args.run_dirs]
    print("| " + " | ".join(title for title, *_ in COLUMNS) + " |")
    print("| " + " | ".join("---" if i == 0 else "---:" for i in range(len(COLUMNS))) + " |")
    for s in summaries:
        print(row(s))
    if args.json:
        args.json.write_text(json.dumps(summaries, indent=2))
    return 0


if __name__ == "__main__":
    run_main(main, PROG)
